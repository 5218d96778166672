"""The progress of `workbench run` on stderr: done / failed / total, ETA and the current best.

On an interactive terminal it is a live `rich` bar redrawn in place (counts, elapsed, ETA, the
best design so far on the study's main metric). Anywhere else (CI logs, pipes, ``TERM=dumb``) it
falls back to plain lines without escape codes, at a rate fit for long studies: one line every
`PLAIN_EVERY`-th of the jobs or every `PLAIN_SECONDS` seconds, whichever comes first, plus the
last one.

The main metric is the one a schedule search minimises (``[search] minimise``), else
`MAIN_METRIC`, the metric the report ranks designs by. A result counts for "best" when it is ok,
its walk neither diverged nor fell and the metric is a finite number; the best is kept per stage
(the stages' values are not comparable: a full-body walk tracks worse than the CP model) and, in
a search, only on the search's scenario.
"""

from __future__ import annotations

import math
import sys
import time
from typing import TextIO

#: the metric designs are ranked by (the report's `analysis.RANK_METRIC`; lower is better)
MAIN_METRIC = "cp_err_rms_mm"
#: plain mode prints a line each time this fraction of the jobs more have finished ...
PLAIN_EVERY = 1 / 20
#: ... or when this many seconds [s] have passed since the last line
PLAIN_SECONDS = 10.0


def _clock(seconds: float) -> str:
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


def main_metric(study) -> str:
    """The metric "best" is judged on: the search's ``minimise``, else `MAIN_METRIC`."""
    search = getattr(study, "search", None)
    return search["minimise"] if search else MAIN_METRIC


class Best:
    """The best result so far on one metric (lower is better), per stage."""

    def __init__(self, metric: str = MAIN_METRIC, scenario: str | None = None):
        self.metric, self.scenario = metric, scenario
        #: stage -> (value, design, scenario)
        self.by_stage: dict[str, tuple[float, str, str]] = {}

    def offer(self, ok: bool, metrics: dict, design: str, stage: str, scenario: str) -> bool:
        """Count one result; True if it is the stage's new best."""
        v = metrics.get(self.metric)
        lost = bool(metrics.get("diverged") or metrics.get("fell"))
        usable = (ok and not lost and isinstance(v, (int, float)) and not isinstance(v, bool)
                  and math.isfinite(v))
        if not usable or (self.scenario is not None and scenario != self.scenario):
            return False
        old = self.by_stage.get(stage)
        if old is not None and (old[0], old[1]) <= (v, design):
            return False
        self.by_stage[stage] = (float(v), design, scenario)
        return True

    def text(self) -> str:
        """``"best cp_err_rms_mm: A 1.23 (nominal / push); B 8.1 (dart / push)"``, or ``""``."""
        if not self.by_stage:
            return ""
        parts = [f"{d} {v:.3g} ({stage} / {s})" for stage, (v, d, s) in self.by_stage.items()]
        return f"best {self.metric}: " + "; ".join(parts)


