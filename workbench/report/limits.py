"""Push boundaries of the CP model as fractions of the capture limit (issue 20): the largest push
any controller with the design's freedom could recover from (`workbench.sim.capture`), for each
push group of the `nominal` stage (velocity pushes, a walk that does not turn). The program
does not depend on the MPC's schedule or weights, so designs that differ only there share one
limit (computed once per report)."""

from __future__ import annotations

import logging

from workbench.config.design import Design
from workbench.errors import WorkbenchError
from workbench.report import analysis as an
from workbench.sim.capture import capture_limit_of

log = logging.getLogger(__name__)

#: unit vectors of `analysis.push_direction`
DIRECTIONS = {"+y": (0.0, 1.0), "-y": (0.0, -1.0), "+x": (1.0, 0.0), "-x": (-1.0, 0.0)}


class Limits:
    """The capture limits [m/s] of a report's push groups, computed on demand and cached by
    what they depend on (the walk, omega, the soles, the adaptation's freedom, the push)."""

    def __init__(self):
        self._cache: dict = {}
        self._bad: set[str] = set()  # designs whose stored parameters do not load (logged)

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
        key = (repr(design.make_walk()), design.omega, m.adapt, m.step_length_min,
               m.step_length_max, m.step_width_min, m.step_width_max, m.t_ss_min, m.t_ss_max,
               m.t_touchdown_min, str(m.preview), e.direction, e.t)
        if key not in self._cache:
            lim = capture_limit_of(design, e.t, DIRECTIONS[e.direction])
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
