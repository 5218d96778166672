"""Nominal closed loop (Sec. 4.1): exact plant, pushes, and the paper's ranking of designs."""

import numpy as np
import pytest
from scipy.linalg import expm

from workbench.config import Design, Scenario
from workbench.sim.nominal import simulate_nominal

SHORT = {"walk.n_steps": 2, "walk.t_final": 0.5}


def test_plant_matches_matrix_exponential_tick_by_tick():
    d = Design.from_dict({"mpc.schedule": "table1", **SHORT})
    push = Scenario.from_dict({"name": "f", "pushes": [{"t": 1.3, "force": [20, -30],
                                                        "duration": 0.05}]})
    tr = simulate_nominal(d, push).trace
    w, dt, m = d.omega, d.sim.dt, d.model.mass
    Ac = np.array([[-w, w, 0.0], [0.0, w, -w], [0.0, 0.0, 0.0]])
    E = expm(Ac * dt)
    for i in range(0, len(tr["t"]) - 1, 7):
        t = tr["t"][i]
        a = np.array([20, -30]) / m if 1.3 - 1e-9 <= t < 1.35 - 1e-9 else np.zeros(2)
        p_eff = tr["p_applied"][i] - a / w**2  # an external force shifts the effective ZMP
        for ax in (0, 1):
            nxt = E @ np.array([tr["x"][i, ax], tr["xi"][i, ax], p_eff[ax]])
            assert nxt[0] == pytest.approx(tr["x"][i + 1, ax], abs=1e-12)
            assert nxt[1] == pytest.approx(tr["xi"][i + 1, ax], abs=1e-12)


def test_velocity_push_moves_the_cp_by_dv_over_omega():
    d = Design.from_dict({"mpc.schedule": "table1", **SHORT})
    nominal = simulate_nominal(d).trace
    pushed = simulate_nominal(d, Scenario.from_dict({"name": "p", "pushes": [
        {"t": 1.5, "dv": [0.0, 0.1]}]})).trace
    i = int(round(1.5 / d.sim.dt))
    np.testing.assert_allclose(pushed["xi"][:i], nominal["xi"][:i])
    jump = pushed["xi"][i] - nominal["xi"][i]
    np.testing.assert_allclose(jump, [0.0, 0.1 / d.omega], atol=1e-12)
    # the MPC brings the CP back onto its reference
    assert np.linalg.norm(pushed["xi"][-1] - pushed["xi_ref"][-1]) < 2e-3


def test_huge_push_is_reported_as_diverged_not_raised():
    d = Design.from_dict({"mpc.schedule": "table1", **SHORT})
    r = simulate_nominal(d, Scenario.from_dict({"name": "big", "pushes": [
        {"t": 1.2, "dv": [0.0, 3.0]}]}))
    assert r.metrics["diverged"] is True
    assert r.trace["t"][-1] < d.duration


def test_paper_ranking_c_better_than_a_better_than_b():
    """Sec. 4.1: A (40 ms x 40) tracks better than B (80 ms x 20); C (Table 1, 9 variables per
    axis on a 10 ms grid) better than both, on the whole 11 s walk."""
    err = {}
    for name, table in [("A", "uniform_40ms_x40"), ("B", "uniform_80ms_x20"), ("C", "table1")]:
        m = simulate_nominal(Design.from_dict({"mpc.schedule": table})).metrics
        assert not m["diverged"] and m["infeasible_count"] == 0
        err[name] = m["cp_err_rms_mm"]
    assert err["C"] < err["A"] < err["B"], err


def test_hard_terminal_after_large_push_falls_back_and_keeps_zmp_in_support():
    d = Design.from_dict({"mpc.schedule": "table1", "mpc.terminal": "hard",
                          "mpc.ds_polygon": "hull", **SHORT})
    nominal = simulate_nominal(d).metrics
    assert nominal["fallback_count"] == 0
    r = simulate_nominal(d, Scenario.from_dict({"name": "p", "pushes": [
        {"t": 1.2, "dv": [0.0, 0.35]}]}))
    m = r.metrics
    assert m["fallback_count"] > 0 and m["failed_count"] == 0
    assert m["zmp_violation_max_mm"] < 1e-6
    assert set(np.unique(r.trace["solve_status"])) >= {0, 1}
