"""Mean opinion scores: per piece and condition, the mean of all its ratings with its Student-t
95% interval and the number of votes (ITU-T P.800.2), in per_piece.csv and the report, and the
figure's ``--bars ci``; checked against SciPy's t interval."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from m2p_eval.cli import main


def _results(path) -> pd.DataFrame:
    rng = np.random.default_rng(11)
    rows = []
    for p in range(10):
        for piece in range(3):
            for condition, centre in (("human", 3.8), ("generated", 2.9)):
                if (p + piece) % 7 == 0 and condition == "generated":
                    continue  # unpaired: still a vote for the human clip's MOS
                rating = int(np.clip(round(centre + rng.normal(0, 1.1)), 1, 5))
                rows.append((f"p{p}", f"piece{piece + 1}", condition, rating))
    frame = pd.DataFrame(rows, columns=["participant_id", "piece", "condition", "rating"])
    path.write_text(frame.to_csv(index=False))
    return frame


@pytest.mark.slow  # two analyses with figures
def test_mos_intervals_and_votes_match_scipy(tmp_path):
    results = tmp_path / "results.csv"
    frame = _results(results)
    sd_out, ci_out = tmp_path / "sd", tmp_path / "ci"
    assert main(["analyze", str(results), "-o", str(sd_out)]) == 0
    assert main(["analyze", str(results), "-o", str(ci_out), "--bars", "ci"]) == 0
    table = pd.read_csv(ci_out / "per_piece.csv", comment="#")
    for row in table.itertuples():
        for condition in ("human", "generated"):
            ratings = frame[(frame.piece == row.piece) & (frame.condition == condition)].rating
            low, high = stats.t.interval(
                0.95, len(ratings) - 1, loc=ratings.mean(), scale=stats.sem(ratings)
            )
            assert getattr(row, f"votes_{condition}") == len(ratings)
            assert getattr(row, f"mos_{condition}") == pytest.approx(ratings.mean())
            assert getattr(row, f"mos_low_{condition}") == pytest.approx(low)
            assert getattr(row, f"mos_high_{condition}") == pytest.approx(high)
    assert (table.votes_human > table.n_pairs).any()  # every vote counts, not only the pairs
    report = (ci_out / "report.md").read_text()
    assert "## Mean opinion scores" in report and "95% CI low" in report
    assert "Student-t 95% interval" in report  # the figure's caption says what its bars are
    assert "sample standard deviation" in (sd_out / "report.md").read_text()
    assert (sd_out / "figure.png").read_bytes() != (ci_out / "figure.png").read_bytes()
    pd.testing.assert_frame_equal(table, pd.read_csv(sd_out / "per_piece.csv", comment="#"))
    # the five answers per piece and condition: a chart in the report, the counts in the JSON
    import json

    counts = json.loads((ci_out / "results.json").read_text())["answers_by_piece"]
    for (piece, condition), group in frame.groupby(["piece", "condition"]):
        expected = [int((group.rating == k).sum()) for k in range(1, 6)]
        assert counts[f"{piece} {condition}"] == expected
    assert list(counts)[:2] == ["piece1 human", "piece1 generated"]
    assert "## Answers per piece" in report and (ci_out / "answers_by_piece.png").exists()


def test_bars_refuses_other_values(tmp_path, capsys):
    results = tmp_path / "results.csv"
    _results(results)
    with pytest.raises(SystemExit) as exit_:
        main(["analyze", str(results), "-o", str(tmp_path / "x"), "--bars", "se"])
    assert exit_.value.code == 2 and "--bars" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
