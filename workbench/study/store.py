"""SQLite results store: one row per design x stage x scenario, written as each result lands.

The database lives in the study's output directory (`results.sqlite`). It is opened in WAL mode
and every result is its own committed transaction, so a killed process loses no finished result.
Rows are keyed by (design hash, stage, scenario hash): renaming a design or reordering axes does
not rerun anything, a changed parameter does. Beside the key a row keeps what the job read: its
resolved params and the files (``inputs``: role -> [path, SHA-256], `workbench.study.spec.Job`);
a stored result whose resolved design or files differ from the job's now is stale
(`stale_reason`) and runs again, a stored failure too. A store written before the ``inputs``
column existed is migrated in place (the column added, its rows without inputs): such a row is
stale if its job reads files (a robot model, a schedule file), else it is valid while its params
match.

An output directory is this tool's: `check_out_dir` refuses a file, and a non-empty directory
that holds neither a store, nor the lock file of a run (`LOCK_NAME`), nor only a report of this
tool (the committed reports, kept without their database). `OutDirLock` is the one run of a
directory at a time: an exclusive `fcntl.flock` on `LOCK_NAME`, which names its holder (PID,
host, start time); a killed run holds no lock any more, so its lock file is taken over.
"""

from __future__ import annotations

import fcntl
import json
import os
import re
import socket
import sqlite3
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from workbench.errors import SpecError
from workbench.study.result import OK, JobResult, json_safe

DB_NAME = "results.sqlite"
#: the lock file of a run in its output directory (also what marks the directory as a study's)
LOCK_NAME = ".workbench-run.lock"
#: what a report of this tool writes (a directory of only these, with a report.md of this tool,
#: is a study directory whose database was not kept)
#: what a report of this tool holds (`workbench.report.outputs.MANIFEST`: the files it wrote)
REPORT_FILES = {"report.md", "report.html", "results.csv", "figures", "replay", "runs",
                ".report_files.json"}
_OUR_REPORT = re.compile(r"# Study [A-Za-z0-9_.-]+\n\n\d+ results .*generated .* from "
                         + re.escape(DB_NAME))


def _is_our_report(out_dir: Path) -> bool:
    names = {p.name for p in out_dir.iterdir()}
    if not names <= REPORT_FILES or "report.md" not in names:
        return False
    try:
        with open(out_dir / "report.md", encoding="utf-8") as f:
            head = f.read(600)
    except (OSError, UnicodeDecodeError):
        return False
    return _OUR_REPORT.match(head) is not None


def check_out_dir(out_dir: str | Path, source: str = "--out") -> None:
    """Refuse an output directory that is a file, or a non-empty directory this tool did not
    create (no store, no run lock, not only a report of this tool): its files are the user's."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise SpecError(source, "out", "a directory (it is a file)", str(out_dir))
    if not out_dir.is_dir():
        return
    try:
        names = sorted(p.name for p in out_dir.iterdir())
    except OSError as err:
        raise SpecError(source, "out", "a readable directory", f"{out_dir}: "
                        f"{err.strerror}") from None
    if not names or DB_NAME in names or LOCK_NAME in names or _is_our_report(out_dir):
        return
    shown = ", ".join(names[:3]) + (", ..." if len(names) > 3 else "")
    raise SpecError(source, "out", "a new or empty directory, or a study directory of this "
                    f"tool (this one holds other files: {shown}; choose another --out)",
                    str(out_dir))


class OutDirLock:
    """The exclusive lock of a run on its output directory (a context manager).

    Raises SpecError at once, naming the holder, when another process holds it. The lock file
    stays (it is tiny and marks the directory); a lock left by a killed process is free.
    """

    def __init__(self, out_dir: str | Path):
        self.path = Path(out_dir) / LOCK_NAME
        self.fd: int | None = None

    def __enter__(self) -> OutDirLock:
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as err:  # a read-only or full file system, no permission
            raise SpecError(str(self.path.parent), "--out", "a writable output directory "
                            f"(cannot create its lock file: {err.strerror}); the results in it "
                            "are kept") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(fd, 4096, 0).decode("utf-8", "replace").strip()
            os.close(fd)
            try:
                who = json.loads(holder)
                text = (f"PID {who.get('pid')} on {who.get('host')} since "
                        f"{who.get('started')}")
            except (ValueError, AttributeError):
                text = "another process"
            raise SpecError(str(self.path.parent), "out", "a directory no other run is using "
                            f"(it is in use by {text}; wait for it or choose another --out)"
                            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps({"generator": "workbench.study", "pid": os.getpid(),
                                  "host": socket.gethostname(),
                                  "started": time.strftime("%Y-%m-%d %H:%M:%S")}).encode(), 0)
        self.fd = fd
        return self

    def __exit__(self, *exc) -> None:
        if self.fd is not None:
            fcntl.flock(self.fd, fcntl.LOCK_UN)
            os.close(self.fd)
            self.fd = None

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
    inputs TEXT,
    PRIMARY KEY (design_hash, stage, scenario_hash)
);
"""
#: the columns of `results`, in order (a store of an older version gets the last ones added)
COLUMNS = ("design_hash", "stage", "scenario_hash", "design", "scenario", "params",
           "scenario_params", "status", "metrics", "error", "artifacts", "wall_s", "started_at",
           "finished_at", "host", "version", "inputs")
