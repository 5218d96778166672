"""Closed-loop full-body runs in DART (TALOS, design D): standing, a short walk, pushes, falls."""

import json

import numpy as np
import pytest

from workbench.config import Design, Scenario
from workbench.errors import SpecError
from workbench.sim.fullbody import prepare, run_fullbody

D = {"name": "D", "mpc.schedule": "table2_3", "mpc.solve_period": 0.002, "walk.stride": 0.2,
     "robot.model": "talos"}


#: the issue's push: 9 N s lateral (90 N for 0.1 s, +y) on the torso at t = 2 s
ISSUE_PUSH = {"name": "push9Ns", "pushes": [{"t": 2.0, "force": [0, 90], "duration": 0.1}]}


def design(**kw):
    return Design.from_dict({**D, **kw}, source="test")


@pytest.fixture(scope="module")
def walk3():
    """Three steps (n_steps = 2 forward + the closing step), 0.5 s standing at the end."""
    d = design(**{"walk.n_steps": 2, "walk.t_final": 0.5})
    return d, run_fullbody(d, Scenario())


def test_standing_two_seconds_without_drift(tmp_path):
    # a long initial double support: the CP reference stays at rest for the 2 s simulated
    d = design(**{"walk.n_steps": 1, "walk.t_init": 12.0})
    r = run_fullbody(d, Scenario.from_dict({"duration": 2.0}), workdir=tmp_path)
    # the workdir gets the resolved robot model and controller options of the run
    st = json.loads((tmp_path / "fullbody_settings.json").read_text())
    assert st["robot"]["name"] == "talos" and st["robot"]["com_height"] == 0.87
    assert st["options"]["com_ref"] == "lipm" and st["options"]["duration"] == 2.0
    assert st["mpc_model"]["model.foot_width"] == pytest.approx(0.13 - 2 * 0.015)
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
    assert m["steps_completed"] == m["n_steps"] == 2 and m["closing_step_completed"]
    assert m["n_steps_closing"] == 1 and m["n_vars_per_axis"] == d.schedule.n_vars_per_axis
    assert m["n_vars"] == 2 * m["n_vars_per_axis"]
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
    # the CP tracking error as measured (TALOS, design D, this walk: rms 10.99 mm, max 40.08 mm,
    # bit for bit the same run to run on one machine). It is the MPC's own preview error, robust
    # to the plant: a 15 kg payload, a 20 ms ZMP delay or the MPC's COM height 20 % low move the
    # rms by < 4 %, so +-20 % is room for other DART, BLAS and pinocchio builds; the reference
    # read 40 ms late (+21 % rms, +43 % max) or the robot falling fails it
    assert m["cp_err_rms_mm"] == pytest.approx(10.99, rel=0.2)
    assert m["cp_err_max_mm"] == pytest.approx(40.08, rel=0.2)
    assert m["zmp_track_rms_20ms_mm"] < m["zmp_track_rms_mm"]
    # ZMP margin: signed distance of the measured ZMP to the edge of the soles in contact. The
    # ZMP of contact forces on the soles cannot leave them: >= 0 up to DART's contact-point
    # placement (~10 um), and <= the half sole width
    assert -0.1 < m["zmp_margin_min_mm"] <= 65.0
    assert m["zmp_margin_min_mm"] == pytest.approx(np.nanmin(tr["zmp_margin"]) * 1e3)
    # independent check in single support (only the stance sole loaded, yaw 0): the distance to
    # the nearest edge of the stance sole's 0.21 x 0.13 rectangle
    for k in range(1, walk.n_steps + 1):
        t0 = walk.step_start(k) + walk.t_ds
        ph = walk.phase(t0 + 0.4)
        side = 0 if ph.feet[0].side == "left" else 1
        sel = ((tr["t"] > t0 + 0.1) & (tr["t"] < t0 + walk.t_ss - 0.1)
               & (tr["fz"][:, 1 - side] == 0) & np.isfinite(tr["p_meas"][:, 0]))
        rel = tr["p_meas"][sel] - tr["feet"][sel, side, :2]
        expect = np.minimum(0.105 - np.abs(rel[:, 0]), 0.065 - np.abs(rel[:, 1]))
        assert sel.sum() > 300
        assert np.allclose(tr["zmp_margin"][sel], expect, atol=2e-4)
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
    assert m["steps_completed"] == 2 and m["closing_step_completed"] and m["ended_standing"]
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


def test_issue_push_9Ns_lateral_at_2s_is_survived(walk3):
    """The issue's target on the 3-step walk: the push lands at the same moment of the same
    step as in the 11 s walk (single support of step 2 on the right foot, pushed towards the
    swing foot)."""
    d, r0 = walk3
    long_walk = design(**{"walk.n_steps": 8}).make_walk()
    walk = prepare(d).walk
    for t in (2.0, 2.1):
        ph, ph_long = walk.phase(t), long_walk.phase(t)
        assert ph.kind == ph_long.kind == "ss" and ph.index == ph_long.index
        assert ph.feet[0].side == ph_long.feet[0].side == "right"
    r = run_fullbody(d, Scenario.from_dict(ISSUE_PUSH))
    m = r.metrics
    assert not m["fell"], (m["fall_reason"], m["fall_time_s"])
    assert m["steps_completed"] == m["n_steps"] == 2 and m["closing_step_completed"]
    assert m["ended_standing"]
    assert m["cp_err_max_mm"] < 80
    # the push did act: the CP left the unpushed trajectory towards +y by centimetres
    n = min(len(r.trace["t"]), len(r0.trace["t"]))
    t = r.trace["t"][:n]
    dxi = r.trace["xi"][:n, 1] - r0.trace["xi"][:n, 1]
    assert dxi[(t > 2.0) & (t < 2.3)].max() > 5e-3
    assert -0.1 < m["zmp_margin_min_mm"]


def test_open_loop_com_reference_falls_under_the_issue_push():
    """Why the COM reference follows the measured state: the open-loop LIPM reference (the
    previous design) keeps commanding the unpushed COM motion; the robot falls."""
    d = design(**{"walk.n_steps": 2, "walk.t_final": 0.5,
                  "dart": {"com_ref": "feedforward", "zmp_gain": 1e-4}})
    m = run_fullbody(d, Scenario.from_dict({**ISSUE_PUSH, "duration": 3.7})).metrics
    assert m["fell"] and m["fall_time_s"] > 2.0


def test_bad_controller_option_is_a_spec_error():
    with pytest.raises(SpecError, match="com_ref"):
        run_fullbody(design(), Scenario.from_dict({"com_ref": "magic"}))
    with pytest.raises(SpecError, match="dart.zmp_law"):
        run_fullbody(design(dart={"zmp_law": 3.0}), Scenario())


def test_push_far_outside_is_a_fall_not_a_crash():
    d = design(**{"walk.n_steps": 2, "walk.t_final": 0.5})
    sc = Scenario.from_dict({"name": "shove", "pushes": [{"t": 2.0, "force": [0, 1500],
                                                          "duration": 0.1}]})
    r = run_fullbody(d, sc)
    m = r.metrics
    assert m["fell"] is True
    assert m["fall_reason"] in ("torso_tilt", "com_height", "lost_contact", "blowup", "nan")
    assert 2.0 < m["fall_time_s"] < 4.0
    assert not m["closing_step_completed"] and m["steps_completed"] <= m["n_steps"] == 2
    assert len(r.trace["t"]) == pytest.approx(m["fall_time_s"] / 0.001, abs=2)
    assert np.isfinite(m["cp_err_max_mm"])
