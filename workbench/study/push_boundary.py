"""The push boundary of a design on the full body: the largest push it survives, by bisection
over full-body runs (`workbench.sim.fullbody.run_fullbody`)."""

from __future__ import annotations

import numpy as np

from workbench.config import Design, Scenario
from workbench.sim.fullbody import run_fullbody


def push_boundary(design: Design, direction=(0.0, 1.0), t_push: float = 2.0,
                  duration: float = 0.1, lo: float = 0.0, hi: float = 40.0, tol: float = 1.0,
                  extra: dict | None = None, sim_duration: float | None = None) -> dict:
    """Bisection of the largest push impulse [N s] (force along `direction` for `duration` [s]
    on the torso at `t_push` [s]) the design survives.

    Args:
        lo, hi: the impulse bracket [N s]; tol: its final width [N s].
        extra: scenario options of every run (`workbench.sim.fullbody.OPTIONS`).
        sim_duration: simulated time of every run [s] (default: the whole walk; a large push
            can end in a fall seconds later).

    Returns:
        {"impulse_Ns", "force_N", "direction", "runs": [(impulse, fell, reason)], ...}: the
        largest impulse survived and the smallest that made it fall ("fall_impulse_Ns") are
        within `tol`; a "note" says when the bracket did not hold (falls without a push, or
        survives `hi`).
    """
    u = np.asarray(direction, float)
    u = u / np.linalg.norm(u)
    runs = []

    def falls(imp: float) -> bool:
        ex = dict(extra or {})
        if sim_duration is not None:
            ex["duration"] = sim_duration
        sc = Scenario.from_dict({"name": "push", "pushes": [
            {"t": t_push, "force": (u * imp / duration).tolist(), "duration": duration}], **ex})
        m = run_fullbody(design, sc).metrics
        runs.append((float(imp), bool(m["fell"]), m["fall_reason"]))
        return m["fell"]

    if falls(lo):
        return {"impulse_Ns": float("nan"), "force_N": float("nan"), "direction": u.tolist(),
                "runs": runs, "note": "falls without push"}
    if not falls(hi):
        return {"impulse_Ns": float(hi), "force_N": hi / duration, "direction": u.tolist(),
                "runs": runs, "note": f"survives the upper bound {hi} N s"}
    a, b = lo, hi
    while b - a > tol:
        m = 0.5 * (a + b)
        if falls(m):
            b = m
        else:
            a = m
    return {"impulse_Ns": float(a), "force_N": a / duration, "fall_impulse_Ns": float(b),
            "direction": u.tolist(), "duration_s": duration, "t_push_s": t_push, "runs": runs}