#: params that do not decide a result: the name, the robot model's path (its content is an input)
UNKEYED_PARAMS = ("name", "robot.model")


def _keyed_params(params: dict) -> dict:
    return {k: v for k, v in json_safe(params).items() if k not in UNKEYED_PARAMS}


def display_path(path: str) -> str:
    """A path relative to the working directory when it is below it, else as given."""
    try:
        rel = os.path.relpath(path)
    except ValueError:
        return path
    return path if rel.startswith("..") else rel


def stale_reason(row: Row, job) -> str | None:
    """Why a stored row no longer holds the result of the job (None: it does): a file the job
    reads changed (``models/talos.toml changed``), is read now or no more, the row predates
    the record of inputs, or the resolved design differs (the keys named)."""
    inputs = getattr(job, "inputs", None) or {}
    if row.inputs is None:
        if inputs:
            return "stored without a record of the files it read (an older store)"
    else:
        changed = []
        for role in sorted(set(inputs) | set(row.inputs)):
            now, then = inputs.get(role), row.inputs.get(role)
            if now is None:
                changed.append(f"{role} no longer read")
            elif then is None:
                changed.append(f"{display_path(now[0])} read now")
            elif now[1] != then[1]:
                changed.append(f"{display_path(now[0])} changed")
        if changed:
            return ", ".join(changed)
    now, then = _keyed_params(job.params), _keyed_params(row.params)
    if now != then:
        keys = sorted(k for k in set(now) | set(then) if now.get(k) != then.get(k))
        return "the resolved design changed (" + ", ".join(keys[:4]) + (
            ", ..." if len(keys) > 4 else "") + ")"
    return None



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
    #: role -> [path, sha256] of the files the job read (None: stored by an older version)
    inputs: dict | None = None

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
        try:
            self.db.execute("PRAGMA journal_mode=WAL")
            self.db.execute("PRAGMA synchronous=NORMAL")
            self.db.executescript(SCHEMA)
            self._migrate()
            self.db.commit()
            if self.db.execute("PRAGMA quick_check").fetchone()[0] != "ok":
                raise sqlite3.DatabaseError("quick_check failed")
        except sqlite3.OperationalError as err:  # read-only or full, not damaged
            self.db.close()
            raise SpecError(str(self.out_dir), "--out", "a writable output directory with free "
                            f"space (opening its store failed: {err}); the results in it are "
                            "kept") from None
        except sqlite3.DatabaseError as err:
            self.db.close()
            raise SpecError(str(self.path), DB_NAME, "an intact SQLite results store (it is "
                            f"damaged: {err}; move it aside to rerun every job, or restore a "
                            "copy; it is not replaced)") from None

    def _migrate(self) -> None:
        """Add the columns of `COLUMNS` a store of an older version lacks (``inputs``: NULL).
        A store that takes no writes (read-only: `workbench report` of a kept directory) is
        read as it is, the missing columns as NULL."""
        have = {r[1] for r in self.db.execute("PRAGMA table_info(results)")}
        self._select = []
        for col in COLUMNS:
            if col not in have:
                try:
                    self.db.execute(f"ALTER TABLE results ADD COLUMN {col} TEXT")
                except sqlite3.OperationalError:
                    self._select.append(f"NULL AS {col}")
                    continue
            self._select.append(col)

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
                f"INSERT OR REPLACE INTO results ({', '.join(COLUMNS)}) VALUES "
                f"({', '.join('?' * len(COLUMNS))})",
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
                    json.dumps(json_safe(getattr(job, "inputs", None) or {}), sort_keys=True),
                ),
            )

    def rows(self, keys: Iterable[tuple[str, str, str]] | None = None) -> list[Row]:
        """All rows, or those of the given keys in the given order (missing keys skipped)."""
        cur = self.db.execute(f"SELECT {', '.join(self._select)} FROM results ORDER BY rowid")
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
                *r[11:16],
                json.loads(r[16]) if r[16] is not None else None,
            )
            found[row.key] = row
        if keys is None:
            return list(found.values())
        return [found[k] for k in keys if k in found]

    def status_of(self) -> dict[tuple[str, str, str], str]:
        cur = self.db.execute("SELECT design_hash, stage, scenario_hash, status FROM results")
        return {(a, b, c): s for a, b, c, s in cur.fetchall()}
