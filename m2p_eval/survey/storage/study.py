"""Setting the database up for one study: its tables (made once, older ones refused clearly)
and its clips (recorded, and checked unchanged once participants have rated them)."""

from __future__ import annotations

import json

import sqlalchemy as sa
from sqlalchemy.engine import Connection

from m2p_eval.errors import InputError
from m2p_eval.survey.config import Clip, SurveyConfig
from m2p_eval.survey.storage.engine import StoreBase, retried
from m2p_eval.survey.storage.tables import (
    clip_sides,
    clips,
    metadata,
    participants,
    ratings,
    trials,
)


class StudyRecords(StoreBase):
    """The study's tables and clips."""

    def create(self, config: SurveyConfig) -> None:
        """Create the tables (once) and record the study and its clips; refuse another study."""
        # several workers may start at once: creating the tables or recording the same clips
        retried(lambda: metadata.create_all(self.engine), sa.exc.SQLAlchemyError)
        inspector = sa.inspect(self.engine)
        for table in (clips, participants, trials, ratings):
            columns = {c["name"] for c in inspector.get_columns(table.name)}
            missing = sorted({c.name for c in table.columns} - columns)
            if missing:
                raise InputError(
                    f"the database was made by an older m2p-eval (its {table.name} lack "
                    f"{', '.join(missing)}); export its ratings with that version, and use a new "
                    "--db for this one."
                )
        study = f"{config.study.name} (seed {config.study.seed})"
        held = self.setting("study", study)
        if held != study:
            raise InputError(
                f"the database holds the study {held!r}, not {study!r}; use another --db."
            )
        retried(lambda: self._record_clips(config), sa.exc.IntegrityError)
        self.put_setting(
            "replays", str(config.survey.replays)
        )  # for export: what the study allowed
        self.put_setting("design", config.study.design)
        self.put_setting("reading_words", json.dumps(reading_words(config), sort_keys=True))

    def _record_clips(self, config: SurveyConfig) -> None:
        with self.engine.begin() as conn:
            known = {row.clip_id: row for row in conn.execute(sa.select(clips))}
            for clip in config.clips.values():
                row = known.get(clip.clip_id)
                record = _clip_record(clip)
                if row is None:
                    conn.execute(sa.insert(clips).values(**record))
                elif any(getattr(row, key) != value for key, value in record.items()):
                    changed = row.sha256 != record["sha256"] or row.kind != record["kind"]
                    if changed and _rated(conn, clip.clip_id):
                        raise InputError(
                            f"clip {clip.clip_id} changed since participants rated it; keep the "
                            "rendered stimuli of a running study, or start a new database."
                        )
                    conn.execute(
                        sa.update(clips).where(clips.c.clip_id == clip.clip_id).values(**record)
                    )
            _record_sides(conn, config)
            gone = set(known) - set(config.clips)
            started = conn.execute(sa.select(sa.func.count()).select_from(participants)).scalar()
            if gone and started:
                raise InputError(
                    f"{len(gone)} clip(s) that participants were given are no longer in "
                    f"{config.manifest_path}; a running study's stimuli cannot change."
                )


def reading_words(config: SurveyConfig) -> dict[str, int]:
    """Per survey language: the words of the consent and instructions pages' texts as the study
    shows them (the screening's count: Japanese by characters), for its reading floor."""
    from m2p_eval.study.screening import reading_units

    return {
        language: sum(
            reading_units(texts.get(key, ""), language)
            for key in ("consent_body", "instructions_body")
        )
        for language, texts in config.texts.items()
    }


def _record_sides(conn: Connection, config: SurveyConfig) -> None:
    """Side-by-side designs: what each half of every clip shows, inserted or updated."""
    sides = {row.clip_id: dict(row._mapping) for row in conn.execute(sa.select(clip_sides))}
    for clip in config.clips.values():
        record = _side_record(clip)
        if not clip.right_condition or sides.get(clip.clip_id) == record:
            continue
        if clip.clip_id in sides:
            where = clip_sides.c.clip_id == clip.clip_id
            conn.execute(sa.update(clip_sides).where(where).values(**record))
        else:
            conn.execute(sa.insert(clip_sides).values(**record))


def _rated(conn: Connection, clip_id: str) -> bool:
    query = sa.select(sa.func.count()).select_from(ratings).where(ratings.c.clip_id == clip_id)
    return bool(conn.execute(query).scalar())


def _clip_record(clip: Clip) -> dict[str, str]:
    return {
        "clip_id": clip.clip_id,
        "kind": clip.kind,
        "piece": clip.piece,
        "condition": clip.condition,
        "performer": clip.performer,
        "take": clip.take,
        "file": str(clip.path),
        "sha256": clip.sha256,
        "answers": ",".join(str(a) for a in clip.answers),
        "duration_s": clip.duration_s,
    }


def _side_record(clip: Clip) -> dict[str, str]:
    return {
        "clip_id": clip.clip_id,
        "right_condition": clip.right_condition,
        "left_source": clip.left_source,
        "right_source": clip.right_source,
    }
