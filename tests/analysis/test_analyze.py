"""`m2p-eval analyze`: a paper-sized study (18 participants x 16 pieces x 2 conditions), the
survey's own export, the outputs a reader looks at, and every bad input."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from m2p_eval import cli
from m2p_eval.analysis.corrections import adjust
from m2p_eval.analysis.settings import CORRECTIONS
from m2p_eval.analysis.signed_rank import ZERO_METHODS, signed_rank
from m2p_eval.cli import main
from tests.helpers import tiny_survey_study


def paper_sized(path, seed=1, effect_pieces=4, pieces=16):
    """18 raters x 16 pieces (or ``pieces``); the first pieces' generated motion is rated lower."""
    rng = np.random.default_rng(seed)
    rows = []
    for p in range(18):
        for k in range(pieces):
            shift = 1.0 if k < effect_pieces else 0.0
            for condition, sign in (("human", 1), ("generated", -1)):
                rating = int(np.clip(round(3.2 + sign * shift / 2 + rng.normal(0, 1.1)), 1, 5))
                rows.append(
                    {
                        "participant_id": f"P{p + 1:02d}",
                        "piece": f"piece{k + 1:02d}",
                        "condition": condition,
                        "rating": rating,
                        "response_ms": int(rng.integers(600, 4000)),
                        "watched_s": 15.0,
                    }
                )
    frame = pd.DataFrame(rows)
    frame.to_csv(path, index=False)
    return frame


def test_the_choices_on_the_command_line_are_the_analysis_choices():
    parser = cli.build_parser("analyze")
    (analyze,) = (a for a in parser._subparsers._group_actions[0].choices.values())
    choices = {a.dest: tuple(a.choices) for a in analyze._actions if a.choices}
    assert choices["correction"] == CORRECTIONS and choices["zero_method"] == ZERO_METHODS
    for correction in CORRECTIONS:  # every one the parser offers, the analysis computes
        assert len(adjust(np.array([0.01, 0.04, 0.2]), correction)) == 3


