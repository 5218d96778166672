"""The result of one study job: what a stage returns, the executors carry and the store keeps.

`JobResult` is frozen and typed; `to_dict` / `from_dict` are its transport form (pipes, Dask
tasks, the isolated child process). `json_safe` is the one conversion of metrics and parameters
to plain JSON values.
"""

from __future__ import annotations

import math
import socket
import time
import traceback
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

#: the statuses a job can end with; a design that diverges or falls is OK (a result)
OK, FAILED = "ok", "failed"
STATUSES = (OK, FAILED)


def json_safe(obj: Any) -> Any:
    """Plain JSON values: numpy scalars and arrays as Python numbers and lists, tuples as lists,
    NaN and infinities as None, keys as strings."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if hasattr(obj, "tolist") and callable(obj.tolist):  # numpy scalar or array
        return json_safe(obj.tolist())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def error_text(err: BaseException) -> str:
    """One line naming an exception and where it was raised: ``Type: message (at file:line)``."""
    tb = traceback.extract_tb(err.__traceback__)
    where = f" (at {Path(tb[-1].filename).name}:{tb[-1].lineno})" if tb else ""
    return f"{type(err).__name__}: {err}{where}"


@dataclass(frozen=True)
class JobResult:
    """What one design x stage x scenario job gave.

    ``metrics`` are plain JSON values (`json_safe`), ``artifacts`` map a name to a file path
    relative to the job's work directory (to the study output directory once stored), ``wall_s``
    [s] is the job's own wall time, ``started_at`` / ``finished_at`` are Unix times [s] and
    ``host`` the machine that ran it.
    """

    status: str
    metrics: dict = field(default_factory=dict)
    artifacts: dict = field(default_factory=dict)
    error: str | None = None
    wall_s: float | None = None
    started_at: float | None = None
    finished_at: float | None = None
    host: str | None = None

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(f"job status {self.status!r}, expected one of {', '.join(STATUSES)}")

    @property
    def ok(self) -> bool:
        return self.status == OK

    @classmethod
    def success(cls, metrics: dict, artifacts: dict, wall_s: float) -> JobResult:
        return cls(OK, json_safe(metrics), dict(artifacts), None, wall_s)

    @classmethod
    def failure(cls, reason: str, wall_s: float | None = None) -> JobResult:
        """A failed result with its reason, finished now on this host."""
        return cls(FAILED, error=reason, wall_s=wall_s).stamped(
            time.time() - (wall_s or 0.0))

    def stamped(self, started_at: float) -> JobResult:
        """The result with its start time, finish time (now) and host filled in."""
        return replace(self, started_at=started_at, finished_at=time.time(),
                       host=socket.gethostname())

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> JobResult:
        return cls(**d)
