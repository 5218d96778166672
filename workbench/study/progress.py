"""A plain-text progress bar on stderr: done, failed, ETA. No dependency.

On a terminal the bar redraws in place; otherwise one line is printed per finished job.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO


def _clock(seconds: float) -> str:
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


class Progress:
    """Counts finished jobs of a run and prints the bar after each one."""

    def __init__(self, total: int, skipped: int = 0, stream: TextIO | None = None,
                 enabled: bool = True, width: int = 28):
        self.total, self.skipped = total, skipped
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = enabled and hasattr(self.stream, "isatty") and self.stream.isatty()
        self.width = width
        self.done = self.failed = 0
        self.t0 = time.monotonic()

    def line(self, last: str = "") -> str:
        n = self.done + self.failed
        elapsed = time.monotonic() - self.t0
        eta = "--:--" if n == 0 else _clock(elapsed / n * (self.total - n))
        filled = int(self.width * n / self.total) if self.total else self.width
        bar = "#" * filled + "." * (self.width - filled)
        text = (f"[{bar}] {n}/{self.total}  ok {self.done}  failed {self.failed}  "
                f"elapsed {_clock(elapsed)}  ETA {eta}")
        return f"{text}  {last}" if last else text

    def start(self) -> None:
        if not self.enabled:
            return
        if self.skipped:
            print(f"{self.skipped} results already stored, {self.total} to run",
                  file=self.stream)
        if self.tty:
            self.stream.write(self.line() + "\r")
            self.stream.flush()

    def update(self, ok: bool, label: str = "") -> None:
        if ok:
            self.done += 1
        else:
            self.failed += 1
        if not self.enabled:
            return
        if self.tty:
            self.stream.write("\x1b[2K" + self.line(label)[:200] + "\r")
        else:
            self.stream.write(self.line(label) + "\n")
        self.stream.flush()

    def finish(self) -> None:
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()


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
    stages = " + ".join(f"{st.name} on {plural(len(st.scenarios), 'scenario')}"
                        for st in study.stages)
    return f"{plural(len(study.designs), 'design')} x ({stages}) = {jobs}"
