"""The full body (DART/TALOS) follows an adapting MPC's plan: the swing planner re-targets
online with a continuous sole, a zero-width deviation box reproduces the fixed design, and a
push the fixed design falls under is survived by adapting the steps."""

import numpy as np
import pytest

from workbench.config import Design, Scenario
from workbench.model.walk import straight_walk
from workbench.sim.fullbody import run_fullbody
from workbench.sim.fullbody.swing import (
    AdaptiveSwingPlanner,
    Correction,
    SwingPlanner,
    swing_rates,
    swing_target,
)

DT = 1e-3
CLEARANCE, SOLE_Z = 0.05, 0.1


def _sample(planner, walk_at, t0, t1):
    """The sole targets (translation of both soles (n, 2, 3)) of the ticks in [t0, t1), the
    planner following the walk `walk_at(t)` returns at each tick (None: no change)."""
    out = []
    for t in np.arange(round(t0 / DT), round(t1 / DT)) * DT:
        w = walk_at(t)
        if w is not None:
            planner.follow(w)
        _, ph = planner.phase(t)
        L, R, _ = planner.targets(t, ph)
        out.append((L.translation.copy(), R.translation.copy()))
    return np.array(out)


def test_swing_rates_are_the_derivatives_of_the_arc():
    w = straight_walk(2)
    a, b = w.footprints[0], w.footprints[2]
    t0, t1 = 1.0, 1.8
    for t in np.linspace(t0 + 0.01, t1 - 0.01, 37):
        h = 1e-5
        p = [np.array(swing_target(t + d, t0, t1, a, b, CLEARANCE, SOLE_Z)) for d in (-h, 0, h)]
        v, acc = swing_rates(t, t0, t1, a, b, CLEARANCE)
        np.testing.assert_allclose(v, (p[2] - p[0]) / (2 * h), atol=1e-6)
        np.testing.assert_allclose(acc, (p[2] - 2 * p[1] + p[0]) / h ** 2, atol=2e-3)


def test_correction_starts_at_its_state_and_ends_at_rest():
    c0, v0, a0 = np.array([0.1, -0.2, 0.03, 0.0]), np.array([1.0, 0.5, -0.2, 0.0]), \
        np.array([3.0, -4.0, 1.0, 0.0])
    D = np.array([0.4, 0.4, 0.5, 0.0])               # the last axis carries nothing
    c = Correction(2.0, D, c0, v0, a0)
    p, v, a = c.state(2.0)
    np.testing.assert_allclose(p[:3], c0[:3], atol=1e-15)
    np.testing.assert_allclose(v[:3], v0[:3], atol=1e-13)
    np.testing.assert_allclose(a[:3], a0[:3], atol=1e-12)
    for t in (2.0 + 0.4 - 1e-9, 2.5 - 1e-9):
        p, v, a = c.state(t)
        ax = 2 if t > 2.45 else slice(0, 2)
        assert np.abs(p[ax]).max() < 1e-7 and np.abs(v[ax]).max() < 1e-5
    assert not np.any(c.state(3.0)[0]) and not np.any(c.state(1.9)[0])
    assert not np.any(np.concatenate(c.state(2.1))[3::4])


def test_without_retarget_the_adaptive_planner_is_the_fixed_one():
    w = straight_walk(2)
    fixed = SwingPlanner(w, CLEARANCE, SOLE_Z)
    adapt = AdaptiveSwingPlanner(w, CLEARANCE, SOLE_Z)
    a = _sample(adapt, lambda t: None, 0.0, w.duration - 1.0)
    f = _sample(fixed, lambda t: None, 0.0, w.duration - 1.0)
    assert np.array_equal(a, f) and adapt.n_retargets == 0


@pytest.mark.parametrize("when", [0.3, 0.78])     # mid swing; just before touchdown
def test_swing_sole_stays_continuous_when_target_and_touchdown_jump(when):
    """Step 1 (swing of footprint 0 to 2): at `when` of its single support the target jumps
    by (6, 8) cm and the touchdown moves 0.1 s earlier; the sole lands on the new footprint at
    the new time, and its finite-difference velocity and acceleration stay bounded (a jump of
    the target would give 100 m/s over one tick)."""
    w = straight_walk(2)
    k, f = 1, 2
    t_lift, t_td = w.step_start(k) + w.t_ds, w.step_end(k)
    t_jump = round((t_lift + when * (t_td - t_lift)) / DT) * DT
    moved = w.with_plan({f: w.footprints[f].center + (0.06, 0.08)},
                        [w.single_supports[0] - 0.1] + list(w.single_supports[1:]))
    new_td = moved.step_end(k)
    if t_jump >= new_td:
        t_jump = new_td - 0.1
    pl = AdaptiveSwingPlanner(w, CLEARANCE, SOLE_Z)
    side = 0 if w.footprints[0].side == "left" else 1
    X = _sample(pl, lambda t: moved if abs(t - t_jump) < DT / 2 else None, t_lift, new_td + 0.2)
    sw = X[:, side]
    assert pl.n_retargets == 1
    v = np.diff(sw, axis=0) / DT
    acc = np.diff(v, axis=0) / DT
    assert np.abs(v).max() < 4.0, np.abs(v).max()
    # the nominal arc accelerates by a few m/s^2; a late re-target (moving 10 cm within the
    # 76 ms left) by ~100 m/s^2 (a quintic: 5.8 x 0.1 m / (0.076 s)^2); a jump: 1e5 m/s^2
    assert np.abs(acc).max() < (150.0 if when > 0.5 else 20.0), np.abs(acc).max()
    i_td = round((new_td - t_lift) / DT)
    b = moved.footprints[f]
    np.testing.assert_allclose(sw[i_td], (b.x, b.y, SOLE_Z), atol=1e-9)
    np.testing.assert_allclose(sw[i_td:], np.tile((b.x, b.y, SOLE_Z), (len(sw) - i_td, 1)),
                               atol=1e-9)
    assert np.abs(v[i_td - 3:i_td]).max() < 0.05   # lands at (almost) rest
    assert sw[:, 2].min() >= SOLE_Z - 1e-9          # never below the ground


