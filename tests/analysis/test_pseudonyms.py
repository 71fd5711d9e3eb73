"""Raters kept anonymous: a Google Forms export that holds e-mail addresses (its participant
column, a contact column) and a comment box is analysed, and no output holds an address; the
participants are keyed pseudonyms (HMAC-SHA256 of the address, checked with Python's hmac), the
same with the same key; the unused columns get a warning that names them."""

from __future__ import annotations

import hashlib
import hmac
import re
import stat

import numpy as np
import pandas as pd
import pytest

from m2p_eval.analysis.pseudonyms import KEY_FILE, is_free_text
from m2p_eval.cli import main
from m2p_eval.study.schema import RATING_LABELS

PIECES, PEOPLE = 4, 8
ADDRESS = re.compile(rb"[A-Za-z0-9._%+-]+@[A-Za-z0-9.-]+\.[A-Za-z]{2,}")


def _forms_export(folder) -> tuple[str, str, pd.DataFrame]:
    """A Forms-like wide file (a row a participant, text answers), its key, and the ratings."""
    rng = np.random.default_rng(5)
    rows, answers = [], []
    for p in range(PEOPLE):
        row = {
            "Timestamp": f"2026/12/16 10:{p:02d}:07 AM GMT",
            "Email Address": f"p{p:02d}@uni.example",
        }
        for k in range(PIECES):
            for condition, shift in (("human", 0.7), ("generated", -0.5)):
                value = 3 if p == 0 else int(np.clip(round(3 + shift + rng.normal()), 1, 5))
                row[f"Clip {k + 1} {condition}"] = RATING_LABELS[value].capitalize()
                answers.append((f"p{p:02d}@uni.example", f"piece{k + 1}", condition, value))
        row["Contact e-mail (optional)"] = f"Someone.Else{p}@mail.example" if p % 2 else ""
        row["Any other comments?"] = f"the {p + 1}th clip looked a little stiff to me, honestly"
        rows.append(row)
    path = folder / "forms.csv"
    pd.DataFrame(rows).to_csv(path, index=False)
    key = pd.DataFrame(
        [
            (f"Clip {k + 1} {c}", f"piece{k + 1}", c)
            for k in range(PIECES)
            for c in ("human", "generated")
        ],
        columns=["column", "piece", "condition"],
    )
    key.to_csv(folder / "key.csv", index=False)
    ratings = pd.DataFrame(answers, columns=["participant_id", "piece", "condition", "rating"])
    return str(path), str(folder / "key.csv"), ratings


def _outputs(folder) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.slow  # three analyses with figures and reports
def test_a_forms_export_with_addresses_leaves_none_in_any_output(tmp_path, capsys):
    results, key, ratings = _forms_export(tmp_path)
    out = tmp_path / "out"
    assert main(["analyze", results, "--wide", key, "-o", str(out)]) == 0
    said = capsys.readouterr()
    console = said.out + said.err
    assert "column 'Contact e-mail (optional)' holds e-mail addresses" in console
    assert "column 'Any other comments?' holds free text" in console
    assert "participant ids replaced by keyed pseudonyms" in console
    files = _outputs(out)
    assert {"report.md", "report.html", "results.json", "flags.csv", "per_piece.csv"} <= set(files)
    for name, data in files.items():
        assert not ADDRESS.search(data), name
        assert b"uni.example" not in data and b"mail.example" not in data, name
        assert b"stiff to me" not in data, name
    # the key: 32 random bytes beside the ratings, its owner's only; the pseudonym its HMAC
    key_file = tmp_path / KEY_FILE
    assert stat.S_IMODE(key_file.stat().st_mode) == 0o600
    secret = bytes.fromhex(key_file.read_text().strip())
    assert len(secret) == 32
    expected = "rater-" + hmac.new(secret, b"p00@uni.example", hashlib.sha256).hexdigest()[:12]
    flags = pd.read_csv(out / "flags.csv", comment="#")
    assert list(flags["participant_id"]) == [expected]  # p00 gave every clip "I can't tell"
    assert "participants: keyed pseudonyms" in files["per_piece.csv"].decode()
    # the numbers are those of the same ratings under their addresses, read as our own file
    truth = tmp_path / "truth" / "results.csv"
    truth.parent.mkdir()
    ratings.to_csv(truth, index=False)
    assert main(["analyze", str(truth), "-o", str(tmp_path / "truth_out")]) == 0
    columns = ["piece", "n_pairs", "statistic", "p_value", "mean_human", "mean_generated"]
    pd.testing.assert_frame_equal(
        pd.read_csv(out / "per_piece.csv", comment="#")[columns],
        pd.read_csv(tmp_path / "truth_out" / "per_piece.csv", comment="#")[columns],
    )
    # a participant column of addresses is pseudonymised in the survey's own layout too
    truth_flags = pd.read_csv(tmp_path / "truth_out" / "flags.csv", comment="#")
    assert truth_flags["participant_id"].str.fullmatch(r"rater-[0-9a-f]{12}").all()
    # the same key, the same pseudonyms: a second run writes the same tables
    again = tmp_path / "again"
    assert main(["analyze", results, "--wide", key, "-o", str(again)]) == 0
    assert _outputs(again)["flags.csv"] == files["flags.csv"]
    other = tmp_path / "other.key"
    other.write_text("ab" * 32)
    assert (
        main(
            [
                "analyze",
                results,
                "--wide",
                key,
                "--pseudonym-key",
                str(other),
                "-o",
                str(tmp_path / "o"),
            ]
        )
        == 0
    )
    assert pd.read_csv(tmp_path / "o" / "flags.csv", comment="#")["participant_id"][0] != expected


