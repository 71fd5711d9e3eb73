"""`m2p-eval study init` and `m2p-eval render` on a small virtual-pianist set: real clips."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from m2p_eval.cli import main
from m2p_eval.stimuli.blinding import media_bytes
from m2p_eval.stimuli.encode import decode_audio, decode_frames, probe
from m2p_eval.study.manifest import read_manifest
from tests.conftest import small_study_copy


@pytest.fixture(scope="module")
def study(tmp_path_factory, small_study_template):
    return small_study_copy(small_study_template, tmp_path_factory.mktemp("vp"))


@pytest.fixture(scope="module")
def rendered(study) -> Path:
    """The study rendered once, serially, by the command (the tests below read its clips)."""
    out = study.parent / "stimuli"
    assert main(["render", str(study), "--out", str(out)]) == 0
    return out


@pytest.mark.slow  # renders the study
def test_every_clip_plays_at_the_studys_loudness(study, rendered):
    """Each clip's audio, decoded from the MP4 (after AAC), measures the study's loudness_lufs
    within 0.5 LU and peaks under -1 dBTP; a piece's conditions share one gain; the manifest
    says what was measured and the gain (ITU-R BS.1770, tests/stimuli/test_loudness.py)."""
    from m2p_eval.stimuli.loudness import integrated_lufs, true_peak_dbtp
    from m2p_eval.study import read_study

    target = read_study(study).loudness_lufs
    assert target == -23.0  # study init's default
    every = read_manifest(rendered / "manifest.csv")
    assert {r.kind for r in every} == {"stimulus", "practice", "check", "sound"}
    for row in every:
        audio = decode_audio(rendered / row.file)
        assert integrated_lufs(audio, 44100) == pytest.approx(target, abs=0.5), row
        assert true_peak_dbtp(audio) <= -1.0 + 0.1, row  # (AAC's own overshoot: 0.1 dB)
        assert float(row.loudness_lufs) + float(row.gain_db) == pytest.approx(target, abs=0.02)
    gains = {}
    for row in every:
        if row.kind == "stimulus":
            gains.setdefault(row.piece, set()).add(row.gain_db)
    assert all(len(piece) == 1 for piece in gains.values()) and len(gains) == 2
    quiet = [float(r.loudness_lufs) for r in every]
    assert max(quiet) < -26  # the synthesiser's own level: quieter than the target


def test_study_init_lists_every_performer_and_piece(study):
    text = study.read_text()
    assert 'id = "A_P01"' in text and 'id = "B_P01"' in text and "velocity = 64" in text
    assert "# clip length in seconds" in text


@pytest.mark.slow  # renders the study (about 15 s)
def test_render_makes_playable_blind_clips_with_shared_audio(study, rendered, capsys):
    out = rendered
    every = read_manifest(out / "manifest.csv")
    rows = [r for r in every if r.kind == "stimulus"]
    assert len(rows) == 4 and {r.condition for r in rows} == {"human", "generated"}
    for row in every:
        assert row.file == f"{row.stimulus_id}.mp4"
        if row.kind == "stimulus":
            assert row.piece not in row.file and row.condition not in row.file
        info = probe(out / row.file)
        frames = 120 if row.kind == "sound" else 90  # the sound check's 4 s, the clips' 3 s
        assert (info["video_codec"], info["audio_codec"], info["n_frames"]) == (
            "h264",
            "aac",
            frames,
        )
        data = (out / row.file).read_bytes()
        if row.kind == "stimulus":
            assert row.condition.encode() not in data and row.piece.encode() not in data
    sizes = {(out / r.file).stat().st_size for r in every}
    assert len(sizes) == 1  # one byte length for every clip (tests/survey/test_blinding.py)
    assert len({media_bytes(out / r.file) for r in every}) == len(every)  # they were not
    by_piece = {}
    for row in rows:
        by_piece.setdefault(row.piece, []).append(row)
    for pair in by_piece.values():
        assert len({r.start_s for r in pair}) == 1  # one excerpt for both conditions
        sounds = [decode_audio(out / r.file) for r in pair]
        assert np.array_equal(sounds[0], sounds[1]) and np.abs(sounds[0]).max() > 0.001
    gallery = (out / "index.html").read_text()
    assert (
        all(r.stimulus_id in gallery and r.file in gallery for r in rows)
        and "Experimenter only" in gallery
    )
    for piece in by_piece:
        sheet = out / "contact" / f"{piece}.png"
        assert sheet.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and sheet.stat().st_size > 5000
    before = {r.stimulus_id: (out / r.file).stat().st_mtime_ns for r in rows}
    capsys.readouterr()
    assert main(["render", str(study), "--out", str(out)]) == 0
    assert f"0 clips rendered, {len(every)} unchanged" in capsys.readouterr().out
    assert before == {r.stimulus_id: (out / r.file).stat().st_mtime_ns for r in rows}


@pytest.mark.slow  # reads the study rendered above
def test_practice_and_checks_are_made_from_other_stretches_not_stimuli(rendered):
    """The default study: one practice clip and two attention checks (one clip a language),
    each cut from a stretch that no stimulus shows; a check's versions differ only where the
    instruction is drawn."""
    out = rendered
    every = read_manifest(out / "manifest.csv")
    stimuli = {r.piece: r for r in every if r.kind == "stimulus"}
    practice = [r for r in every if r.kind == "practice"]
    checks = [r for r in every if r.kind == "check"]
    assert len(practice) == 1 and len(checks) == 4
    assert {(r.item, r.language) for r in checks} == {
        (item, language) for item in {r.item for r in checks} for language in ("en", "ja")
    }
    for row in practice + checks:
        stimulus = stimuli[row.piece]
        assert row.start_s + row.duration_s <= stimulus.start_s + 1e-6 or (
            row.start_s >= stimulus.start_s + stimulus.duration_s - 1e-6
        )  # never the stretch a stimulus shows
        assert row.stimulus_id not in {s.stimulus_id for s in stimuli.values()}
    for item in {r.item for r in checks}:
        en, ja = sorted((r for r in checks if r.item == item), key=lambda r: r.language)
        assert en.answers == ja.answers and en.answers in {"1", "2", "3", "4", "5"}
        frames = [decode_frames((out / r.file).read_bytes()) for r in (en, ja)]
        differ = np.flatnonzero(
            [np.abs(a.astype(int) - b.astype(int)).mean() > 2 for a, b in zip(*frames, strict=True)]
        )
        assert differ[0] > 0 and len(differ) == 90 // 2 and np.all(np.diff(differ) == 1)
        banner = frames[0][differ[0]]  # the instruction: a dark box across the upper part
        assert banner[48:96].mean() < frames[0][0][48:96].mean() - 20


def test_a_clip_longer_than_the_piece_is_one_sentence(study, tmp_path, capsys):
    long_clip = tmp_path / "study.toml"
    long_clip.write_text(
        study.read_text()
        .replace("clip_s = 3.0", "clip_s = 500.0")
        .replace('"../', f'"{study.parent.parent}/')
    )
    assert main(["render", str(long_clip), "--out", str(tmp_path / "s")]) == 2
    assert "shorter than the 500 s clip" in capsys.readouterr().err


@pytest.mark.slow
def test_parallel_rendering_gives_the_same_files(study, rendered):
    serial, parallel = rendered, study.parent / "parallel"  # the module's render was serial
    assert main(["render", str(study), "--out", str(parallel), "--jobs", "2"]) == 0
    first = {r.stimulus_id: r.sha256 for r in read_manifest(serial / "manifest.csv")}
    second = {r.stimulus_id: r.sha256 for r in read_manifest(parallel / "manifest.csv")}
    assert first == second and len(first) == 12  # byte-identical clips, whoever renders them


@pytest.mark.slow  # renders with the authors' network
def test_an_asap_study_with_the_authors_network(tmp_path, reference_dir, asap_dir):
    assert (
        main(
            [
                "import-weights",
                str(reference_dir / "weights.npz"),
                "--scale",
                str(reference_dir / "scale_factor.txt"),
                "-o",
                str(tmp_path / "authors.pt"),
            ]
        )
        == 0
    )
    chopin = asap_dir / "Chopin/Etudes_op_10/4"
    (tmp_path / "study.toml").write_text(f"""[study]