D = {"name": "D", "mpc.schedule": "table2_3", "mpc.solve_period": 0.002, "walk.stride": 0.2,
     "robot.model": "talos", "walk.n_steps": 2, "walk.t_final": 0.5, "mpc.backend": "python"}


def design(**kw):
    return Design.from_dict({**D, **kw}, source="test")


def test_zero_width_deviation_box_walks_like_the_fixed_design():
    """mpc.adapt = location with adapt_deviation_max = 0: the QP may not move a footprint, so
    the full-body run is the fixed design's: the COM, CP, desired and measured ZMP and the
    sole poses DART reports (functions of the joint trajectory) agree to round-off, up to and
    through the first swing (2.6 s: lift-off at 1.0 s, touchdown at 1.8 s, step 2 to 2.7 s).
    (The swing feet land at the walk's times: ``touchdown = "plan"``; on contact they would
    land where DART puts them.)"""
    sc = Scenario.from_dict({"duration": 2.6, "touchdown": "plan"})
    r0 = run_fullbody(design(), sc)
    r1 = run_fullbody(design(**{"mpc.adapt": "location", "mpc.adapt_deviation_max": 0.0}), sc)
    m0, m1 = r0.metrics, r1.metrics
    assert not m0["fell"] and not m1["fell"]
    assert m1["footstep_dev_max_mm"] == 0.0 and m1["step_time_change_max_ms"] == 0.0
    assert m1["swing_retargets"] == 0
    assert len(r0.trace["t"]) == len(r1.trace["t"]) == 2601
    for k, tol in (("x", 1e-9), ("xi", 1e-9), ("com_z", 1e-9), ("feet", 1e-9), ("p", 1e-9),
                   ("p_meas", 1e-7)):
        d = np.nanmax(np.abs(r0.trace[k] - r1.trace[k]))
        assert d < tol, (k, d)
    np.testing.assert_array_equal(r1.trace["feet_exec"], r1.trace["feet_plan"])
    assert m1["steps_completed"] == m0["steps_completed"] == 1


#: 20 N s lateral (200 N for 0.1 s, +y: toward the swinging left leg) at mid single support of
#: step 2 (2.3 s; the right foot stands from 1.9 s to 2.7 s)
PUSH_MID_SS = {"name": "push20Ns", "pushes": [{"t": 2.3, "force": [0, 200], "duration": 0.1}]}


@pytest.fixture(scope="module")
def fixed_pushed():
    """The fixed design's metrics under `PUSH_MID_SS` (shared by the tests below)."""
    return run_fullbody(design(), Scenario.from_dict(PUSH_MID_SS)).metrics


def test_talos_push_the_fixed_design_falls_under_is_survived_by_stepping_out(fixed_pushed):
    """The fixed design falls (the CP leaves the planned left footprint); the location design
    (deviation box 8 cm) puts the left foot further out and walks to the end without falling.
    (With the default 0.4 m box the plan swings by ~15 cm between solves and TALOS falls:
    see the report of benchmarks/bench_adapt_fullbody.py.)"""
    sc = Scenario.from_dict(PUSH_MID_SS)
    m0 = fixed_pushed
    assert m0["fell"] and m0["fall_time_s"] > 2.3
    r = run_fullbody(design(**{"mpc.adapt": "location", "mpc.adapt_deviation_max": 0.08}), sc)
    m = r.metrics
    assert not m["fell"], (m["fall_reason"], m["fall_time_s"])
    assert m["closing_step_completed"] and m["steps_completed"] == 2
    # it stepped out: the left footprint of step 2 (footprint 3) landed outward (+y)
    plan, ex = r.trace["feet_plan"], r.trace["feet_exec"]
    assert ex[3, 1] - plan[3, 1] > 0.03
    assert 30.0 < m["footstep_dev_max_mm"] <= np.hypot(80, 80) + 1e-6
    assert m["swing_retargets"] > 10
    # the left sole DART reports lands where the executed walk put it
    t, feet = r.trace["t"], r.trace["feet"]
    i = np.searchsorted(t, 2.9)
    np.testing.assert_allclose(feet[i, 0, :2], ex[3], atol=0.02)



