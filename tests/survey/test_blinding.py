"""Blinding through the real server: every clip a participant can fetch has one byte length, and
no header (size, range, validators, time) tells a clip's condition, piece or rendering order."""

from __future__ import annotations

import re

import pytest

from m2p_eval.cli import main
from m2p_eval.stimuli.blinding import media_bytes
from m2p_eval.stimuli.encode import probe
from m2p_eval.study import Workspace, clip_path, read_manifest
from m2p_eval.survey.server import production_server
from m2p_eval.survey.simulate import SimulatedParticipant
from tests.conftest import small_study_copy

pytestmark = pytest.mark.slow  # a render and a gunicorn server: the full suite only

#: Headers that follow the time of the request (the session cookie is refreshed), or that are
#: unique to each clip by design (ETag, checked below), whatever the clip shows.
PER_RESPONSE = {"date", "expires", "set-cookie", "etag"}


@pytest.fixture(scope="module")
def rendered(tmp_path_factory, small_study_template):
    study = small_study_copy(small_study_template, tmp_path_factory.mktemp("blind"))
    # the simulated participant below answers at once: this test is about what it receives
    text = study.read_text().replace("min_watch_fraction = 1.0", "min_watch_fraction = 0.0")
    text = text.replace("sound_check = true", "sound_check = false")
    study.write_text(text)
    assert main(["render", str(study)]) == 0
    return study


def test_rendered_clips_are_one_length_and_still_valid_mp4s(rendered):
    manifest = Workspace.of(rendered).manifest()
    rows = read_manifest(manifest)
    paths = [clip_path(manifest, r) for r in rows]
    sizes = {p.stat().st_size for p in paths}
    assert len(sizes) == 1 and sizes.pop() % 4096 == 0
    # the padding hides a real difference: unpadded, the clips differ in length
    assert len({media_bytes(p) for p in paths}) == len(paths)
    for path in paths:
        info = probe(path)
        assert (info["video_codec"], info["audio_codec"]) == ("h264", "aac")
        assert path.read_bytes()[4:8] == b"ftyp"  # fast start: the moov box stays first
    assert f"clip_bytes: {paths[0].stat().st_size}" in manifest.read_text()
    # rendering again keeps every clip (their hashes are of the padded files)
    assert main(["render", str(rendered)]) == 0


def test_the_server_gives_every_clip_the_same_length_and_headers(rendered, tmp_path):
    every = read_manifest(Workspace.of(rendered).manifest())
    rows = {r.stimulus_id: r for r in every if r.kind == "stimulus"}
    seen: dict[str, dict[str, dict[str, str]]] = {}

    def look(clip: str, video: bytes | None) -> int:
        """As the browser would: a probe of the first byte, a whole fetch, a revalidation."""
        session = person.session
        base_url = f"{base}/clips/{clip}.mp4"
        first = session.get(base_url, headers={"Range": "bytes=0-0"})
        whole = session.get(base_url)
        again = session.get(base_url, headers={"If-None-Match": whole.headers["ETag"]})
        assert (first.status_code, whole.status_code, again.status_code) == (206, 200, 304)
        seen[clip] = {
            "probe": {k.lower(): v for k, v in first.headers.items()},
            "whole": {k.lower(): v for k, v in whole.headers.items()},
            "length": {"bytes": str(len(whole.content))},
        }
        return 3

    with production_server(rendered.resolve(), f"sqlite:///{tmp_path / 's.db'}", workers=1) as (
        base,
        _server,
    ):
        person = SimulatedParticipant(base, look, prolific_pid="blind-1", seed=1)
        person.run()
    stimuli = [c for c in seen if c in rows]
    assert sorted(stimuli) == sorted(rows)
    # and the practice and both checks were fetched too (render made them; one length for all)
    assert len(seen) == len(rows) + sum(r.kind == "practice" for r in every) + len(
        {r.item for r in every if r.kind == "check"}
    )
    # everything the browser receives but the per-response headers is the same for every clip
    received = {
        clip: tuple(
            sorted(
                (part, key, value)
                for part, headers in views.items()
                for key, value in headers.items()
                if key not in PER_RESPONSE
            )
        )
        for clip, views in seen.items()
    }
    assert len(set(received.values())) == 1, "some header or size differs between clips"
    size = int(seen[stimuli[0]]["length"]["bytes"])
    assert seen[stimuli[0]]["probe"]["content-range"] == f"bytes 0-0/{size}"
    etags = [views["whole"]["etag"] for views in seen.values()]
    assert len(set(etags)) == len(etags)  # unique, and from the study's secret, not size or time
    assert not any(str(size) in tag or re.search(r"\d{9,}", tag) for tag in etags)
    # so no threshold on anything received orders one condition above the other in any piece
    for piece in {r.piece for r in rows.values()}:
        human, generated = (
            int(seen[c]["length"]["bytes"])
            for condition in ("human", "generated")
            for c, r in rows.items()
            if r.piece == piece and r.condition == condition
        )
        assert human == generated
