"""Shared helpers of the benchmarks: QP inputs recorded from real closed-loop runs, and the
results file every benchmark writes (`Results`: its tables, the command and the machine, as JSON
in ``benchmarks/results/NAME.json``, from which `render.py` writes docs/benchmarks.md)."""

from __future__ import annotations

import json
import math
import os
import shlex
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from workbench.config import Design, Scenario
from workbench.machine import machine_info, project_version
from workbench.mpc import MPCController, RecordingController
from workbench.sim.nominal import simulate_nominal

DESIGNS = {"A": "uniform_40ms_x40", "B": "uniform_80ms_x20", "C": "table1", "D": "table2_3"}
PUSH = Scenario.from_dict({"name": "push", "pushes": [{"t": 2.0, "dv": [0.0, 0.1]}]})
#: where each benchmark's results file goes (committed: a few kB each)
RESULTS = Path(__file__).resolve().parent / "results"


def closed_loop_inputs(design: Design, limit: int | None = None) -> list[tuple]:
    """QP inputs of the nominal and the pushed walk of a design (in solve order)."""
    out = []
    for sc in (Scenario(), PUSH):
        rec = RecordingController(MPCController(design))
        simulate_nominal(design, sc, controller=rec)
        out += [inp for _, _, inp in rec.ticks]
    if limit is not None and len(out) > limit:
        out = [out[i] for i in np.linspace(0, len(out) - 1, limit).astype(int)]
    return out


def machine() -> str:
    """The machine in one line for a benchmark's header: CPU model, cores, Python (from
    `workbench.machine.machine_info`, the one description a study records too)."""
    m = machine_info()
    return f"{m['cpu']}, {m['cores']} cores, Python {m['python']}"


def command(script: str, argv: list[str] | None = None) -> str:
    """The command line that ran this benchmark, as a user would type it from the repository
    root (``taskset -c N`` in front when the process is pinned to fewer cores than the machine
    has)."""
    argv = sys.argv[1:] if argv is None else argv
    cmd = shlex.join(["python", f"benchmarks/{Path(script).name}", *argv])
    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    if cpus and len(cpus) < (os.cpu_count() or 0):
        cmd = f"taskset -c {','.join(map(str, cpus))} {cmd}"
    return cmd


def _plain(x):
    """x as JSON: numpy scalars as Python numbers, NaN and infinity as None."""
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer, int)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        x = float(x)
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    return x if x is None or isinstance(x, str) else str(x)


def dumps(x, indent: int = 0) -> str:
    """JSON of x, one key a line, a list of numbers and strings (a table's row, its columns)
    on one line: a results file that reads as its tables and diffs row by row."""
    pad = " " * (indent + 1)
    if isinstance(x, dict) and x:
        body = ",\n".join(f"{pad}{json.dumps(k)}: {dumps(v, indent + 1)}" for k, v in x.items())
        return "{\n" + body + "\n" + " " * indent + "}" + ("\n" if indent == 0 else "")
    if isinstance(x, list) and any(isinstance(v, (dict, list)) for v in x):
        body = ",\n".join(pad + dumps(v, indent + 1) for v in x)
        return "[\n" + body + "\n" + " " * indent + "]"
    return json.dumps(x)


class Results:
    """The results of one benchmark run, written as ``benchmarks/results/NAME.json`` (or `path`).

    The file holds the benchmark's name, the command that ran it (`command`), the date, the
    code's version (`project_version`), the machine (`machine_info`) and the load average
    before and after, the run's wall time, and its tables: each a title, column names, rows of
    numbers or strings, and notes (what a reader needs to read the numbers). `render.py` turns
    them into docs/benchmarks.md; keep them small (a few kB: tables, not traces).

    Args:
        script: the benchmark's ``__file__`` (its stem names the file).
        path: where to write instead (a benchmark's ``--json`` option), None for the default.
        argv: the command's arguments (default ``sys.argv[1:]``).
    """

    def __init__(self, script: str, path: str | Path | None = None,
                 argv: list[str] | None = None):
        self.name = Path(script).stem
        self.path = Path(path) if path else RESULTS / f"{self.name}.json"
        self.command = command(script, argv)
        self._t0 = time.perf_counter()
        self._load0 = os.getloadavg()[0]
        self.tables: list[dict] = []
        self.notes: list[str] = []

    def table(self, title: str, columns: list[str], rows: list[list] | None = None,
              notes: list[str] | None = None) -> list[list]:
        """A new table; returns its row list (append rows to it as they are measured)."""
        t = {"title": title, "columns": list(columns), "rows": rows if rows is not None else [],
             "notes": list(notes or [])}
        self.tables.append(t)
        return t["rows"]

    def note(self, text: str) -> None:
        """A line below the tables (a finding of the run in words, with its numbers)."""
        self.notes.append(text)

    def write(self) -> Path:
        """Write the file (the directory made if needed); returns its path."""
        data = {
            "benchmark": self.name,
            "command": self.command,
            "date": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
            "version": project_version(),
            "machine": machine_info(),
            "load_average": [round(self._load0, 2), round(os.getloadavg()[0], 2)],
            "wall_s": round(time.perf_counter() - self._t0, 1),
            "tables": self.tables,
            "notes": self.notes,
        }
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.path.write_text(dumps(_plain(data)))
        print(f"# results: {self.path}")
        return self.path


def sig(x, digits: int = 3):
    """x rounded to `digits` significant digits (None for None / NaN): the numbers a results
    table shows, without the float noise that would make the file larger."""
    if x is None:
        return None
    x = float(x)
    if not math.isfinite(x):
        return None
    if x == 0:
        return 0.0
    return round(x, digits - 1 - int(math.floor(math.log10(abs(x)))))
