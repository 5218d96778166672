"""Closed loop of the CP-MPC on the nominal model (Sec. 4.1).

The plant is the LIPM in (x, xi) coordinates (eqs. 7-8), integrated exactly every ``sim.dt``
under the piecewise-constant ZMP. The MPC re-solves every ``mpc.solve_period`` (by default the
first control period of its schedule) from the measured CP and holds its first ZMP until the next
solve. Pushes are an instantaneous COM velocity change (the CP jumps by dv / omega) or a force
over a duration (an extra COM acceleration F / m, equivalent to shifting the ZMP by
-F / (m omega^2)). Metrics are sampled every ``sim.dt``.
"""

from __future__ import annotations

import time

import numpy as np

from ..config.design import Design
from ..config.scenario import Scenario
from ..model.dynamics import lipm_discrete, zmp_equivalent_of_force
from ..mpc.controller import Controller, MPCController
from .common import RunResult, SolveLog, cp_metrics, push_ticks

__all__ = ["RunResult", "simulate_nominal"]


def simulate_nominal(design: Design, scenario: Scenario | None = None,
                     controller: Controller | None = None) -> RunResult:
    """Run the design's walk on the CP model.

    Args:
        design: the design.
        scenario: pushes (default: none).
        controller: a `Controller` (default ``MPCController(design)``, the Python step; a
            controller on a compiled C step fits here too).
    """
    t_wall = time.perf_counter()
    scenario = scenario or Scenario()
    walk = design.make_walk()
    ctrl = controller if controller is not None else MPCController(design, walk)
    omega, dt = design.omega, float(design.sim.dt)
    n_ticks = int(round(design.duration / dt))
    per_solve = int(round(design.mpc.solve_period / dt))
    pushes = push_ticks(scenario.pushes, dt, n_ticks)
    acc = pushes.force / float(design.model.mass)

    (a_xx, a_xxi), (_, a_xixi) = lipm_discrete(omega, dt)[0]  # exact (x, xi) step, eqs. (7)-(8)
    x = walk.footprints[0].center * 0.5 + walk.footprints[1].center * 0.5
    xi, p_prev, p = x.copy(), x.copy(), x.copy()
    ts = np.arange(n_ticks + 1) * dt
    X, XI, Pz = (np.full((n_ticks + 1, 2), np.nan) for _ in range(3))
    log = SolveLog()
    xi_ref_all = ctrl.reference.xi(ts)
    diverge = float(design.sim.diverge_m)
    diverged, last = False, n_ticks
    for i in range(n_ticks):
        if i in pushes.dv:
            xi = xi + pushes.dv[i] / omega
        if i % per_solve == 0:
            plan = ctrl.step(i * dt, xi, p_prev)
            p = p_prev = np.asarray(plan.p, float)
            log.add(plan)
        X[i], XI[i], Pz[i] = x, xi, p
        if not np.all(np.isfinite(xi)) or np.linalg.norm(xi - xi_ref_all[i]) > diverge:
            diverged, last = True, i
            break
        pe = zmp_equivalent_of_force(p, acc[i], omega)
        x, xi = pe + a_xx * (x - pe) + a_xxi * (xi - pe), pe + a_xixi * (xi - pe)
    else:
        X[n_ticks], XI[n_ticks], Pz[n_ticks] = x, xi, p
    n = last + 1
    ts, X, XI, Pz, xi_ref = ts[:n], X[:n], XI[:n], Pz[:n], xi_ref_all[:n]
    viol = walk.violation(ts, Pz)
    lo, hi = walk.bounds_of_true_polygon(ts)
    sched = design.schedule
    metrics = {
        **cp_metrics(XI, xi_ref),
        # rounded to 1 nm: below that it is the floating-point noise of the distance itself
        "zmp_violation_max_mm": round(float(viol.max() * 1e3), 6),
        **log.metrics(design.mpc.solve_period),
        "diverged": bool(diverged),
        "n_vars": sched.n_vars,
        "n_vars_per_axis": sched.n_vars_per_axis,
        "n_constraints": sched.n_constraints(design.mpc.ds_polygon, design.mpc.terminal),
        "horizon_s": sched.horizon,
        "sim_time_s": float(ts[-1]),
        "wall_s": time.perf_counter() - t_wall,
    }
    trace = {"t": ts, "xi": XI, "xi_ref": xi_ref, "x": X, "p": Pz,
             "p_ref": ctrl.reference.zmp(ts), "support_lo": lo, "support_hi": hi,
             **log.trace()}
    return RunResult(metrics, trace)
