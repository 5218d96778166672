"""The condensed QP (eqs. 12-20) against independent numpy constructions, plugin agreement,
constraint handling and the documented fallback."""

import numpy as np
import pytest

from workbench.config import Design
from workbench.config.schedule import Schedule, load_schedule
from workbench.mpc import MPCController, QPProblem, Status, available_plugins

OMEGA = float(np.sqrt(9.81 / 0.8))
NONUNIFORM = Schedule([
    {"control_period": 0.005, "control_samples": 2, "prediction_dt": 0.005, "q": [1, 3],
     "r": 0.2},
    {"control_period": 0.03, "control_samples": 3, "prediction_dt": 0.015, "q": 2.0,
     "r": [1, 2, 3]},
    {"control_period": 0.2, "control_samples": 2, "prediction_dt": 0.02, "q": [5, 50], "r": 4.0},
], name="nonuniform")


def numpy_prediction(s, xi0, P):
    """Step-by-step propagation of eq. (10) with the ZMP of each control sample."""
    xi, out = np.array(xi0, float), []
    for j, T in enumerate(s.prediction_dts):
        a = np.exp(OMEGA * T)
        xi = a * xi + (1 - a) * P[s.control_of_pred[j]]
        out.append(xi.copy())
    return np.array(out)


@pytest.mark.parametrize("sched", [NONUNIFORM, load_schedule("table2_3"),
                                   load_schedule("table1")], ids=lambda s: s.name)
def test_condensed_prediction_matches_step_by_step(sched, rng):
    mpc = QPProblem(sched, OMEGA)
    M = sched.n_vars_per_axis
    for _ in range(3):
        xi0, P = rng.normal(size=2), rng.normal(size=(M, 2))
        expected = numpy_prediction(sched, xi0, P)
        flatP = np.concatenate([P[:, 0], P[:, 1]])
        got = (mpc.F_xi @ xi0 + mpc.F_p @ flatP).reshape(2, -1).T  # eq. (12)
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(np.array(mpc.prediction(xi0, flatP)).T, expected,
                                   rtol=1e-12, atol=1e-12)


def test_hessian_and_gradient_match_eq19(rng):
    s = NONUNIFORM
    mpc = QPProblem(s, OMEGA)
    M, Np = s.n_vars_per_axis, s.n_pred
    # per-axis F_xi, F_p built column by column from the step-by-step propagation
    Fp = np.column_stack([numpy_prediction(s, [0, 0], np.outer(np.eye(M)[i], [1, 0]))[:, 0]
                          for i in range(M)])
    Fxi = numpy_prediction(s, [1, 0], np.zeros((M, 2)))[:, 0]
    Q, R = np.diag(s.q), np.diag(s.r)
    Theta = np.eye(M) - np.eye(M, k=-1)  # eq. (18)
    e1 = np.eye(M)[:, 0]
    H1 = Theta.T @ R @ Theta + Fp.T @ Q @ Fp  # eq. (19)
    np.testing.assert_allclose(np.array(mpc.H), np.kron(np.eye(2), H1), rtol=1e-12, atol=1e-12)
    xi0, p_prev, ref = rng.normal(size=2), rng.normal(size=2), rng.normal(size=(Np, 2))
    R2 = M * 2
    g, *_ = mpc.qp_data(xi0, p_prev, ref.T, np.zeros((2, R2)), -np.ones(R2), np.ones(R2))
    for ax in (0, 1):
        g_ax = Fp.T @ Q @ (Fxi * xi0[ax] - ref[:, ax]) - Theta.T @ R @ e1 * p_prev[ax]
        np.testing.assert_allclose(np.array(g).ravel()[ax * M:(ax + 1) * M], g_ax, rtol=1e-10,
                                   atol=1e-12)


def _tick_inputs(schedule="table2_3", t=1.25, xi=(0.05, 0.02), **kw):
    d = Design.from_dict({"mpc.schedule": schedule, **kw})
    c = MPCController(d)
    return c, c.qp_inputs(t, np.array(xi), np.array([0.0, 0.05]))


def test_unconstrained_solution_is_minus_h_inverse_g():
    c, args = _tick_inputs(xi=(0.0, 0.09), t=1.2)
    xi, pp, ref, a, lb, ub = args
    sol = c.solver.solve(xi, pp, ref, a, lb - 10, ub + 10)
    g = np.array(c.solver.problem.qp_data(xi, pp, ref.T, a.T, lb, ub)[0]).ravel()
    x = -np.linalg.solve(np.array(c.solver.problem.H), g)
    np.testing.assert_allclose(np.concatenate([sol.P[:, 0], sol.P[:, 1]]), x, atol=1e-9)


PLUGINS = [p for p in ("qpoases", "qrqp", "osqp") if p in available_plugins()]


