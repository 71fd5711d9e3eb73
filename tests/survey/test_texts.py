"""Every page of the survey and the admin view, each error page and message among them, rendered
in each language and read as a participant would: no English left on a Japanese page, no
Japanese on an English one. Data (codes, ids, piece names) is marked ``translate="no"``, the
language switch carries its own ``lang``; everything else must be in the page's language."""

from __future__ import annotations

import re
from html.parser import HTMLParser
from pathlib import Path

import pytest
import sqlalchemy as sa
from flask import template_rendered

from m2p_eval.survey import web
from m2p_eval.survey.app import create_app
from m2p_eval.survey.state import survey_state
from m2p_eval.survey.storage import participants
from tests.helpers import tiny_survey_study
from tests.survey_client import Participant

TEMPLATES = Path(web.__file__).parent / "templates"
#: Names and technical terms a Japanese page may show as they are.
KEPT = {
    "m2p-eval",
    "UTC",
    "ID",
    "Prolific",
    "results.csv",
    "M2P_ADMIN_TOKEN",
    "target_participants",
}
SHOWN_ATTRIBUTES = ("aria-label", "title", "placeholder", "alt")
JAPANESE = re.compile(r"[\u3040-\u30ff\u3400-\u9fff\uff01-\uff60]")


class _Reader(HTMLParser):
    """The text a reader meets: text nodes and shown attributes (also the player's messages,
    ``data-text-*``), outside ``translate="no"``, other-language parts, scripts and styles."""

    VOID = {"meta", "link", "input", "br", "img", "source", "hr", "wbr"}

    def __init__(self, language: str) -> None:
        super().__init__(convert_charrefs=True)
        self.language, self.stack, self.texts = language, [], []

    def _skipping(self) -> bool:
        return any(self.stack)

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        skip = (
            tag in ("script", "style")
            or attrs.get("translate") == "no"
            or (attrs.get("lang") not in (None, self.language) and tag != "html")
        )
        if not skip and not self._skipping():
            for key, value in attrs.items():
                if value and (key in SHOWN_ATTRIBUTES or key.startswith("data-text-")):
                    self.texts.append(value)
                if tag == "input" and key == "value" and attrs.get("type") in ("submit", "button"):
                    self.texts.append(value)
        if tag not in self.VOID:
            self.stack.append(skip)

    def handle_endtag(self, tag):
        if tag not in self.VOID and self.stack:
            self.stack.pop()

    def handle_data(self, data):
        if not self._skipping() and data.strip():
            self.texts.append(data.strip())


def untranslated(page: str, language: str) -> list[str]:
    reader = _Reader(language)
    reader.feed(page)
    found = []
    for text in reader.texts:
        if language == "ja":
            words = re.findall(r"[A-Za-z][A-Za-z0-9_.\-]*[A-Za-z0-9]", text)
            found += [f"{w!r} in {text!r}" for w in words if w not in KEPT]
        elif JAPANESE.search(text):
            found.append(repr(text))
    return found