@pytest.mark.slow  # the paper's 18 x 16 study (figures of 16 pieces)
def test_paper_sized_study(tmp_path, capsys):
    frame = paper_sized(tmp_path / "results.csv")
    out = tmp_path / "analysis"
    assert (
        main(
            [
                "analyze",
                str(tmp_path / "results.csv"),
                "-o",
                str(out),
                "--equivalence-margin",
                "0.5",
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    table = pd.read_csv(out / "per_piece.csv", comment="#")
    assert list(table.columns[:13]) == [
        "piece",
        "n_pairs",
        "mean_human",
        "sd_human",
        "mean_generated",
        "sd_generated",
        "median_human",
        "median_generated",
        "statistic",
        "p_value",
        "p_adjusted",
        "rank_biserial",
        "significant",
    ]
    assert len(table) == 16 and set(table.n_pairs) == {18}
    wide = frame.pivot_table(
        index=["piece", "participant_id"], columns="condition", values="rating"
    )
    for row in table.itertuples():
        d = (wide.loc[row.piece]["human"] - wide.loc[row.piece]["generated"]).to_numpy()
        assert row.p_value == pytest.approx(signed_rank(d).p_value, rel=1e-9)
        assert row.mean_human == pytest.approx(wide.loc[row.piece]["human"].mean())
        assert row.sd_generated == pytest.approx(wide.loc[row.piece]["generated"].std(ddof=1))
    same = int((~table.significant).sum())
    sentence = f"no significant difference for {same} of 16 pieces (p >= 0.05)"
    assert sentence in printed and table.significant.iloc[:4].sum() >= 3
    report = (out / "report.md").read_text()
    assert (
        sentence[0].upper() + sentence[1:] in report and "two-sided Wilcoxon signed-rank" in report
    )
    assert "equivalence margin of ±0.5" in report and "scipy" in report
    html = (out / "report.html").read_text()
    # the figure, the answers per condition and per piece
    assert html.count("data:image/png;base64,") == 3 and "<table>" in html
    data = json.loads((out / "results.json").read_text())
    assert data["summary"] == sentence and len(data["per_piece"]) == 16
    png = (out / "figure.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and (out / "figure.pdf").read_bytes()[:5] == b"%PDF-"
    width = int.from_bytes(png[16:20], "big")
    assert width > 1500  # 200 dpi, about 10 inches for 16 pieces
    assert (out / "answers.png").exists() and (out / "flags.csv").exists()
    first = (out / "per_piece.csv").read_bytes()
    assert (
        main(
            [
                "analyze",
                str(tmp_path / "results.csv"),
                "-o",
                str(out),
                "--equivalence-margin",
                "0.5",
            ]
        )
        == 0
    )
    assert (out / "per_piece.csv").read_bytes() == first  # the same inputs give the same file


@pytest.mark.slow
def test_corrections_are_reported_beside_raw_p(tmp_path, capsys):
    paper_sized(tmp_path / "results.csv")
    for correction in ("holm", "bonferroni", "fdr_bh"):
        out = tmp_path / correction
        assert (
            main(
                [
                    "analyze",
                    str(tmp_path / "results.csv"),
                    "-o",
                    str(out),
                    "--correction",
                    correction,
                ]
            )
            == 0
        )
        table = pd.read_csv(out / "per_piece.csv", comment="#")
        assert (table.p_adjusted >= table.p_value - 1e-12).all()
        assert (table.significant == (table.p_adjusted < 0.05)).all()
        assert f"{correction}-adjusted p >= 0.05" in capsys.readouterr().out
    bonferroni = pd.read_csv(tmp_path / "bonferroni" / "per_piece.csv", comment="#")
    assert np.allclose(bonferroni.p_adjusted, np.minimum(1, bonferroni.p_value * 16))


@pytest.mark.slow
def test_power_analysis(tmp_path, capsys):
    paper_sized(tmp_path / "results.csv")
    out = tmp_path / "analysis"
    assert (
        main(
            [
                "analyze",
                str(tmp_path / "results.csv"),
                "-o",
                str(out),
                "--power",
                "--simulations",
                "200",
            ]
        )
        == 0
    )
    power = pd.read_csv(out / "power.csv", comment="#")
    assert len(power) == 16 and (power.n200 >= power.n6 - 0.1).all()
    assert "participants" in (out / "report.md").read_text().split("## Power")[1]
    assert (out / "power.png").exists()


@pytest.mark.slow  # two analyses with their figures
def test_flagged_raters_are_listed_and_can_be_excluded(tmp_path, capsys):
    frame = paper_sized(tmp_path / "results.csv", pieces=6)
    frame.loc[frame.participant_id == "P03", "rating"] = 3
    frame.loc[frame.participant_id == "P07", "response_ms"] = 100
    frame.to_csv(tmp_path / "results.csv", index=False)
    out = tmp_path / "kept"
    assert main(["analyze", str(tmp_path / "results.csv"), "-o", str(out)]) == 0
    assert "2 participant(s) flagged" in capsys.readouterr().out
    assert set(pd.read_csv(out / "per_piece.csv", comment="#").n_pairs) == {18}
    out = tmp_path / "dropped"
    assert (
        main(["analyze", str(tmp_path / "results.csv"), "-o", str(out), "--exclude-failed-checks"])
        == 0
    )
    assert "excluded 2 flagged participant(s): P03, P07" in capsys.readouterr().out
    assert set(pd.read_csv(out / "per_piece.csv", comment="#").n_pairs) == {16}
    flags = pd.read_csv(out / "flags.csv", comment="#")
    assert list(flags.participant_id) == ["P03", "P07"] and flags.excluded.all()
    assert "Excluded (--exclude-failed-checks): 2" in (out / "report.md").read_text()


@pytest.mark.slow  # a survey taken, exported and analysed
def test_the_surveys_export_is_what_analyze_reads(tmp_path, capsys):
    from m2p_eval.survey.app import create_app
    from m2p_eval.survey.state import survey_state
    from tests.survey_client import Participant

    study = tiny_survey_study(tmp_path, pieces=3)
    app = create_app(study, admin_token="t", announce=False)
    for k in range(4):
        person = Participant(app)
        person.enrol()
        person.finish(rating_of=lambda clip, k=k: 1 + (int(clip, 16) + k) % 5)
    survey_state(app).store.engine.dispose()
    assert main(["export", str(study), "-o", str(tmp_path / "results.csv")]) == 0
    assert main(["analyze", str(tmp_path / "results.csv"), "-o", str(tmp_path / "analysis")]) == 0
    table = pd.read_csv(tmp_path / "analysis" / "per_piece.csv", comment="#")
    assert list(table.piece) == ["piece01", "piece02", "piece03"] and set(table.n_pairs) == {4}
    assert "input says: made_by: m2p-eval" in (tmp_path / "analysis" / "report.md").read_text()


def _write(path, text):
    path.write_text(text)
    return str(path)


BAD = [
    ("missing", None, "does not exist; expected the survey's results.csv"),
    ("empty", "", "is empty; expected a header"),
    ("header only", "participant_id,piece,condition,rating\n", "has a header but no ratings"),
    (
        "columns",
        "participant,piece,cond,rating\na,b,human,3\n",
        "lacks the column(s) participant_id, condition; required are participant_id, piece, condition, rating",
    ),
    (
        "ratings",
        "participant_id,piece,condition,rating\na,p,human,3\na,p,generated,6\nb,p,human,x\nb,p,generated,2.5\n",
        "rating must be a whole number from 1 to 5 or one of the five answers' texts; line(s) 3 ('6'), 4 ('x'), 5 ('2.5')",
    ),
    (
        "duplicates",
        "participant_id,piece,condition,rating\na,p,human,3\na,p,human,4\na,p,generated,2\n",
        "1 participant(s) rated one clip more than once (first: participant a, piece p, human, lines 2, 3)",
    ),
    (
        "blank id",
        "participant_id,piece,condition,rating\n,p,human,3\n",
        "participant_id is empty on line(s) 2",
    ),
]


@pytest.mark.parametrize(("name", "text", "message"), BAD, ids=[b[0] for b in BAD])
def test_bad_input_is_one_sentence_and_writes_nothing(tmp_path, capsys, name, text, message):
    path = str(tmp_path / "results.csv") if text is None else _write(tmp_path / "results.csv", text)
    out = tmp_path / "analysis"
    assert main(["analyze", path, "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and "Traceback" not in err, err
    assert not out.exists()


def test_bad_options_and_the_ways_out(tmp_path, capsys):
    path = _write(
        tmp_path / "results.csv",
        "# made by hand\nparticipant_id,piece,condition,rating\n"
        "a,p,real,3\na,p,model,2\na,p,model,1\nb,p,real,4\nb,p,model,4\n",
    )
    out = str(tmp_path / "analysis")
    for argv, message in [
        (["--alpha", "1.5"], "--alpha 1.5: expected a number between 0 and 1"),
        (["--format", "pdf"], "--format 'pdf': expected some of md, html, json"),
        (["--condition-map", "real=people"], "expected NAME=human or NAME=generated"),
        (["--equivalence-margin", "0"], "expected a positive number of rating points"),
    ]:
        assert main(["analyze", path, "-o", out, *argv]) == 2
        assert message in capsys.readouterr().err
    mapped = ["--condition-map", "real=human,model=generated"]
    assert main(["analyze", path, "-o", out, *mapped]) == 2
    assert "--keep first or --keep last" in capsys.readouterr().err
    assert main(["analyze", path, "-o", out, *mapped, "--keep", "first"]) == 0
    table = pd.read_csv(tmp_path / "analysis" / "per_piece.csv", comment="#")
    assert table.n_pairs.tolist() == [2] and table.mean_generated.tolist() == [3.0]
    assert (
        "duplicates dropped (--keep first): 1" in (tmp_path / "analysis" / "report.md").read_text()
    )
