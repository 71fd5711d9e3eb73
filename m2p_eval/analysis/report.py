"""The analysis report: one list of blocks (headings, paragraphs, tables, figures) written as
Markdown, as a self-contained HTML page (figures embedded), and the figures as JSON."""

from __future__ import annotations

import base64
import html
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd

from m2p_eval.files import write_atomically

Block = tuple[str, object]


def format_value(value: object) -> str:
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, (float, np.floating)):
        if math.isnan(value):
            return "–"
        if value != 0 and abs(value) < 0.001:
            return f"{value:.2e}"
        return f"{value:.3f}".rstrip("0").rstrip(".") if abs(value) < 1000 else f"{value:.0f}"
    return "" if value is None else str(value)


def _cell(value: object) -> str:
    """A value as a Markdown table cell (a '|' in it escaped)."""
    return format_value(value).replace("|", "\\|")


def markdown(blocks: list[Block]) -> str:
    out = []
    for kind, content in blocks:
        if kind in ("h1", "h2", "h3"):
            out.append("#" * int(kind[1]) + " " + str(content))
        elif kind == "p":
            out.append(str(content))
        elif kind == "list":
            out.append("\n".join(f"- {item}" for item in content))
        elif kind == "code":
            out.append("```\n" + str(content) + "\n```")
        elif kind == "table":
            table: pd.DataFrame = content
            header = "| " + " | ".join(_cell(c) for c in table.columns) + " |"
            rule = "| " + " | ".join("---" for _ in table.columns) + " |"
            rows = [
                "| " + " | ".join(_cell(v) for v in row) + " |"
                for row in table.itertuples(index=False)
            ]
            out.append("\n".join([header, rule, *rows]))
        elif kind == "img":
            path, alt = content
            out.append(f"![{alt}]({Path(path).name})")
    return "\n\n".join(out) + "\n"


def html_page(blocks: list[Block], title: str) -> str:
    out = [
        "<!doctype html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{html.escape(title)}</title>",
        "<style>body{font:16px/1.5 system-ui,sans-serif;max-width:70rem;margin:2rem auto;padding:0 1rem;color:#1d1f23}"
        "table{border-collapse:collapse;font-size:0.85rem;margin:1rem 0;display:block;overflow-x:auto}"
        "th,td{border-bottom:1px solid #ddd;padding:0.25rem 0.5rem;text-align:right}th:first-child,td:first-child{text-align:left}"
        "img{max-width:100%}pre{background:#f4f4f4;padding:0.8rem;overflow-x:auto}</style>",
        "</head><body>",
    ]
    for kind, content in blocks:
        if kind in ("h1", "h2", "h3"):
            out.append(f"<{kind}>{html.escape(str(content))}</{kind}>")
        elif kind == "p":
            out.append(f"<p>{html.escape(str(content))}</p>")
        elif kind == "list":
            out.append(
                "<ul>" + "".join(f"<li>{html.escape(str(i))}</li>" for i in content) + "</ul>"
            )
        elif kind == "code":
            out.append(f"<pre>{html.escape(str(content))}</pre>")
        elif kind == "table":
            table: pd.DataFrame = content
            head = "".join(f"<th>{html.escape(str(c))}</th>" for c in table.columns)
            body = "".join(
                "<tr>" + "".join(f"<td>{html.escape(format_value(v))}</td>" for v in row) + "</tr>"
                for row in table.itertuples(index=False)
            )
            out.append(f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>")
        elif kind == "img":
            path, alt = content
            data = base64.b64encode(Path(path).read_bytes()).decode()
            out.append(f'<p><img alt="{html.escape(alt)}" src="data:image/png;base64,{data}"></p>')
    out.append("</body></html>")
    return "\n".join(out) + "\n"


def _plain(value: object) -> object:
    if isinstance(value, pd.DataFrame):
        return [{k: _plain(v) for k, v in row.items()} for row in value.to_dict("records")]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return None if math.isnan(value) else float(value)
    return value


def write_report(
    folder: Path, blocks: list[Block], title: str, formats: set[str], data: dict[str, object]
) -> list[Path]:
    written = []
    if "md" in formats:
        written.append(write_atomically(folder / "report.md", markdown(blocks)))
    if "html" in formats:
        written.append(write_atomically(folder / "report.html", html_page(blocks, title)))
    if "json" in formats:
        text = json.dumps(_plain(data), indent=2, ensure_ascii=False, allow_nan=False)
        written.append(write_atomically(folder / "results.json", text + "\n"))
    return written
