"""What the nominal and the full-body loops share: pushes on the tick grid, the solve log, the
CP metrics and the result type.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..mpc.controller import Plan
from ..mpc.status import Status


@dataclass(frozen=True)
class RunResult:
    """Metrics (dict of numbers and flags) and the trace (dict of arrays) of one run."""

    metrics: dict
    trace: dict = field(repr=False)


@dataclass(frozen=True)
class PushTicks:
    """A scenario's pushes on the tick grid: ``dv`` tick -> COM velocity jump (2,) [m/s] applied
    at the start of the tick; ``force`` (n_ticks, 2) [N] held during each tick."""

    dv: dict
    force: np.ndarray


def push_ticks(pushes, dt: float, n_ticks: int, dv_as_force: tuple | None = None) -> PushTicks:
    """Pushes -> ticks. A push at t [s] starts at tick round(t / dt); a force push lasts
    round(duration / dt) ticks (at least one).

    dv_as_force: None keeps a dv push an instantaneous velocity jump (the CP model jumps by
    dv / omega); (mass [kg], duration [s]) turns it into the force mass dv / duration over that
    duration (a physics engine cannot jump a velocity: the full body).
    """
    dv: dict[int, np.ndarray] = {}
    force = np.zeros((n_ticks, 2))
    for p in pushes:
        i0 = int(round(p.t / dt))
        if p.dv is not None and dv_as_force is None:
            dv[i0] = dv.get(i0, np.zeros(2)) + np.asarray(p.dv, float)
            continue
        if p.dv is not None:
            mass, dur = dv_as_force
            f = np.asarray(p.dv, float) * mass / dur
        else:
            f, dur = np.asarray(p.force, float), p.duration
        i1 = max(int(round((p.t + dur) / dt)), i0 + 1)
        force[i0:i1] += f
    return PushTicks(dv, force)


class SolveLog:
    """Every MPC solve of a run: time, plan, status, wall time."""

    def __init__(self):
        self.t, self.P, self.tc, self.status, self.time = [], [], [], [], []

    def add(self, plan: Plan) -> None:
        self.t.append(plan.t)
        self.P.append(np.asarray(plan.P))
        self.tc.append(np.asarray(plan.t_control))
        self.status.append(int(plan.status))
        self.time.append(plan.solve_time)

    def __len__(self) -> int:
        return len(self.t)

    def truncate(self, t_max: float) -> None:
        """Forget the solves after t_max [s] (a run that ended earlier than it solved)."""
        k = sum(1 for t in self.t if t <= t_max + 1e-12)
        for v in (self.t, self.P, self.tc, self.status, self.time):
            del v[k:]

    def trace(self) -> dict:
        """The trace keys solve_t (k,), solve_P (k, M, 2), solve_tc (k, M), solve_status (k,)
        (`Status` codes) and solve_time (k,) [s]."""
        return {"solve_t": np.array(self.t), "solve_P": np.array(self.P),
                "solve_tc": np.array(self.tc), "solve_status": np.array(self.status, dtype=int),
                "solve_time": np.array(self.time)}

    def metrics(self, solve_period: float) -> dict:
        """Solve counts by status, solve times [us] and the RMS rate of the applied ZMP [m/s]."""
        st = np.array(self.status, dtype=int)
        fb = [int(s) for s in Status if s.is_fallback]
        sp = np.array([P[0] for P in self.P])
        rate = np.linalg.norm(np.diff(sp, axis=0), axis=1) / solve_period \
            if len(sp) > 1 else np.zeros(1)
        times = np.array(self.time) * 1e6
        return {
            "zmp_rate_rms": float(np.sqrt(np.mean(rate**2))),
            "qp_solve_median_us": float(np.median(times)) if len(times) else float("nan"),
            "qp_solve_max_us": float(np.max(times)) if len(times) else float("nan"),
            "infeasible_count": int(np.sum(st != Status.OK)),
            "fallback_count": int(np.sum(np.isin(st, fb))),
            "failed_count": int(np.sum(st == Status.FAILED)),
            "n_solves": len(self.t),
        }


def cp_metrics(xi: np.ndarray, xi_ref: np.ndarray) -> dict:
    """CP error |xi - xi_ref| (RMS, max, final) [mm] of two (n, 2) sequences [m]."""
    err = np.linalg.norm(xi - xi_ref, axis=1)
    return {"cp_err_rms_mm": float(np.sqrt(np.mean(err**2)) * 1e3),
            "cp_err_max_mm": float(err.max() * 1e3),
            "cp_err_final_mm": float(err[-1] * 1e3)}
