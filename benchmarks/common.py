"""Shared helpers of the benchmarks: QP inputs recorded from real closed-loop runs."""

from __future__ import annotations

import numpy as np

from workbench.config import Design, Scenario
from workbench.mpc import MPCController, RecordingController
from workbench.sim.nominal import simulate_nominal
from workbench.study.runner import machine_info

DESIGNS = {"A": "uniform_40ms_x40", "B": "uniform_80ms_x20", "C": "table1", "D": "table2_3"}
PUSH = Scenario.from_dict({"name": "push", "pushes": [{"t": 2.0, "dv": [0.0, 0.1]}]})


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
    """The machine in one line for a benchmark's header: CPU model, cores, Python (from the
    package's `machine_info`, the one description a study records too)."""
    m = machine_info()
    return f"{m['cpu']}, {m['cores']} cores, Python {m['python']}"
