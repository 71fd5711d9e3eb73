"""The clips, served to an enrolled participant or a signed-in experimenter only, by random id,
with validators that say nothing about the file (no size, no time of its own)."""

from __future__ import annotations

from flask import Blueprint, Response, abort, request, send_file, session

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
    # the signed cookie says the server enrolled this browser; the bytes sent are recorded
    # against the participant's trial (one read a request, one write until the clip is whole)
    if known is None or not (session.get("pid") or (session.get("admin") and is_admin_session())):
        abort(404)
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
    participant_id = session.get("pid")
    if participant_id:
        _record_served(participant_id, known.item or clip_id, clip_id, response)
    return response


def _record_served(participant_id: str, item_id: str, file_id: str, response: Response) -> None:
    """Record the bytes this response sends (a 200's whole file, a 206's range; a 304 or a
    HEAD none: what a 304 stands for was sent to this browser before, and recorded then)."""
    if request.method == "HEAD" or response.status_code not in (200, 206):
        return
    if response.status_code == 206:
        part = response.content_range
        if part is None or part.start is None or part.stop is None or part.length is None:
            return
        start, stop, size = part.start, part.stop, part.length
    else:
        size = response.content_length or 0
        start, stop = 0, size
    # a download from the start is counted against the trial (a check by its item id); a
    # revalidation (If-None-Match) is the browser's cache at work, not a download
    survey_state().store.clip_served(
        participant_id,
        item_id,
        file_id,
        start,
        stop,
        size,
        download=start == 0 and request.headers.get("If-None-Match") is None,
        plain=response.status_code == 200 and not _from_player(),
    )


#: The ``Sec-Fetch-Dest`` of a request made by a ``<video>`` or ``<audio>`` element.
PLAYER_DESTINATIONS = frozenset({"video", "audio"})


def _from_player() -> bool:
    """Whether this request looks like a media element's: it asks for a Range (Chromium,
    Firefox, Safari) or its browser names a video or audio element as its destination
    (WebKitGTK's player asks for the whole file, with ``Sec-Fetch-Dest: video``). A script's
    HTTP client sends neither unless it is written to."""
    destination = request.headers.get("Sec-Fetch-Dest", "").lower()
    return "Range" in request.headers or destination in PLAYER_DESTINATIONS