name = "asap"
model = "authors.pt"
background = "{reference_dir / "canvas.png"}"
conditions = ["generated"]
clip_s = 2.0

[[pieces]]
id = "chopin"
midi = "{chopin / "ADIG02.mid"}"
beats = "{chopin / "ADIG02_annotations.txt"}"
""")
    assert main(["render", str(tmp_path / "study.toml")]) == 0
    rows = read_manifest(tmp_path / "stimuli" / "manifest.csv")
    # without a [survey] table: the default practice clip, no generated checks
    assert sorted((r.kind, r.condition) for r in rows) == [
        ("practice", "generated"),
        ("stimulus", "generated"),
    ]
    assert all(probe(tmp_path / "stimuli" / r.file)["n_frames"] == 60 for r in rows)


def test_missing_files_and_a_pose_that_stops_early(study, tmp_path, capsys):
    text = study.read_text().replace('"../', f'"{study.parent.parent}/')
    missing = tmp_path / "missing.toml"
    missing.write_text(text.replace("A_P01_t1.mid", "nowhere.mid", 1))
    assert main(["render", str(missing)]) == 2
    assert "nowhere.mid does not exist" in capsys.readouterr().err
    pose_line = next(line for line in text.splitlines() if line.startswith("pose = "))
    pose_path = pose_line.split('"')[1]
    lines = Path(pose_path).read_text().splitlines()
    short = tmp_path / "short.csv"
    short.write_text("\n".join(lines[: len(lines) // 2]) + "\n")
    shortened = tmp_path / "short.toml"
    shortened.write_text(text.replace(pose_path, str(short), 1))
    assert main(["render", str(shortened), "--out", str(tmp_path / "s")]) == 2
    assert "expected the pose to cover the performance" in capsys.readouterr().err
    assert not (tmp_path / "s" / "manifest.csv").exists()


@pytest.mark.slow
def test_study_init_from_a_folder_of_performances_is_servable(
    tmp_path, reference_dir, asap_dir, capsys
):
    from m2p_eval.survey.app import create_app
    from m2p_eval.survey.state import survey_state

    authors = tmp_path / "authors.pt"
    weights = ["import-weights", str(reference_dir / "weights.npz"), "--scale"]
    assert main([*weights, str(reference_dir / "scale_factor.txt"), "-o", str(authors)]) == 0
    folder = asap_dir / "Chopin"
    study = tmp_path / "asap" / "study.toml"
    init = ["study", "init", str(folder), "--model", str(authors), "-o", str(study)]
    assert main([*init, "--background", str(reference_dir / "canvas.png"), "--clip-s", "2"]) == 0
    assert "generated condition only" in capsys.readouterr().out
    text = study.read_text()
    assert 'conditions = ["generated"]' in text and "ADIG02_annotations.txt" in text
    assert 'id = "Etudes_op_10_4_ADIG02"' in text and "canvas.png" in text
    assert main(["render", str(study)]) == 0
    every = read_manifest(study.parent / "stimuli" / "manifest.csv")
    rows = [r for r in every if r.kind == "stimulus"]
    assert len(rows) == len(list(folder.rglob("*.mid")))
    assert {r.condition for r in every if r.kind != "sound"} == {"generated"}
    others = sorted(r.kind for r in every if r.kind != "stimulus")
    assert others == ["check"] * 4 + ["practice"] + ["sound"] * 3
    app = create_app(study, admin_token="t", announce=False)
    config = survey_state(app).config
    assert len(config.of_kind("trial")) == len(rows)
    survey_state(app).store.engine.dispose()
    assert main(["study", "init", str(tmp_path / "asap"), "-o", str(tmp_path / "x.toml")]) == 2
    assert "neither a takes.csv" in capsys.readouterr().err


@pytest.mark.slow  # renders three conditions
def test_several_systems_render_each_with_its_own_checkpoint(study, tmp_path, capsys):
    """``study init --model beats=A --model nobeats=B``: three conditions, each system's clips from
    its checkpoint; the system that uses the paper's checkpoint shows exactly the frames that the
    two-condition study's generated clip shows, and every condition of a piece one audio track."""
    import dataclasses

    import torch

    from m2p_eval.model.checkpoint import Checkpoint
    from m2p_eval.model.network import MIDI2Pose
    from m2p_eval.study import read_study, stimulus_id

    data = study.parents[1]
    trained = Checkpoint.load(data / "model.pt")
    torch.manual_seed(3)
    without = MIDI2Pose(dataclasses.replace(trained.config, use_beats=False)).eval()
    Checkpoint(without, trained.normalization).save(tmp_path / "nobeats.pt")
    three = tmp_path / "three" / "study.toml"
    init = ["study", "init", str(data), "-o", str(three), "--clip-s", "3"]
    models = [
        "--model",
        f"beats={data / 'model.pt'}",
        "--model",
        f"nobeats={tmp_path / 'nobeats.pt'}",
    ]
    assert main([*init, *models, "--name", read_study(study).name]) == 0
    assert "2 pieces x 3 conditions (human, beats, nobeats)" in capsys.readouterr().out
    text = three.read_text()
    assert 'conditions = ["human", "beats", "nobeats"]' in text and "[study.models]" in text
    for key in ("practice_trials = 1", "generated_checks = 2", "sound_check = true"):
        text = text.replace(key, key.split("=")[0] + ("= false" if "sound" in key else "= 0"))
    three.write_text(text)  # the stimuli only: practice and checks are tested above
    parsed = read_study(three)
    assert parsed.systems == ("beats", "nobeats") and parsed.survey.generated_checks == 0
    assert parsed.checkpoint("nobeats").resolve() == (tmp_path / "nobeats.pt").resolve()
    assert main(["render", str(three)]) == 0
    out = three.parent / "stimuli"
    rows = [r for r in read_manifest(out / "manifest.csv") if r.kind == "stimulus"]
    assert len(rows) == 6 and {r.condition for r in rows} == {"human", "beats", "nobeats"}
    for row in rows:
        assert row.stimulus_id == stimulus_id(parsed.name, parsed.seed, row.piece, row.condition)
    classic_out = study.parent / "stimuli"
    main(["render", str(study), "--out", str(classic_out)])
    classic = {
        (r.piece, r.condition): r
        for r in read_manifest(classic_out / "manifest.csv")
        if r.kind == "stimulus"
    }
    for piece in {r.piece for r in rows}:
        clips = {r.condition: out / r.file for r in rows if r.piece == piece}
        frames = {c: decode_frames(path.read_bytes()) for c, path in clips.items()}
        reference = decode_frames((classic_out / classic[(piece, "generated")].file).read_bytes())
        assert np.array_equal(frames["beats"], reference)  # the same checkpoint, the same frames
        assert np.abs(frames["beats"].astype(int) - frames["nobeats"]).mean() > 0.1
        sounds = [decode_audio(path) for path in clips.values()]
        assert all(np.array_equal(sounds[0], s) for s in sounds[1:])