@pytest.fixture
def pages(tmp_path):
    """Every page and error page in each language: (language, what, status, html); and the
    names of the templates that made them."""
    made, apps = [], []

    def record(_sender, template, context, **_extra):
        made.append(template.name)

    def app_for(survey: str, name: str, **kwargs):
        study = tiny_survey_study(tmp_path / name, pieces=2, name=name, survey=survey, **kwargs)
        app = create_app(
            study, f"sqlite:///{tmp_path / name / 'db.sqlite'}", admin_token="t", announce=False
        )
        template_rendered.connect(record, app)
        apps.append(app)
        return app

    out = []
    main = app_for(
        'sound_check = true\nbreak_every = 2\nscreened_code = "SC-1"\nmax_video_reports = 1',
        "main",
        checks=1,
        sounds=2,
    )
    prolific = app_for("require_prolific = true", "prolific")
    full = app_for("max_participants = 1", "full")
    taken = Participant(full)
    taken.enrol()
    taken.rate(*taken.trial(), 3)  # the one place taken: a place counts once a clip is rated
    for language in ("en", "ja"):
        q = f"?lang={language}"

        def add(what, response, language=language):
            out.append((language, what, response.status_code, response.get_data(as_text=True)))

        person = Participant(main, q)
        add("consent", person.first)
        add(
            "consent, not agreed", person.client.post("/consent", data={"csrf_token": person.token})
        )
        person.client.post("/consent", data={"agree": "yes", "csrf_token": person.token})
        add("about", person.client.get("/about"))
        add("about, unanswered", person.client.post("/about", data={"csrf_token": person.token}))
        person.client.post(
            "/about",
            data={
                "csrf_token": person.token,
                "age_group": "30s",
                "instrument_experience": "none",
                "piano_experience": "none",
            },
        )
        add("instructions", person.client.get("/instructions"))
        person.client.post("/instructions", data={"csrf_token": person.token})
        add("sound check", person.client.get("/sound"))
        person.client.post("/sound", data={"count": "9", "csrf_token": person.token})
        add("sound check, wrong", person.client.get("/sound"))
        config = survey_state(main).config
        start = int(_pid(person), 16) % len(config.sounds)
        version = config.sounds[(start + 1) % len(config.sounds)]
        person.client.post(
            "/sound", data={"count": str(version.answers[0]), "csrf_token": person.token}
        )
        add("trial", person.client.get("/trial"))
        person.rate(*person.trial(), 3)
        person.rate(*person.trial(), 3)
        add("pause", person.client.get("/break"))
        person.finish()
        add("done", person.client.get("/done"))
        add("done again", person.client.get("/done?again=1"))

        deaf = Participant(main, q)
        deaf.client.post("/consent", data={"agree": "yes", "csrf_token": deaf.token})
        _set_step(main, deaf, "sound")
        for _ in range(2):
            deaf.client.post("/sound", data={"count": "9", "csrf_token": deaf.token})
        add("screened out", deaf.client.get("/screened"))

        add("not found", person.client.get(f"/no-such-page{q}"))
        add("no CSRF token", main.test_client().post(f"/consent{q}", data={"agree": "yes"}))
        add("Prolific only", prolific.test_client().get(f"/{q}"))
        add("study full", full.test_client().get(f"/{q}"))

        admin = main.test_client()
        login = admin.get(f"/admin{q}")
        add("admin sign-in", login)
        token = Participant.csrf(login.get_data(as_text=True))
        add(
            "admin, wrong token",
            admin.post("/admin/login", data={"token": "x", "csrf_token": token}),
        )
        add("admin results, signed out", admin.get("/admin/results.csv"))
        admin.post("/admin/login", data={"token": "t", "csrf_token": token})
        admin.post("/admin/means", data={"show": "1", "csrf_token": token})
        admin.post("/admin/enrolment", data={"open": "0", "csrf_token": token})
        add("admin", admin.get("/admin"))
        add("enrolment closed", main.test_client().get(f"/{q}"))
        admin.post("/admin/enrolment", data={"open": "1", "csrf_token": token})
    yield out, set(made)
    for app in apps:
        survey_state(app).store.engine.dispose()


def _pid(person) -> str:
    with person.client.session_transaction() as session:
        return session["pid"]


def _set_step(app, person, step: str) -> None:
    with survey_state(app).store.engine.begin() as conn:
        conn.execute(
            sa.update(participants)
            .where(participants.c.participant_id == _pid(person))
            .values(step=step)
        )


def test_every_template_in_both_languages_has_no_untranslated_text(pages):
    out, made = pages
    # every page template was rendered (the two base templates are in every page)
    assert made | {"base.html", "admin_base.html"} == {p.name for p in TEMPLATES.glob("*.html")}
    assert {(language, what) for language, what, _, _ in out} == {
        (language, what) for language in ("en", "ja") for _, what, _, _ in out
    }
    problems = []
    for language, what, _status, page in out:
        assert f'<html lang="{language}">' in page, (language, what)
        problems += [f"{language} {what}: {found}" for found in untranslated(page, language)]
    assert not problems, "\n".join(problems)
    statuses = {(language, what): status for language, what, status, _ in out}
    assert statuses["ja", "not found"] == 404 and statuses["ja", "no CSRF token"] == 400
    assert statuses["ja", "enrolment closed"] == 403 and statuses["ja", "study full"] == 403


def test_the_reader_finds_what_was_left_untranslated():
    """The check itself: an English word on a Japanese page is found; data is not."""
    page = '<html lang="ja"><body><p>回答 Loading</p><code translate="no">M2P-1</code><a lang="en">English</a></body></html>'
    assert untranslated(page, "ja") == ["'Loading' in '回答 Loading'"]
    assert untranslated('<html lang="en"><p>Saved 保存</p></html>', "en") == ["'Saved 保存'"]
    assert untranslated('<html lang="ja"><button data-text-x="Try again">再</button></html>', "ja")
