"""SQLite results store: one row per design x stage x scenario, written as each result lands.

The database lives in the study's output directory (`results.sqlite`). It is opened in WAL mode
and every result is its own committed transaction, so a killed process loses no finished result.
Rows are keyed by (design hash, stage, scenario hash): renaming a design or reordering axes does
not rerun anything, a changed parameter does.
"""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from workbench.errors import SpecError
from workbench.study.result import OK, JobResult, json_safe

DB_NAME = "results.sqlite"

SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS results (
    design_hash TEXT NOT NULL,
    stage TEXT NOT NULL,
    scenario_hash TEXT NOT NULL,
    design TEXT NOT NULL,
    scenario TEXT NOT NULL,
    params TEXT NOT NULL,
    scenario_params TEXT NOT NULL,
    status TEXT NOT NULL,
    metrics TEXT NOT NULL,
    error TEXT,
    artifacts TEXT NOT NULL,
    wall_s REAL,
    started_at REAL,
    finished_at REAL,
    host TEXT,
    version TEXT,
    PRIMARY KEY (design_hash, stage, scenario_hash)
);
"""


@dataclass(frozen=True)
class Row:
    """One stored result."""

    design_hash: str
    stage: str
    scenario_hash: str
    design: str
    scenario: str
    params: dict
    scenario_params: dict
    status: str
    metrics: dict
    error: str | None
    artifacts: dict
    wall_s: float | None
    started_at: float | None
    finished_at: float | None
    host: str | None
    version: str | None

    @property
    def key(self) -> tuple[str, str, str]:
        return (self.design_hash, self.stage, self.scenario_hash)

    @property
    def ok(self) -> bool:
        """Whether the job gave a result (a diverged or fallen design is still one)."""
        return self.status == OK


class Store:
    """The results database of one study output directory."""

    def __init__(self, out_dir: str | Path, create: bool = True):
        self.out_dir = Path(out_dir)
        self.path = self.out_dir / DB_NAME
        if not create and not self.path.exists():
            raise SpecError(str(self.out_dir), DB_NAME, "a study output directory holding results")
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.db = sqlite3.connect(self.path, timeout=30.0)
        self.db.execute("PRAGMA journal_mode=WAL")
        self.db.execute("PRAGMA synchronous=NORMAL")
        self.db.executescript(SCHEMA)
        self.db.commit()

    def close(self) -> None:
        self.db.close()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def get_meta(self, key: str) -> Any:
        row = self.db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return json.loads(row[0]) if row else None

    def set_meta(self, **items: Any) -> None:
        with self.db:
            self.db.executemany(
                "INSERT OR REPLACE INTO meta (key, value) VALUES (?, ?)",
                [(k, json.dumps(json_safe(v))) for k, v in items.items()],
            )

    def claim(self, study_name: str) -> None:
        """Bind the directory to a study; refuse a directory that holds a different study."""
        stored = self.get_meta("study_name")
        if stored is not None and stored != study_name:
            raise SpecError(
                str(self.path),
                "study.name",
                f"the study '{stored}' stored in this directory (choose another --out)",
                study_name,
            )
        self.set_meta(study_name=study_name)

    def put(self, job, result: JobResult, version: str) -> None:
        """Record the result of a job (replacing an earlier attempt), committed immediately."""
        with self.db:
            self.db.execute(
                "INSERT OR REPLACE INTO results VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)",
                (
                    job.design_hash,
                    job.stage,
                    job.scenario_hash,
                    job.design,
                    job.scenario,
                    json.dumps(json_safe(job.params), sort_keys=True),
                    json.dumps(json_safe(job.scenario_params), sort_keys=True),
                    result.status,
                    json.dumps(json_safe(result.metrics), sort_keys=True),
                    result.error,
                    json.dumps(result.artifacts, sort_keys=True),
                    result.wall_s,
                    result.started_at,
                    result.finished_at,
                    result.host,
                    version,
                ),
            )

    def rows(self, keys: Iterable[tuple[str, str, str]] | None = None) -> list[Row]:
        """All rows, or those of the given keys in the given order (missing keys skipped)."""
        cur = self.db.execute("SELECT * FROM results ORDER BY rowid")
        found = {}
        for r in cur.fetchall():
            row = Row(
                *r[:5],
                json.loads(r[5]),
                json.loads(r[6]),
                r[7],
                json.loads(r[8]),
                r[9],
                json.loads(r[10]),
                *r[11:],
            )
            found[row.key] = row
        if keys is None:
            return list(found.values())
        return [found[k] for k in keys if k in found]

    def status_of(self) -> dict[tuple[str, str, str], str]:
        cur = self.db.execute("SELECT design_hash, stage, scenario_hash, status FROM results")
        return {(a, b, c): s for a, b, c, s in cur.fetchall()}
