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
from dataclasses import dataclass, field

import numpy as np

from ..design import Design, Scenario
from ..dynamics import lipm_discrete, zmp_equivalent_of_force
from ..mpc import STATUS_CODES, MPCController


@dataclass(frozen=True)
class RunResult:
    """Metrics (dict of numbers and flags) and the trace (dict of arrays) of one run."""

    metrics: dict
    trace: dict = field(repr=False)


def simulate_nominal(design: Design, scenario: Scenario | None = None,
                     controller=None) -> RunResult:
    """Run the design's walk on the CP model.

    Args:
        design: the design.
        scenario: pushes (default: none).
        controller: anything with ``step(t, xi, p_prev) -> Plan`` and ``reference``; default
            ``MPCController(design)`` (the Python solver). A compiled C solver can be put here.
    """
    t_wall = time.perf_counter()
    scenario = scenario or Scenario()
    walk = design.make_walk()
    ctrl = controller if controller is not None else MPCController(design, walk)
    omega, dt = design.omega, float(design.sim.dt)
    n_ticks = int(round(design.duration / dt))
    per_solve = int(round(design.mpc.solve_period / dt))
    mass = float(design.model.mass)

    # pushes on the tick grid
    dv_at: dict[int, np.ndarray] = {}
    acc = np.zeros((n_ticks, 2))
    for push in scenario.pushes:
        i = int(round(push.t / dt))
        if push.dv is not None:
            dv_at[i] = dv_at.get(i, np.zeros(2)) + np.asarray(push.dv)
        else:
            j = int(round((push.t + push.duration) / dt))
            acc[i:j] += np.asarray(push.force) / mass

    (a_xx, a_xxi), (_, a_xixi) = lipm_discrete(omega, dt)[0]  # exact (x, xi) step, eqs. (7)-(8)
    x = walk.footprints[0].center * 0.5 + walk.footprints[1].center * 0.5
    xi = x.copy()
    p_prev = x.copy()
    p = x.copy()
    ts = np.arange(n_ticks + 1) * dt
    X, XI, Pz = np.full((n_ticks + 1, 2), np.nan), np.full((n_ticks + 1, 2), np.nan), \
        np.full((n_ticks + 1, 2), np.nan)
    solve_t, solve_P, solve_tc, solve_status, solve_time = [], [], [], [], []
    xi_ref_all = ctrl.reference.xi(ts)
    diverge = float(design.sim.diverge_m)
    diverged, last = False, n_ticks
    for i in range(n_ticks):
        if i in dv_at:
            xi = xi + dv_at[i] / omega
        if i % per_solve == 0:
            plan = ctrl.step(i * dt, xi, p_prev)
            p = np.asarray(plan.p, float)
            p_prev = p
            solve_t.append(i * dt)
            solve_P.append(plan.P)
            solve_tc.append(plan.t_control)
            solve_status.append(STATUS_CODES[plan.status])
            solve_time.append(plan.solve_time)
        X[i], XI[i], Pz[i] = x, xi, p
        if not np.all(np.isfinite(xi)) or np.linalg.norm(xi - xi_ref_all[i]) > diverge:
            diverged, last = True, i
            break
        pe = zmp_equivalent_of_force(p, acc[i], omega)
        x, xi = pe + a_xx * (x - pe) + a_xxi * (xi - pe), pe + a_xixi * (xi - pe)
    else:
        X[n_ticks], XI[n_ticks], Pz[n_ticks] = x, xi, p
        last = n_ticks
    n = last + 1
    ts, X, XI, Pz, xi_ref = ts[:n], X[:n], XI[:n], Pz[:n], xi_ref_all[:n]
    err = np.linalg.norm(XI - xi_ref, axis=1)
    viol = walk.violation(ts, Pz)
    lo, hi = walk.bounds_of_true_polygon(ts)
    st = np.array(solve_status, dtype=int)
    sp = np.array([P[0] for P in solve_P])
    rate = np.linalg.norm(np.diff(sp, axis=0), axis=1) / design.mpc.solve_period \
        if len(sp) > 1 else np.zeros(1)
    sched = design.schedule
    metrics = {
        "cp_err_rms_mm": float(np.sqrt(np.mean(err**2)) * 1e3),
        "cp_err_max_mm": float(err.max() * 1e3),
        "cp_err_final_mm": float(err[-1] * 1e3),
        # rounded to 1 nm: below that it is the floating-point noise of the distance itself
        "zmp_violation_max_mm": round(float(viol.max() * 1e3), 6),
        "zmp_rate_rms": float(np.sqrt(np.mean(rate**2))),
        "qp_solve_median_us": float(np.median(solve_time) * 1e6),
        "qp_solve_max_us": float(np.max(solve_time) * 1e6),
        "infeasible_count": int(np.sum(st != 0)),
        "fallback_count": int(np.sum((st == 1) | (st == 2))),
        "failed_count": int(np.sum(st == 3)),
        "diverged": bool(diverged),
        "n_vars": sched.n_vars,
        "n_vars_per_axis": sched.n_vars_per_axis,
        "n_constraints": sched.n_constraints(design.mpc.ds_polygon, design.mpc.terminal),
        "horizon_s": sched.horizon,
        "n_solves": len(solve_t),
        "sim_time_s": float(ts[-1]),
        "wall_s": time.perf_counter() - t_wall,
    }
    trace = {"t": ts, "xi": XI, "xi_ref": xi_ref, "x": X, "p": Pz,
             "p_ref": ctrl.reference.zmp(ts), "support_lo": lo, "support_hi": hi,
             "solve_t": np.array(solve_t), "solve_P": np.array(solve_P),
             "solve_tc": np.array(solve_tc), "solve_status": st,
             "solve_time": np.array(solve_time)}
    return RunResult(metrics, trace)
