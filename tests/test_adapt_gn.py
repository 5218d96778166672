"""location_timing by Gauss-Newton QPs (``mpc.nlp_solver = "gauss_newton"``,
`workbench.mpc.adapt_timing`): the QP against the location QP, its touchdown gradient against
finite differences of the NLP's cost, its iteration against IPOPT, a push it survives and the
fixed and location designs do not, and its bad options."""

from __future__ import annotations

import numpy as np
import pytest
from test_adapt import SHORT, mid_single_support, push

from workbench.config import Design
from workbench.errors import SpecError
from workbench.mpc.adapt_controller import AdaptiveController
from workbench.sim.nominal import simulate_nominal

GN = {**SHORT, "mpc.adapt": "location_timing", "mpc.nlp_solver": "gauss_newton"}
#: a pushed state at mid single support of step 2 (the timing moves)
XI, P_PREV = [0.27, 0.03], [0.2, -0.09]


def one_tick(extra=None):
    """(controller, tick's QP solution, NLP data (p, lbx, ubx, r0), params, d_lb, d_ub)."""
    c = AdaptiveController(Design.from_dict({**GN, **(extra or {})}))
    t = mid_single_support(c.design)
    params, lo, hi, first = c.inputs(c.walk, t, XI, P_PREV)
    start = c.qp.solve(params, lo, hi)
    data = c.timing.tick(c.walk, t, params, lo, hi, first)
    return c, t, first, start, data, params, lo, hi


def x_of(sol, r):
    return np.concatenate([sol.P[:, 0], sol.P[:, 1], sol.D[:, 0], sol.D[:, 1], [r]])


def test_the_gauss_newton_qp_at_the_executed_touchdown_is_the_location_qp():
    c, t, first, start, (p, lbx, ubx, r0), params, _, _ = one_tick()
    assert abs(r0 - (c.walk.touchdown(first) - t)) < 1e-12
    H, g, A, lba, uba, _, _ = c.timing.gn_qp(p, x_of(start, r0), lbx, ubx)
    Hq, gq, Aq, lq, uq = (np.array(v) for v in c.problem.qp_data(*params))
    n = c.problem.n_z
    # with r = r_0 the objective in z: 1/2 z' H_zz z + (g_z + H_zr r_0)' z
    assert np.abs(H[:n, :n] - Hq).max() < 1e-9 * max(1.0, np.abs(Hq).max())
    assert np.abs(g[:n] + H[:n, n] * r0 - gq.ravel()).max() < 1e-9 * max(1.0, np.abs(gq).max())
    assert np.abs(A[:, :n] - Aq).max() == 0.0 and np.all(A[:Aq.shape[0], n] == 0.0)
    assert np.array_equal(lba, lq.ravel()) and np.array_equal(uba, uq.ravel())


def test_the_touchdown_gradient_matches_finite_differences_of_the_nlp_cost():
    c, t, first, start, (p, lbx, ubx, r0), *_ = one_tick()
    x = x_of(start, r0)
    H, g, *_ = c.timing.gn_qp(p, x, lbx, ubx)
    grad = H @ x + g                       # the QP objective's gradient at its linearisation
    cost = lambda y: float(c.timing.cost(y, p))  # noqa: E731
    h = 1e-6
    e = np.zeros_like(x)
    e[-1] = h
    fd = (cost(x + e) - cost(x - e)) / (2 * h)
    assert abs(fd) > 1e-3                  # the touchdown matters here
    assert abs(grad[-1] - fd) < 1e-5 * max(1.0, abs(fd))


def test_gauss_newton_iterated_agrees_with_ipopt_on_one_tick():
    out = []
    for extra in ({"mpc.nlp_solver": "ipopt"},
                  {"mpc.nlp_options": {"max_iter": 200, "tol": 1e-13}}):
        c, t, first, start, _, params, lo, hi = one_tick(extra)
        sol = c.timing.solve(c.walk, t, params, lo, hi, first, start)
        assert sol is not None
        out.append(sol)
    assert abs(out[0].t_touchdown - c.walk.touchdown(first)) > 1e-2  # the timing moved
    assert out[1].iterations > 2                                      # (not one QP)
    assert abs(out[0].t_touchdown - out[1].t_touchdown) < 1e-6
    assert np.abs(out[0].P - out[1].P).max() < 1e-6
    assert np.abs(out[0].D - out[1].D).max() < 1e-6


def test_one_real_time_iteration_moves_the_touchdown_at_most_step_max():
    c, t, first, start, _, params, lo, hi = one_tick({"mpc.nlp_options": {"step_max": 0.03}})
    sol = c.timing.solve(c.walk, t, params, lo, hi, first, start)
    assert sol.iterations == 1
    assert abs(abs(sol.t_touchdown - c.walk.touchdown(first)) - 0.03) < 1e-9  # (bound active)


def test_zero_width_timing_bounds_reproduce_location():
    loc = Design.from_dict({**SHORT, "mpc.adapt": "location"})
    gn = Design.from_dict({**GN, "mpc.t_ss_min": 0.8, "mpc.t_ss_max": 0.8})
    sc = push(mid_single_support(loc), (0.0, 0.2))
    a, b = simulate_nominal(loc, sc), simulate_nominal(gn, sc)
    assert b.metrics["nlp_solves"] > 100 and b.metrics["nlp_fallbacks"] == 0
    for key in ("p", "xi", "feet_exec"):
        assert np.abs(a.trace[key] - b.trace[key]).max() < 1e-9, key
    assert b.metrics["step_time_change_max_ms"] == 0.0


def test_a_push_only_stepping_in_time_survives():
    fixed = Design.from_dict(SHORT)
    sc = push(mid_single_support(fixed), (0.0, 0.4))   # outward, toward the swing leg
    assert simulate_nominal(fixed, sc).metrics["diverged"]
    assert simulate_nominal(fixed.with_updates(**{"mpc.adapt": "location"}), sc).metrics[
        "diverged"]
    r = simulate_nominal(Design.from_dict(GN), sc)
    m = r.metrics
    assert not m["diverged"] and m["failed_count"] == 0 and m["nlp_fallbacks"] == 0
    assert m["zmp_violation_max_mm"] < 1e-3           # never a ZMP where no foot stands
    assert m["step_time_change_max_ms"] > 50.0         # it stepped sooner
    assert np.all(np.isfinite(r.trace["xi"]))


@pytest.mark.parametrize("opts, key", [
    ({"max_iters": 3}, "mpc.nlp_options.max_iters"),
    ({"max_iter": 0}, "mpc.nlp_options.max_iter"),
    ({"max_iter": 2.5}, "mpc.nlp_options.max_iter"),
    ({"step_max": -0.1}, "mpc.nlp_options.step_max"),
    ({"tol": "small"}, "mpc.nlp_options.tol"),
])
def test_bad_gauss_newton_options_are_refused_naming_the_key(opts, key):
    with pytest.raises(SpecError) as e:
        Design.from_dict({**GN, "mpc.nlp_options": opts}, "d.toml")
    assert key in str(e.value) and "d.toml" in str(e.value)


def test_timing_bounds_that_exclude_the_planned_single_support_are_refused():
    with pytest.raises(SpecError) as e:
        Design.from_dict({**GN, "mpc.t_ss_min": 0.9, "mpc.t_ss_max": 1.2}, "d.toml")
    assert "mpc.t_ss_min" in str(e.value) and "walk.t_ss" in str(e.value)
