"""The clips, served to an enrolled participant or a signed-in experimenter only, by random id,
with validators that say nothing about the file (no size, no time of its own)."""

from __future__ import annotations

from flask import Blueprint, abort, request, send_file, session

from m2p_eval.study import derived_id
from m2p_eval.survey.admin import is_admin_session
from m2p_eval.survey.state import survey_state

bp = Blueprint("media", __name__)

#: How long a browser may keep a clip (seconds): clips never change under their id.
CLIP_MAX_AGE_S = 7 * 24 * 3600


@bp.get("/clips/<clip_id>.mp4")
def clip(clip_id: str):
    state = survey_state()
    config = state.config
    known = config.media(clip_id)
    # the signed cookie says the server enrolled this browser: no database read per request,
    # one write per download from the first byte
    if known is None or not (session.get("pid") or (session.get("admin") and is_admin_session())):
        abort(404)
    participant_id = session.get("pid")
    first_byte = request.headers.get("Range", "bytes=0-").replace(" ", "").startswith("bytes=0-")
    if participant_id and first_byte and request.headers.get("If-None-Match") is None:
        # a download from the start: counted against the trial (a check by its item id)
        state.store.clip_downloaded(participant_id, known.item or clip_id)
    # validators that say nothing: an ETag keyed by the study's secret seed (not the file's
    # size or time) and one Last-Modified for every clip (the manifest's)
    response = send_file(
        known.path,
        mimetype="video/mp4",
        conditional=True,
        etag=derived_id(config.study.name, config.study.seed, "etag", clip_id, known.sha256),
        last_modified=config.clips_modified,
        max_age=CLIP_MAX_AGE_S,
    )
    response.headers["Cache-Control"] = "private, max-age=604800, immutable"
    response.headers.pop("Content-Disposition", None)
    return response
