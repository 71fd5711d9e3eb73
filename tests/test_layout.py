"""The tree in the study's flow order: each stage imports only earlier stages, no import cycle,
stimuli, survey and analysis never import each other, the layout page's stage table matches the
packages, and the helpers that once had copies exist once."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import m2p_eval

PACKAGE = Path(m2p_eval.__file__).parent
LAYOUT = PACKAGE.parent / "docs" / "conventions.md"  # the documentation's layout page
#: The stages in flow order; a module may import its own stage, earlier ones and SHARED.
FLOW = (
    "music",
    "pose",
    "data",
    "model",
    "evaluation",
    "study",
    "stimuli",
    "survey",
    "analysis",
    "live",
    "demo",
)
SHARED = ("errors", "files", "provenance", "spreadsheet", "command", "__init__")
#: The stages that meet only in files (manifest.csv, the survey's database, results.csv): none
#: of them imports another, so each can be replaced by another tool.
APART = ("stimuli", "survey", "analysis")
#: The registry and the benchmark runner import stages by name only, at run time.
REGISTRIES = ("cli", "bench")


def modules() -> dict[str, Path]:
    return {
        ".".join(path.relative_to(PACKAGE).with_suffix("").parts): path
        for path in PACKAGE.rglob("*.py")
    }


def imports(path: Path) -> set[str]:
    """Every m2p_eval module ``path`` imports, at its top or inside functions."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("m2p_eval"):
            found.add(node.module.removeprefix("m2p_eval").lstrip("."))
            found.update(
                f"{node.module.removeprefix('m2p_eval').lstrip('.')}.{a.name}".lstrip(".")
                for a in node.names
            )
        elif isinstance(node, ast.Import):
            found.update(
                a.name.removeprefix("m2p_eval.")
                for a in node.names
                if a.name.startswith("m2p_eval.")
            )
    return {name for name in found if name}


def stage(module: str) -> str:
    return module.split(".")[0]


def test_each_stage_imports_only_earlier_stages():
    known = modules()
    for module, path in known.items():
        here = stage(module)
        if here in REGISTRIES:
            continue
        for target in imports(path):
            if target not in known and target.rsplit(".", 1)[0] not in known:
                continue  # a name imported from a module, counted by its module
            there = stage(target)
            if there in SHARED or there == here:
                continue
            assert here in FLOW and there in FLOW, (module, target)
            assert FLOW.index(there) < FLOW.index(here), f"{module} imports {target}"


def test_stimuli_survey_and_analysis_never_import_each_other():
    crossings = sorted(
        f"{module} imports {target}"
        for module, path in modules().items()
        if stage(module) in APART
        for target in imports(path)
        if stage(target) in APART and stage(target) != stage(module)
    )
    assert crossings == []


def test_no_import_cycle():
    known = modules()
    graph = {
        m: {t if t in known else t.rsplit(".", 1)[0] for t in imports(p)} & set(known)
        for m, p in known.items()
    }
    state: dict[str, int] = {}

    def visit(node: str, trail: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(graph[node]):
            assert state.get(nxt) != 1, " -> ".join([*trail, node, nxt])
            if nxt not in state:
                visit(nxt, [*trail, node])
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [])


def test_the_layout_pages_stage_table_matches_the_tree():
    text = LAYOUT.read_text(encoding="utf-8")
    table = text[text.index("| stage | package") :].split("\n\n")[0]
    listed = re.findall(r"`m2p_eval/(\w+)/`", table)
    packages = sorted(p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file())
    assert sorted(listed) == packages
    assert [p for p in listed if p in FLOW] == list(FLOW)  # in the study's flow order
    for command in re.findall(r"`m2p-eval ([a-z-]+)", table):
        assert command in __import__("m2p_eval.cli").cli.COMMANDS, command


def occurrences(pattern: str) -> list[str]:
    regex = re.compile(pattern)
    return sorted(
        name for name, path in modules().items() if regex.search(path.read_text(encoding="utf-8"))
    )


def test_the_once_duplicated_helpers_exist_once():
    # the one reader of study.toml, and of the survey's own texts (m2p_eval/study/texts/)
    assert occurrences(r"tomllib") == ["study.schema", "study.survey_texts"]
    assert occurrences(r"hmac\.new\(") == ["study.ids"]  # the id scheme
    assert occurrences(r"def \w*sha256\w*\(") == ["provenance"]  # a file's sha256
    assert occurrences(r"CONDITIONS = \(") == ["study.ids"]
    # a study's seeded choices: a generator seeded from a digest
    assert occurrences(r"default_rng\(int\.from_bytes\(") == ["study.seeding"]
    assert occurrences(r"def read_manifest\w*\(") == ["study.manifest", "survey.config"]
    assert occurrences(r"""f["']# \{[^}]*\}: \{""") == ["provenance"]  # "# key: value" lines
    assert occurrences(r'/ "stimuli"|/ "survey"|STIMULI_DIR =') == ["study.workspace"]
    assert occurrences(r'"survey\.sqlite"') == ["study.workspace"]
    assert occurrences(r"DESIGN\.md") == []  # the product documents its own formats


#: The functions allowed over 80 lines, by module: declarative tables only.
LONG_FUNCTIONS = {
    "analysis.commands.add_analyze",  # the argparse table of `m2p-eval analyze`'s 30 options
}


def test_every_function_fits_on_a_screen_and_every_module_under_600_lines():
    long, big = set(), set()
    for module, path in modules().items():
        text = path.read_text(encoding="utf-8")
        if len(text.splitlines()) > 600:
            big.add(module)
        for node in ast.walk(ast.parse(text)):
            function = isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
            if function and node.end_lineno - node.lineno + 1 > 80:
                long.add(f"{module}.{node.name}")
    assert big == set()
    assert long == set(LONG_FUNCTIONS)


def test_argparse_stays_in_the_command_layer():
    """The library takes settings and paths; only the command modules (``commands.py``, a
    ``*_command.py`` of one command, the registries and the shared ``command.py``) read argparse."""
    layer = [
        name
        for name, path in modules().items()
        if "argparse" in path.read_text(encoding="utf-8")
        and name not in REGISTRIES
        and not name.split(".")[-1].endswith(("commands", "_command", "command"))
    ]
    assert layer == [], layer
