"""Push boundaries of the CP model as fractions of the capture limit (issue 20): the largest push
any controller with the design's freedom could recover from (`workbench.sim.capture`), for each
push group of the `nominal` stage (velocity pushes, a walk that does not turn), from the CP the
design's unpushed run of the stage had at the push time (its stored trace: a design that
tracks its reference worse starts the push elsewhere, 19 mm off for Tables 2-3 at 2.75 s); the
walk's reference where there is no such trace. The program does not depend on the MPC
otherwise, so designs of one walk, freedom and start share one limit (computed once)."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from workbench.config.design import Design
from workbench.errors import WorkbenchError
from workbench.report import analysis as an
from workbench.sim.capture import capture_limit_of
from workbench.study.store import Row
from workbench.study.traces import TRACE_ARTIFACT, load_trace

log = logging.getLogger(__name__)

#: unit vectors of `analysis.push_direction`
DIRECTIONS = {"+y": (0.0, 1.0), "-y": (0.0, -1.0), "+x": (1.0, 0.0), "-x": (-1.0, 0.0)}


class Limits:
    """The capture limits [m/s] of a report's push groups, computed on demand and cached by
    what they depend on (the walk, omega, the soles, the adaptation's freedom, the push)."""

    def __init__(self, rows: list[Row] = (), out_dir: Path | None = None):
        self._cache: dict = {}
        self._bad: set[str] = set()  # designs whose stored parameters do not load (logged)
        #: (design, stage) -> its unpushed run's row (the state a push starts from)
        self._unpushed = {(r.design, r.stage): r for r in rows
                          if r.ok and not r.scenario_params.get("pushes")}
        self._out_dir = out_dir
        self._traces: dict = {}

    def start(self, design: str, stage: str, t: float):
        """The CP [m] of the design's unpushed run at t from its stored trace, or None."""
        r = self._unpushed.get((design, stage))
        if r is None or self._out_dir is None or TRACE_ARTIFACT not in r.artifacts:
            return None
        if r.key not in self._traces:
            try:
                self._traces[r.key] = load_trace(Path(self._out_dir) / r.artifacts[TRACE_ARTIFACT])
            except (OSError, ValueError) as err:
                log.warning("capture limit of %s from its reference: trace unreadable (%s)",
                            design, err)
                self._traces[r.key] = None
        tr = self._traces[r.key]
        if tr is None or "xi" not in tr or "t" not in tr:
            return None
        ts = np.asarray(tr["t"], float)
        i = int(np.searchsorted(ts, t - 1e-9))
        return None if i >= len(ts) else np.asarray(tr["xi"], float)[i]

    def of(self, e: an.Boundary) -> float | None:
        """The limit of a boundary entry's design and push group, None where there is none
        (not the CP model, not a single velocity push, a turning walk)."""
        r = e.largest or (e.first_fail[1] if e.first_fail else None)
        if e.stage != "nominal" or r is None or e.direction not in DIRECTIONS:
            return None
        pushes = r.scenario_params.get("pushes") or []
        if len(pushes) != 1 or "dv" not in pushes[0]:
            return None
        if r.design in self._bad:
            return None
        try:
            design = Design.from_dict(r.params, f"<design {r.design}>")
        except WorkbenchError as err:
            log.warning("no capture limit for design %s: %s", r.design, err)
            self._bad.add(r.design)
            return None
        m = design.mpc
        xi0 = self.start(r.design, e.stage, e.t)
        key = (repr(design.make_walk()), design.omega, m.adapt, m.step_length_min,
               m.step_length_max, m.step_width_min, m.step_width_max, m.t_ss_min, m.t_ss_max,
               m.t_touchdown_min, str(m.preview), e.direction, e.t,
               None if xi0 is None else tuple(xi0.tolist()))
        if key not in self._cache:
            lim = capture_limit_of(design, e.t, DIRECTIONS[e.direction], xi0=xi0)
            self._cache[key] = None if lim is None else lim.v
        return self._cache[key]


def fraction_text(e: an.Boundary, limit: float | None) -> str:
    """The boundary as a percentage of the limit, with the ladder's end (">= 80 %": every push
    tried survived; "< 10 %": the smallest failed); "" without a limit."""
    if not limit:
        return ""
    if e.at_bottom:
        return f"< {e.first_fail[0] / limit:.0%}"
    return (">= " if e.at_top else "") + f"{e.boundary / limit:.0%}"
