"""For the experimenter, before the study starts: a contact sheet a piece and a gallery page.

Both name the conditions, so they are for the experimenter's eyes only; the survey serves the
clips by stimulus id and never these files.
"""

from __future__ import annotations

import html
import subprocess
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from m2p_eval import __version__
from m2p_eval.files import write_atomically
from m2p_eval.stimuli.encode import ffmpeg_exe
from m2p_eval.study.manifest import ManifestRow
from m2p_eval.study.schema import DIVIDER_PX


def frame_at(path: str | Path, time_s: float, width: int, height: int) -> np.ndarray:
    """One decoded frame (RGB uint8) of a clip at ``time_s``."""
    command = [
        ffmpeg_exe(),
        "-hide_banner",
        "-nostdin",
        "-loglevel",
        "error",
        "-ss",
        f"{time_s:.3f}",
        "-i",
        str(path),
        "-frames:v",
        "1",
        "-f",
        "rawvideo",
        "-pix_fmt",
        "rgb24",
        "-",
    ]
    result = subprocess.run(command, capture_output=True, check=False)
    if result.returncode != 0 or len(result.stdout) < width * height * 3:
        raise RuntimeError(f"ffmpeg could not read a frame of {path} at {time_s:.2f} s")
    return np.frombuffer(result.stdout[: width * height * 3], np.uint8).reshape(height, width, 3)


def contact_sheet(
    rows: Sequence[ManifestRow],
    clip_dir: Path,
    path: Path,
    width: int,
    height: int,
    n_frames: int = 4,
    scale: float = 0.4,
) -> Path:
    """A PNG: one row a condition, ``n_frames`` frames across the clip, labelled."""
    tile_w, tile_h = int(width * scale), int(height * scale)
    label_h = 22
    sheet = np.full((len(rows) * (tile_h + label_h), n_frames * tile_w, 3), 255, np.uint8)
    for r, row in enumerate(rows):
        top = r * (tile_h + label_h)
        cv2.putText(
            sheet,
            f"{row.piece}  {_label(row)}  ({row.stimulus_id})",
            (6, top + 16),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.5,
            (20, 20, 20),
            1,
            cv2.LINE_AA,
        )
        for k in range(n_frames):
            time_s = row.duration_s * (k + 0.5) / n_frames
            frame = frame_at(clip_dir / row.file, time_s, width, height)
            tile = cv2.resize(frame, (tile_w, tile_h), interpolation=cv2.INTER_AREA)
            sheet[top + label_h : top + label_h + tile_h, k * tile_w : (k + 1) * tile_w] = tile
    cv2.imwrite(str(path), cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR))
    return path


def _label(row: ManifestRow) -> str:
    """What a clip shows: its condition; a side-by-side clip's left | right halves (and, for
    appropriateness, the piece each half's motion was made for)."""
    if not row.side_by_side:
        return row.condition
    if row.left_source:
        return f"{row.condition} ({row.left_source}) | {row.right_condition} ({row.right_source})"
    return f"{row.condition} | {row.right_condition}"


def write_gallery(rows: Sequence[ManifestRow], clip_dir: Path, width: int, height: int) -> Path:
    """Contact sheets in ``clip_dir/contact/`` and ``clip_dir/index.html`` showing every clip:
    the stimuli a piece, then the practice, attention-check and sound-check clips."""
    by_piece: dict[str, list[ManifestRow]] = {}
    stimuli = [r for r in rows if r.kind == "stimulus"]
    for row in sorted(stimuli, key=lambda r: (r.piece, r.condition != "human")):
        by_piece.setdefault(row.piece, []).append(row)
    (clip_dir / "contact").mkdir(exist_ok=True)
    sections = []
    wide = any(r.side_by_side for r in stimuli)  # two halves and the divider between them
    clip_width = 2 * width + DIVIDER_PX if wide else width
    shown = 720 if wide else 360
    for piece, pair in by_piece.items():
        sheet = contact_sheet(
            pair, clip_dir, clip_dir / "contact" / f"{piece}.png", clip_width, height
        )
        videos = "".join(
            f'<figure><video src="{html.escape(r.file)}" controls preload="metadata" width="{shown}"></video>'
            f"<figcaption>{html.escape(_label(r))} &middot; {html.escape(r.stimulus_id)} &middot; "
            f"{r.start_s:.2f}-{r.start_s + r.duration_s:.2f} s</figcaption></figure>"
            for r in pair
        )
        sections.append(
            f"<section><h2>{html.escape(piece)}</h2><div class=row>{videos}</div>"
            f'<img src="contact/{html.escape(sheet.name)}" alt="contact sheet of {html.escape(piece)}"></section>'
        )
    others = sorted((r for r in rows if r.kind != "stimulus"), key=lambda r: (r.kind, r.item))
    if others:

        def caption(r: ManifestRow) -> str:
            what = {"practice": "practice", "check": f"check ({r.language}): answer {r.answers}"}
            text = what.get(r.kind, f"sound check: {r.answers} notes")
            where = f" &middot; {html.escape(r.piece)} {html.escape(_label(r))}" if r.piece else ""
            return f"{html.escape(text)}{where} &middot; {html.escape(r.stimulus_id)}"

        videos = "".join(
            f'<figure><video src="{html.escape(r.file)}" controls preload="metadata" width="360">'
            f"</video><figcaption>{caption(r)}</figcaption></figure>"
            for r in others
        )
        sections.append(
            "<section><h2>Not analysed: practice, attention checks, sound check</h2>"
            f"<div class=row>{videos}</div></section>"
        )
    page = f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><meta name="viewport" content="width=device-width">
<title>m2p-eval stimuli (experimenter only)</title>
<style>body{{font-family:sans-serif;margin:1.5em;max-width:1100px}}.row{{display:flex;gap:1em;flex-wrap:wrap}}
figure{{margin:0}}img{{max-width:100%;margin-top:.5em}}.warn{{background:#fff3cd;padding:.6em}}</style></head>
<body><h1>Stimuli: {len(stimuli)} clips, {len(by_piece)} pieces (and {len(rows) - len(stimuli)} others)</h1>
<p class=warn>Experimenter only: this page names the conditions. Participants see clips by id alone.</p>
{"".join(sections)}
<p><small>made by m2p-eval {__version__} render</small></p></body></html>
"""
    path = clip_dir / "index.html"
    return write_atomically(path, page)