@pytest.mark.parametrize("other", PLUGINS)
def test_plugins_agree_on_closed_loop_qps(other):
    # ticks of design D with active constraints (single support, CP pushed towards the edge)
    d = Design.from_dict({"mpc.schedule": "table2_3"})
    ref = MPCController(d, plugin="daqp")
    oth = MPCController(d, plugin=other)
    n_active = 0
    for t, xi in [(1.2, (0.05, 0.2)), (1.5, (0.1, -0.1)), (2.05, (0.3, 0.0)), (0.5, (0.0, 0.0)),
                  (3.3, (0.6, 0.15))]:
        args = ref.qp_inputs(t, np.array(xi), np.array([0.0, 0.05]))
        a = ref.solver.solve(*args)
        b = oth.solver.solve(*args)
        assert a.status == b.status == Status.OK
        np.testing.assert_allclose(a.P, b.P, atol=1e-6)
        v = np.einsum("rj,rj->r", args[3], np.repeat(a.P, 2, axis=0))
        n_active += int(np.sum(np.isclose(v, args[4], atol=1e-9) | np.isclose(v, args[5],
                                                                              atol=1e-9)))
    assert n_active > 0  # the comparison covered active constraints


def test_constrained_solution_respects_rotated_foot():
    d = Design.from_dict({"mpc.schedule": "table1", "walk.kind": "turning",
                          "walk.yaw_per_step": 0.4})
    c = MPCController(d)
    walk = c.walk
    t = walk.step_start(3) + 0.3  # single support on a rotated foot
    plan = c.step(t, walk.footprints[3].center + np.array([0.2, 0.2]), walk.footprints[3].center)
    assert plan.status == Status.OK
    # the first ZMP is on the foot rectangle's boundary (the CP is far outside it)
    f = walk.footprints[3]
    local = f.rotation().T @ (plan.p - f.center)
    assert np.all(np.abs(local) <= [0.095 + 1e-9, 0.0475 + 1e-9])
    assert np.isclose(np.abs(local), [0.095, 0.0475], atol=1e-7).any()
    assert walk.violation([t], plan.p[None])[0] < 1e-9


def test_hard_terminal_infeasible_falls_back_to_no_terminal():
    d = Design.from_dict({"mpc.schedule": "table1", "mpc.terminal": "hard"})
    c = MPCController(d)
    xi = np.array([0.45, 0.3])  # far outside what 0.89 s of ZMP inside the foot can bring back
    plan = c.step(1.5, xi, np.array([0.0, 0.095]))
    assert plan.status == Status.FALLBACK_TERMINAL and plan.n_qp == 2
    cons = c.walk.constraints(plan.t_control, "box")
    assert cons.violation(plan.P).max() < 1e-7  # ZMP constraints still hold
    # in the nominal case the terminal equality holds exactly
    plan = c.step(1.5, c.reference.xi([1.5])[0], c.reference.zmp([1.5])[0])
    assert plan.status == Status.OK
    xi_end = np.array(c.solver.problem.prediction(c.reference.xi([1.5])[0],
                                       np.concatenate([plan.P[:, 0], plan.P[:, 1]])))[:, -1]
    np.testing.assert_allclose(xi_end, c.reference.xi([1.5 + 0.89], t_now=1.5)[0], atol=1e-8)


def test_contradictory_constraints_use_soft_fallback_and_are_flagged():
    c, args = _tick_inputs(schedule="table1")
    xi, pp, ref, a, lb, ub = args
    lb, ub = lb.copy(), ub.copy()
    lb[4], ub[4] = ub[4] + 0.05, ub[4] + 0.04  # lb > ub: no ZMP satisfies row 4
    sol = c.solver.solve(xi, pp, ref, a, lb, ub)
    assert sol.status == Status.FALLBACK_SOFT
    assert np.all(np.isfinite(sol.P))
    # rows other than 4 are respected by the soft solution (up to the slack penalty)
    vals = np.einsum("rj,rj->r", a, np.repeat(sol.P, 2, axis=0))
    others = np.ones(len(lb), bool)
    others[4] = False
    assert np.all(vals[others] >= lb[others] - 1e-4) and np.all(vals[others] <= ub[others] + 1e-4)


def test_solver_options_stay_with_their_plugin():
    # osqp options on the design, another plugin asked for: they must not reach qrqp
    d = Design.from_dict({"mpc.schedule": "table1", "mpc.solver": "osqp",
                          "mpc.solver_options": {"osqp": {"eps_abs": 1e-10}}})
    c = MPCController(d, plugin="qrqp")
    assert c.solver.qp.options == {}
    plan = c.step(1.2, c.reference.xi([1.2])[0], c.reference.zmp([1.2])[0])
    assert plan.status == Status.OK


def test_status_codes_and_labels_round_trip():
    assert [int(s) for s in Status] == [0, 1, 2, 3]
    assert all(Status[s.label.upper()] is s and Status(int(s)) is s for s in Status)
    assert [s.label for s in Status] == ["ok", "fallback_terminal", "fallback_soft", "failed"]


def test_the_held_zmp_ignores_a_nan_bound_as_the_c_step_does():
    from workbench.mpc import project_halfspaces

    a = np.array([[1.0, 0.0], [0.0, 1.0]])
    p = project_halfspaces([0.3, 0.3], a, [-0.1, np.nan], [0.1, 0.05])
    np.testing.assert_allclose(p, [0.1, 0.05], atol=1e-12)  # row 2 keeps its upper bound
    p = project_halfspaces([0.3, -0.3], a, [-0.1, np.nan], [0.1, np.nan])
    np.testing.assert_allclose(p, [0.1, -0.3], atol=1e-12)  # row 2 unbounded