def test_a_bad_pseudonym_key_is_one_sentence(tmp_path, capsys):
    results, key, _ = _forms_export(tmp_path)
    bad = tmp_path / "bad.key"
    bad.write_text("not hex")
    out = tmp_path / "out"
    argv = ["analyze", results, "--wide", key, "--pseudonym-key", str(bad), "-o", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"{bad}: expected a pseudonym key of at least 32 hex digits." in err
    assert "Traceback" not in err and not out.exists()


def test_free_text_is_told_from_answers_from_a_list():
    comments = ["it felt a bit robotic to me", "", "the wrists moved too much here", "ok, fine"]
    assert is_free_text(pd.Series(comments))
    assert is_free_text(
        pd.Series(["手首の動きがとても不自然に見えました", "ロボットのような動きでした", "よい"])
    )
    answers = ["Probably human", "Clearly generated", "I can't tell", "Probably human"] * 3
    assert not is_free_text(pd.Series(answers))
    assert not is_free_text(pd.Series(["the same long answer from a list"] * 6))
    times = [
        f"2026/12/16 10:{m:02d}:{s:02d} AM GMT" for m, s in zip(range(9), range(9, 18), strict=True)
    ]
    assert not is_free_text(pd.Series(times))  # Google Forms' Timestamp: all different
    assert not is_free_text(pd.Series(["", ""])) and not is_free_text(pd.Series(["5f3a9c2e81"] * 4))


@pytest.mark.slow  # two analyses with reports
def test_ids_of_every_spelling_and_addresses_in_the_header_never_reach_an_output(tmp_path):
    """A file in the survey's own layout whose ids are e-mail addresses in other spellings, or
    Prolific ids, and whose ``#`` lines name the exporter's address: every id becomes a
    pseudonym (each of these raters is flagged, so flags.csv and the reports list them all),
    and the address in the header becomes [address]."""
    people = [
        "alice@example.рф",
        "frank@例え.テスト",
        "bob＠example.com",
        "carol(at)example.com",
        "dan%40example.com",
        "erin@localhost",
        "5f1d2c3b4a5e6f7a8b9c0d1e",  # a Prolific id
    ]
    rows = [
        (person, f"piece{k}", condition, 3, 1, 2)  # the same answer everywhere, a check failed
        for person in people
        for k in range(1, 5)
        for condition in ("human", "generated")
    ]
    frame = pd.DataFrame(
        rows,
        columns=["participant_id", "piece", "condition", "rating", "checks_failed", "checks_total"],
    )
    path = tmp_path / "results.csv"
    path.write_text("# exported by bob.smith@example.org\n" + frame.to_csv(index=False))
    out = tmp_path / "out"
    assert main(["analyze", str(path), "-o", str(out)]) == 0
    flags = pd.read_csv(out / "flags.csv", comment="#")
    assert len(flags) == len(people) and flags["participant_id"].str.startswith("rater-").all()
    for name, data in _outputs(out).items():
        text = data.decode("utf-8", errors="replace")
        assert "bob.smith" not in text, name
        for person in people:
            assert person not in text and person.split("@")[0] + "@" not in text, (name, person)
    assert "input says: exported by [address]" in (out / "report.md").read_text()


def test_a_dataframe_of_ratings_that_needs_pseudonyms_needs_its_key_named(tmp_path):
    from m2p_eval.analysis import Reading, analyze
    from m2p_eval.errors import InputError

    frame = pd.DataFrame(
        {
            "participant_id": ["a@x.org", "a@x.org", "b@x.org", "b@x.org"],
            "piece": "p1",
            "condition": ["human", "generated"] * 2,
            "rating": [4, 2, 5, 1],
        }
    )
    with pytest.raises(InputError, match=r"Reading\(pseudonym_key=PATH\)"):
        analyze(frame)
    result = analyze(frame, reading=Reading(pseudonym_key=tmp_path / "key"))
    assert (tmp_path / "key").is_file() and result.tables["per_piece.csv"]["n_pairs"][0] == 2