#: the TALOS part of studies/step_adaptation.toml (with the paper's DS box, where the study now
#: takes the exact hull): design D on its walk (4 steps), a 0.2 m/s
#: push (+y, toward the swinging left leg, as a force over 0.1 s) at mid single support of
#: step 2 (2.3 s)
STUDY_D = {"name": "D", "mpc.schedule": "table2_3", "robot.model": "talos", "walk.n_steps": 4,
           "walk.t_final": 1.0, "mpc.terminal": "none"}
PUSH_02 = {"name": "out_mid_ss_0.2", "pushes": [{"t": 2.3, "dv": [0.0, 0.2]}]}


@pytest.fixture(scope="module")
def fixed_pushed_02():
    """The fixed design's metrics on `STUDY_D` under `PUSH_02` (shared by the tests below)."""
    return run_fullbody(Design.from_dict(STUDY_D, source="test"),
                        Scenario.from_dict(PUSH_02)).metrics


def test_talos_push_the_fixed_design_falls_under_is_survived_with_timing(fixed_pushed_02):
    """The fixed design falls after the push; location_timing lands the swinging left foot
    further out and earlier than planned and walks to the end. The executed walk is what DART
    did: the left sole lands where the walk put footprint 3 and stands there."""
    sc = Scenario.from_dict(PUSH_02)
    m0 = fixed_pushed_02
    assert m0["fell"] and m0["fall_time_s"] > 2.3
    d = Design.from_dict({**STUDY_D, "mpc.adapt": "location_timing"}, source="test")
    r = run_fullbody(d, sc)
    m = r.metrics
    assert not m["fell"], (m["fall_reason"], m["fall_time_s"])
    assert m["closing_step_completed"] and m["steps_completed"] == 4
    plan, ex = r.trace["feet_plan"], r.trace["feet_exec"]
    td_plan, td_ex = r.trace["touchdown_plan"], r.trace["touchdown_exec"]
    assert ex[3, 1] - plan[3, 1] > 0.03                # stepped out (+y)
    assert td_ex[3] < td_plan[3] - 0.02                # and earlier
    assert m["nlp_solves"] > 0 and m["step_time_change_max_ms"] > 20.0
    t, feet = r.trace["t"], r.trace["feet"]
    for tt in (td_ex[3] + 0.05, td_ex[4] - 0.05):      # footprint 3 stands until step 4 lands
        i = np.searchsorted(t, tt)
        np.testing.assert_allclose(feet[i, 0, :2], ex[3], atol=0.02)
        assert abs(feet[i, 0, 2] - feet[np.searchsorted(t, 0.5), 0, 2]) < 0.01
    # the swing soles land on contact (dart option touchdown = "contact"): each early
    # touchdown is the first tick of its single support's second half at which that sole's
    # DART normal force passed 20 % of the weight, and the walk put its footprint where DART had
    # the sole then
    rows = r.trace["touchdowns_early"]
    assert m["touchdowns_early"] == len(rows) >= 3
    threshold = 0.2 * m["mass_kg"] * d.model.g
    walk = d.make_walk()
    for tl, f in rows:
        f = int(f)
        i = int(np.searchsorted(t, tl - 1e-9))
        side = 0 if walk.footprints[f].side == "left" else 1
        assert r.trace["fz"][i, side] > threshold >= r.trace["fz"][i - 1, side], (tl, f)
        assert td_ex[f] == pytest.approx(tl, abs=1e-12)
        np.testing.assert_allclose(feet[i, side, :2], ex[f], atol=1e-12)


def test_talos_push_the_fixed_design_falls_under_is_survived_on_the_compiled_timing_step(
        fixed_pushed_02):
    """The same push on TALOS with location_timing on its compiled C step (mpc.backend = "c":
    the Gauss-Newton QPs of cpmpc_timing.c, through the full-body run's controller factory,
    the session's build cache): the fixed design falls, the compiled step lands the left foot
    out and early and walks to the end with every step."""
    from workbench.codegen import loop

    made = []

    def make(design, walk):
        made.append(loop.compiled_controller(design, walk))
        return made[-1]

    d = Design.from_dict({**STUDY_D, "mpc.adapt": "location_timing", "mpc.backend": "c"},
                         source="test")
    r = run_fullbody(d, Scenario.from_dict(PUSH_02), controller=make)
    assert len(made) == 1 and made[0].compiled is not None     # the whole tick in C
    assert fixed_pushed_02["fell"]
    m = r.metrics
    assert not m["fell"], (m["fall_reason"], m["fall_time_s"])
    assert m["closing_step_completed"] and m["steps_completed"] == 4
    plan, ex = r.trace["feet_plan"], r.trace["feet_exec"]
    td_plan, td_ex = r.trace["touchdown_plan"], r.trace["touchdown_exec"]
    assert ex[3, 1] - plan[3, 1] > 0.03 and td_ex[3] < td_plan[3] - 0.02