class Progress:
    """Counts finished jobs of a run and shows them: a live bar on a terminal, else lines."""

    def __init__(self, total: int, skipped: int = 0, stream: TextIO | None = None,
                 enabled: bool = True, width: int = 28, best: Best | None = None):
        self.total, self.skipped = total, skipped
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.width = width
        self.best = best or Best()
        self.done = self.failed = 0
        self.t0 = self._last_line = time.monotonic()
        self._printed_at = 0  # jobs finished when the last plain line was printed
        self._live = None  # the rich progress, once started
        self.tty = enabled and _interactive(self.stream)

    # --- the plain form (no terminal) ---------------------------------------------------------
    def line(self, last: str = "") -> str:
        """The plain progress line: bar, counts, elapsed, ETA, best, the last job."""
        n = self.done + self.failed
        elapsed = time.monotonic() - self.t0
        eta = "--:--" if n == 0 else _clock(elapsed / n * (self.total - n))
        filled = int(self.width * n / self.total) if self.total else self.width
        bar = "#" * filled + "." * (self.width - filled)
        text = (f"[{bar}] {n}/{self.total}  ok {self.done}  failed {self.failed}  "
                f"elapsed {_clock(elapsed)}  ETA {eta}")
        return "  ".join(t for t in (text, self.best.text(), last) if t)

    def _plain_due(self) -> bool:
        n = self.done + self.failed
        step = max(1, math.ceil(self.total * PLAIN_EVERY))
        return (n >= self.total or n - self._printed_at >= step
                or time.monotonic() - self._last_line >= PLAIN_SECONDS)

    # --- life cycle ---------------------------------------------------------------------------
    def start(self) -> None:
        if not self.enabled:
            return
        if self.skipped:
            print(f"{self.skipped} results already stored, {self.total} to run",
                  file=self.stream)
            self.stream.flush()
        if self.tty and self.total:
            self._live = _rich_progress(self.stream)
            self._task = self._live.add_task("jobs", total=self.total, ok=0, failed=0,
                                             best="")
            self._live.start()

    def update(self, ok: bool, label: str = "", metrics: dict | None = None,
               where: tuple[str, str, str] | None = None) -> None:
        """One job finished; `where` is its (design, stage, scenario), `metrics` its metrics."""
        if ok:
            self.done += 1
        else:
            self.failed += 1
        if where is not None:
            self.best.offer(ok, metrics or {}, *where)
        if not self.enabled:
            return
        if self._live is not None:
            self._live.update(self._task, completed=self.done + self.failed, ok=self.done,
                              failed=self.failed, best=self.best.text())
        elif self._plain_due():
            self.stream.write(self.line(label) + "\n")
            self.stream.flush()
            self._printed_at, self._last_line = self.done + self.failed, time.monotonic()

    def finish(self) -> None:
        if self._live is not None:
            self._live.stop()
            self._live = None


def _interactive(stream) -> bool:
    """Whether `stream` is a terminal that redraws in place (not ``TERM=dumb``, not a pipe,
    whatever FORCE_COLOR says)."""
    if not (hasattr(stream, "isatty") and stream.isatty()):
        return False
    from rich.console import Console

    return Console(file=stream).is_interactive


def _rich_progress(stream):
    """The live bar on `stream`: bar, n/total, ok / failed, elapsed, ETA, best so far."""
    import rich.progress as rp
    from rich.console import Console

    return rp.Progress(
        rp.BarColumn(bar_width=24), rp.MofNCompleteColumn(),
        rp.TextColumn("ok [green]{task.fields[ok]}[/] failed [red]{task.fields[failed]}[/]"),
        rp.TextColumn("elapsed"), rp.TimeElapsedColumn(),
        rp.TextColumn("ETA"), rp.TimeRemainingColumn(compact=True),
        rp.TextColumn("{task.fields[best]}", markup=False),
        console=Console(file=stream), refresh_per_second=4,
        redirect_stdout=False,  # stdout may be a pipe while stderr is the terminal
    )


def plural(n: int, word: str) -> str:
    """``"1 design"``, ``"2 designs"``."""
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


def expansion(study) -> str:
    """How a study expands, with counts that read right: ``"1 design x 1 stage x 2 scenarios =
    2 jobs"``, or, when the stages run different scenarios, ``"3 designs x (nominal on 2
    scenarios + codegen on 1 scenario) = 9 jobs"``."""
    n_scen = len(study.scenarios)
    per_design = sum(len(st.scenarios) for st in study.stages)
    jobs = plural(len(study.designs) * per_design, "job")
    if all(len(st.scenarios) == n_scen for st in study.stages):
        return (f"{plural(len(study.designs), 'design')} x {plural(len(study.stages), 'stage')}"
                f" x {plural(n_scen, 'scenario')} = {jobs}")
    if any(st.designs for st in study.stages):   # stages on some designs: count per stage
        counts = [(st, sum(st.runs(d.name) for d in study.designs)) for st in study.stages]
        total = plural(sum(n * len(st.scenarios) for st, n in counts), "job")
        stages = " + ".join(f"{st.name}: {plural(n, 'design')} on "
                            f"{plural(len(st.scenarios), 'scenario')}" for st, n in counts)
        return f"{plural(len(study.designs), 'design')}; {stages} = {total}"
    stages = " + ".join(f"{st.name} on {plural(len(st.scenarios), 'scenario')}"
                        for st in study.stages)
    return f"{plural(len(study.designs), 'design')} x ({stages}) = {jobs}"
