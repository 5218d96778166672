"""Closed-loop full-body runs in DART (TALOS, design D): standing, a short walk, pushes, falls."""

import numpy as np
import pytest

from workbench.design import Design, Scenario
from workbench.sim.fullbody import prepare, run_fullbody

D = {"name": "D", "mpc.schedule": "table2_3", "mpc.solve_period": 0.002, "walk.stride": 0.2,
     "robot.model": "talos"}


def design(**kw):
    return Design.from_dict({**D, **kw}, source="test")


@pytest.fixture(scope="module")
def walk3():
    """Three steps (two forward + the closing step), 0.5 s standing at the end."""
    d = design(**{"walk.n_steps": 2, "walk.t_final": 0.5})
    return d, run_fullbody(d, Scenario())


def test_standing_two_seconds_without_drift():
    # a long initial double support: the CP reference stays at rest for the 2 s simulated
    d = design(**{"walk.n_steps": 1, "walk.t_init": 12.0})
    r = run_fullbody(d, Scenario.from_dict({"duration": 2.0}))
    m, tr = r.metrics, r.trace
    assert not m["fell"] and m["sim_time_s"] == pytest.approx(2.0)
    x = tr["x"]
    assert np.abs(x - x[0]).max() < 3e-3                        # COM drift [m]
    assert np.abs(tr["com_z"] - tr["com_z"][0]).max() < 2e-3
    assert m["foot_slip_max_mm"] < 0.5
    feet = tr["feet"][5:]
    assert np.abs(feet - feet[0]).max() < 5e-4                  # soles stay put
    ok = np.isfinite(tr["p_meas"][:, 0])
    assert ok[50:].all()                                         # contact all the time
    # once settled (the first 0.5 s hold the landing transient of the initial placement), the
    # measured ZMP stays where the COM is (standing still)
    # (single 1 ms contact-force samples chatter by up to ~15 mm while the COM does not move:
    # compare 20 ms averages)
    late = tr["t"] > 0.5
    e = np.linalg.norm(tr["p_meas"][late] - x[late], axis=1)
    assert np.median(e) < 5e-4
    win = np.convolve(tr["p_meas"][late, 0] - x[late, 0], np.ones(20) / 20, mode="valid")
    assert np.abs(win).max() < 2e-3


def test_short_walk_design_D(walk3):
    d, r = walk3
    m, tr = r.metrics, r.trace
    walk = prepare(d).walk          # the walk with the robot's lateral distance
    assert walk.footprints[1].y == pytest.approx(0.085)
    assert not m["fell"], m["fall_reason"]
    assert m["steps_completed"] == m["n_steps"] == 3
    assert m["ended_standing"]
    assert m["failed_count"] == 0 and m["n_solves"] == pytest.approx(len(tr["t"]) / 2, abs=1)
    # the soles end on the last two footprints (independent of the controller's bookkeeping)
    fp = walk.footprints
    last = {fp[-1].side: fp[-1], fp[-2].side: fp[-2]}
    assert np.allclose(tr["feet"][-1, 0, :2], last["left"].center, atol=0.01)
    assert np.allclose(tr["feet"][-1, 1, :2], last["right"].center, atol=0.01)
    # the COM went forward by the walk length and stopped between the feet
    mid = 0.5 * (fp[-1].center + fp[-2].center)
    assert np.linalg.norm(tr["x"][-1] - mid) < 0.03
    assert m["cp_err_max_mm"] < 80 and m["cp_err_rms_mm"] < 30
    # in mid single support the measured ZMP is inside the stance foot
    t = tr["t"]
    for k in range(1, walk.n_steps + 1):
        t0 = walk.step_start(k) + walk.t_ds
        sel = (t > t0 + 0.2) & (t < t0 + walk.t_ss - 0.2)
        st = walk.phase(t0 + 0.4).feet[0]
        pm = tr["p_meas"][sel]
        ok = np.isfinite(pm[:, 0])
        assert ok.mean() > 0.9                  # contact (DART's rigid contact chatters at 1 ms)
        rel = pm[ok] - st.center
        assert np.abs(rel[:, 0]).max() <= 0.105 + 1e-3 and np.abs(rel[:, 1]).max() <= 0.065 + 1e-3
    # the trace carries what Figs. 9-12 need
    for key in ("t", "xi", "xi_ref", "p", "p_meas", "solve_t", "solve_P", "solve_tc"):
        assert key in tr
    assert tr["solve_P"].shape[1:] == (8, 2)
    assert np.all(np.diff(tr["solve_tc"][0]) > 0)


def test_push_inside_boundary_is_recovered(walk3):
    d, r0 = walk3
    sc = Scenario.from_dict({"name": "push", "pushes": [{"t": 2.0, "force": [0, 40],
                                                         "duration": 0.1}]})
    r = run_fullbody(d, sc)
    m = r.metrics
    assert not m["fell"], m["fall_reason"]
    assert m["steps_completed"] == 3 and m["ended_standing"]
    # the push did act: the CP left the unpushed trajectory towards +y
    n = min(len(r.trace["t"]), len(r0.trace["t"]))
    dxi = r.trace["xi"][:n, 1] - r0.trace["xi"][:n, 1]
    t = r.trace["t"][:n]
    # (the servo-stiff robot takes the push mostly in its contact forces: the ZMP moves by
    # centimetres while the CP moves by about a millimetre)
    assert dxi[(t > 2.0) & (t < 2.4)].max() > 5e-4
    dp = r.trace["p_meas"][:n, 1] - r0.trace["p_meas"][:n, 1]
    assert np.nanmax(dp[(t > 2.0) & (t < 2.1)]) > 5e-3
    assert np.abs(dxi[t < 1.99]).max() < 1e-6                 # identical before the push


def test_push_far_outside_is_a_fall_not_a_crash():
    d = design(**{"walk.n_steps": 2, "walk.t_final": 0.5})
    sc = Scenario.from_dict({"name": "shove", "pushes": [{"t": 2.0, "force": [0, 1500],
                                                          "duration": 0.1}]})
    r = run_fullbody(d, sc)
    m = r.metrics
    assert m["fell"] is True
    assert m["fall_reason"] in ("torso_tilt", "com_height", "lost_contact", "blowup", "nan")
    assert 2.0 < m["fall_time_s"] < 4.0
    assert m["steps_completed"] < 3
    assert len(r.trace["t"]) == pytest.approx(m["fall_time_s"] / 0.001, abs=2)
    assert np.isfinite(m["cp_err_max_mm"])
