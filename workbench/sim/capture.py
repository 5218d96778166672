"""The capture limit of a design's walk (`workbench.model.capture`): the largest COM velocity
push [m/s] at a time and along a direction that any controller with the design's freedom could
recover from, on the CP model.

The freedom follows ``mpc.adapt``: "none" keeps the planned footprints and touchdowns,
"location" frees the footprints within the kinematic region (``mpc.step_*``, as boxes: the
walk must not turn), "location_timing" also the first touchdown after the push, within the
single-support bounds (``mpc.t_ss_min``, ``mpc.t_ss_max``) and no sooner than
``mpc.t_touchdown_min`` after the push, on a grid of ``COARSE`` (and the planned one),
then of ``dt`` about the best of them. Every footprint still ahead (or ``steps``), later
touchdowns a planned step (t_ds + t_ss) apart, each with the walk's double support (its box: an
upper bound), and the final double support of the walk. The CP before the push: ``xi0`` (the
report passes the design's own, from its unpushed run), else the walk's reference. The soles
are the design's (``model.foot_length`` x ``model.foot_width``).
"""

from __future__ import annotations

import numpy as np

from ..config.adapt import Region
from ..config.design import Design
from ..model.capture import CaptureLimit, capture_limit
from ..model.reference import CPReference
from ..model.walk import EPS_T

#: the grids of the candidate touchdowns [s]: the window on the coarse one, then the fine one
#: within a coarse step of the best
COARSE, DT = 0.02, 0.005


def capture_limit_of(design: Design, t_push: float, u, steps: int | None = None,
                     dt: float = DT, xi0=None) -> CaptureLimit | None:
    """The capture limit of the design's walk for a push at t_push [s] along the unit vector u
    (module docstring); None for a turning walk (the boxes are axis-aligned) or a push
    outside the walk. steps: the footprints after the push the program may use (None: all
    the walk's, which then ends on both feet); xi0: the CP just before the push [m] (None:
    the walk's reference)."""
    walk, m = design.make_walk(), design.mpc
    fp = walk.footprints
    if any(abs(f.yaw) > 1e-12 for f in fp) or not 0.0 <= t_push < walk.duration:
        return None
    u = np.asarray(u, float) / np.linalg.norm(u)
    if xi0 is None:
        xi0 = CPReference(walk, design.omega, m.preview).xi(t_push)[0]
    half = (0.5 * walk.foot_length, 0.5 * walk.foot_width)
    n2 = walk.n_steps + 2
    first = next((f for f in range(2, n2) if walk.touchdown(f) > t_push + EPS_T), None)
    if first is None:  # after the last touchdown: both feet stay, no step
        return capture_limit(design.omega, xi0, u, fp[-1].center, half, (),
                             lifting=fp[-2].center, t_liftoff=np.inf)
    ss_start = walk.step_start(first - 1) + walk.t_ds
    lifting = fp[first - 2].center if t_push < ss_start - EPS_T else None
    last = n2 if steps is None else min(first + steps, n2)
    region = Region.of(m)  # its rows in the frame of the foot before: the world's, no yaw
    boxes = [(fp[f].center - fp[f - 1].center,) * 2 if m.adapt == "none"
             else region.rows(fp[f - 1], fp[f].side)[1:] for f in range(first, last)]
    planned = walk.touchdown(first) - t_push
    args = dict(t_step=walk.t_ds + walk.t_ss, t_ds=walk.t_ds, lifting=lifting,
                t_liftoff=max(ss_start - t_push, 0.0), final_ds=last == n2)
    center = fp[first - 1].center
    if m.adapt != "location_timing":
        return capture_limit(design.omega, xi0, u, center, half, boxes, [planned], **args)
    lo = max(ss_start + m.t_ss_min - t_push, m.t_touchdown_min)
    hi = ss_start + m.t_ss_max - t_push

    def grid(a: float, b: float, step: float) -> list[float]:
        g = np.arange(np.ceil(max(a, lo) / step - 1e-9) * step, min(b, hi) + 1e-9, step)
        return sorted({round(float(x), 9) for x in g if lo - 1e-9 <= x <= hi + 1e-9})

    # the window on a coarse grid (and the planned touchdown), then finer about its best
    best = capture_limit(design.omega, xi0, u, center, half, boxes,
                         grid(lo, hi, COARSE) + [planned], **args)
    if best.t_touchdown is None:
        return best
    fine = capture_limit(design.omega, xi0, u, center, half, boxes,
                         grid(best.t_touchdown - COARSE, best.t_touchdown + COARSE, dt), **args)
    return fine if fine.v > best.v else best
