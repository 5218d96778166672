"""The fast per-tick parts of a full-body run against independent computations: the IK on the
reduced model, the float sensor and COM references, the ZMP margin after the loop, the fall
check's fast path (no simulation of a walk: fast tests)."""

import math
from collections import deque

import numpy as np
import pinocchio as pin
import pytest

from workbench.config import Design
from workbench.model.dynamics import lipm_discrete_xv
from workbench.model.polygons import convex_hull, distance_outside, halfplanes
from workbench.sim.fullbody import default_options, prepare
from workbench.sim.fullbody.com_reference import COMReference, FeedforwardReference
from workbench.sim.fullbody.monitor import POLYGON_TOL, FallMonitor, SupportMetrics
from workbench.sim.fullbody.sensor import ZMPSensor
from workbench.sim.ik import foot_pose, yaw_rotation

D = {"mpc.schedule": "table2_3", "mpc.solve_period": 0.002, "walk.n_steps": 2,
     "robot.model": "talos"}


@pytest.fixture(scope="module")
def setup():
    from workbench.sim.dart_world import DartWorld
    d = Design.from_dict(D, source="test")
    S = prepare(d)
    return S, DartWorld(S.spec, S.km)


def _targets(S, k):
    """A few IK targets around the initial stance: COM shifted, swing sole lifted."""
    rng = np.random.default_rng(k)
    lat = S.spec.lateral / 2
    com = np.r_[rng.uniform(-0.03, 0.03, 2), S.spec.com_height - rng.uniform(0, 0.01)]
    left = foot_pose(rng.uniform(-0.05, 0.05), lat, rng.uniform(-0.1, 0.1),
                     S.sole_z + rng.uniform(0, 0.04))
    right = foot_pose(0.0, -lat, 0.0, S.sole_z)
    return com, left, right, yaw_rotation(rng.uniform(-0.05, 0.05))


def _assert_fk_reaches(spec, q, com, left, right, torso_R, tol=1e-6):
    """Forward kinematics of q on a pinocchio model built here from the robot's URDF: the COM
    [m], both soles (the model file's sole frames moved by feet.sole_offset) [m, rad] and the
    torso frame's rotation [rad] within tol of the targets; the joints outside ik.joints at the
    posture."""
    m = pin.buildModelFromUrdf(str(spec.urdf), pin.JointModelFreeFlyer())
    d = m.createData()
    pin.forwardKinematics(m, d, q)
    pin.updateFramePlacements(m, d)
    assert np.linalg.norm(pin.centerOfMass(m, d, q) - com) < tol
    for side, frame, target in (("left", spec.left_sole, left),
                                ("right", spec.right_sole, right)):
        M = d.oMf[m.getFrameId(frame)] * pin.SE3(np.eye(3), np.array(spec.sole_offset_of(side)))
        assert np.linalg.norm(M.translation - target.translation) < tol, side
        assert np.abs(M.rotation - target.rotation).max() < tol, side
    assert spec.torso_upright == "level"     # the torso frame itself is kept at torso_R
    assert np.abs(d.oMf[m.getFrameId(spec.torso_frame)].rotation - torso_R).max() < tol
    for j in range(2, m.njoints):
        if m.names[j] not in spec.ik_joints:
            assert q[m.joints[j].idx_q] == spec.posture.get(m.names[j], 0.0), m.names[j]


def test_reduced_ik_is_the_full_ik(setup):
    S, _ = setup
    ik = S.ik
    for k in range(5):
        tg = _targets(S, k)
        q_red, e_red = ik.solve(S.q0, *tg, iters=3)
        q_full, e_full = ik._solve_full(S.q0, *tg, iters=3, tol=1e-7, final_check=True)
        assert np.abs(q_red - q_full).max() < 1e-10
        assert e_red == pytest.approx(e_full, rel=1e-6, abs=1e-12)
        # converged IK: the returned q puts the COM, soles and torso where asked, by forward
        # kinematics computed here on a model loaded from the URDF (not the IK's own model)
        q_conv, e_conv = ik.solve(S.q0, *tg, iters=30)
        assert e_conv < 1e-6
        assert np.abs(q_conv - ik._solve_full(S.q0, *tg, 30, 1e-7, True)[0]).max() < 1e-9
        _assert_fk_reaches(S.spec, q_conv, *tg)
    # the one-iteration form of the loop reports the error before its step
    tg = _targets(S, 9)
    e0 = np.linalg.norm(ik.error(S.q0, *tg))
    assert ik.solve(S.q0, *tg, iters=1, final_check=False)[1] == pytest.approx(e0, rel=1e-12)


def test_ik_with_a_non_ik_joint_off_the_posture_uses_the_full_model(setup):
    S, _ = setup
    ik, km = S.ik, S.km
    j = next(n for n in km.joint_names if n.startswith("arm_"))
    q = S.q0.copy()
    q[km.idx_q(j)] += 0.2
    tg = _targets(S, 3)
    q1, e1 = ik.solve(q, *tg, iters=3)
    q2, e2 = ik._solve_full(q, *tg, iters=3, tol=1e-7, final_check=True)
    assert np.array_equal(q1, q2) and e1 == e2
    assert q1[km.idx_q(j)] == q[km.idx_q(j)]
    # and the reduced model was not used: it would hold the arm at the posture
    com = pin.centerOfMass(km.model, km.data, q1)
    assert np.linalg.norm(com - tg[0]) < 1e-3


class _ArraySensor:
    """The sensor model written on arrays, as it was before the float form."""

    def __init__(self, p0, dt, delay, period, noise, filter_hz, seed):
        p0 = np.array(p0, float)
        n = round(delay / dt) + 1
        self.hist = deque([p0.copy()] * n, maxlen=n)
        self.period_n = max(1, round(period / dt))
        self.noise, self.rng = noise, np.random.default_rng(seed)
        self.alpha = 1.0 - math.exp(-2 * math.pi * filter_hz * dt) if filter_hz > 0 else 1.0
        self.held, self.tick, self.value = p0.copy(), 0, p0.copy()

    def update(self, zmp):
        self.hist.append(zmp if np.all(np.isfinite(zmp)) else self.hist[-1])
        if self.tick % self.period_n == 0:
            self.held = self.hist[0] + (self.rng.normal(0.0, self.noise, 2)
                                        if self.noise > 0 else 0.0)
        self.tick += 1
        self.value = self.value + self.alpha * (self.held - self.value)
        return self.value


@pytest.mark.parametrize("kw", [dict(delay=0.0, period=0.001, noise=0.0, filter_hz=10.0),
                                dict(delay=0.005, period=0.003, noise=0.002, filter_hz=20.0),
                                dict(delay=0.002, period=0.001, noise=0.0, filter_hz=0.0)])
def test_float_sensor_is_the_array_sensor_bit_for_bit(kw):
    rng = np.random.default_rng(1)
    a = ZMPSensor([0.01, -0.02], 0.001, seed=4, **kw)
    b = _ArraySensor([0.01, -0.02], 0.001, seed=4, **kw)
    for i in range(300):
        z = rng.normal(0, 0.05, 2) if i % 17 else np.array([np.nan, np.nan])
        v = a.update_xy(float(z[0]), float(z[1]))
        assert v == tuple(b.update(z))
    assert np.array_equal(a.value, b.value)


def test_float_com_references_are_the_array_formulas_bit_for_bit():
    dt, omega, gain = 0.001, 3.36, 5e-3 * 90 * 3.36 ** 2
    (a_xx, a_xv), (a_vx, a_vv) = lipm_discrete_xv(omega, dt)[0]
    rng = np.random.default_rng(2)
    for law in ("velocity", "position"):
        ref = COMReference([0.01, 0.02], dt, omega, gain, law, 0.05, 0.04)
        x, v, c_prev = np.array([0.01, 0.02]), np.zeros(2), None
        for _ in range(200):
            p, p_d, c = rng.normal(0, 0.05, (3, 2))
            c_prev = c if c_prev is None else c_prev
            x = x + dt / 0.05 * (c - x)
            v = v + dt / 0.04 * ((c - c_prev) / dt - v)
            c_prev = c
            if law == "velocity":
                v = v + dt * gain * (p - p_d)
            else:
                x = x + dt * gain * (p - p_d)
            e = x - p_d
            x, v = p_d + a_xx * e + a_xv * v, a_vx * e + a_vv * v
            got = ref.update_xy(*map(float, (*p, *p_d, *c)))
            assert got == tuple(x)
        assert np.array_equal(ref.v, v)
    ff = FeedforwardReference([0.0, 0.0], dt, omega, gain, 1.0, 0.01)
    x, v, dx = np.zeros(2), np.zeros(2), np.zeros(2)
    for _ in range(300):
        p, p_d = rng.normal(0, 0.2, (2, 2))
        e = x - p_d
        x, v = p_d + a_xx * e + a_xv * v, a_vx * e + a_vv * v
        dx = dx + dt * (gain * (p - p_d) - 1.0 * dx)
        nd = math.hypot(dx[0], dx[1])
        if nd > 0.01:
            dx *= 0.01 / nd
        assert ff.update_xy(*map(float, (*p, *p_d))) == tuple(x + dx)


def test_zmp_margins_after_the_loop(setup):
    """The margins computed after the loop from recorded sole transforms: the signed distance
    to the hull of the soles in contact (exact while the soles stay put; the polygon rebuilt
    once a corner moves by more than POLYGON_TOL)."""
    S, w = setup
    rng = np.random.default_rng(3)
    n = 120
    q = S.q0.copy()
    zmp = rng.uniform(-0.2, 0.2, (n, 2))
    zmp[7] = np.nan
    contact = np.ones((n, 2), bool)
    contact[40:60, 0] = False          # right foot only
    contact[60:70, 1] = False          # left foot only
    contact[80] = False                # no contact
    T = np.zeros((n, 2, 4, 4))
    soles = []
    for i in range(n):
        if i == 90:                    # the base moves by 0.5 mm: the soles move with it
            q[0] += 5e-4
        w.set_configuration(q)
        T[i] = w.sole_transforms()
        soles.append(w.sole_footprints())
    sm = SupportMetrics(0.001)
    mg = sm.margins(w, zmp, contact, T)
    for i in range(n):
        key = [s for s, c in zip(("left", "right"), contact[i]) if c]
        if not key or not np.isfinite(zmp[i, 0]):
            assert np.isnan(mg[i])
            continue
        hull = convex_hull(np.vstack([soles[i][s] for s in key]))
        nrm, b = halfplanes(hull)
        inside = float(np.min(b - nrm @ zmp[i]))
        expect = inside if inside >= 0 else -float(distance_outside(zmp[i], hull)[0])
        assert mg[i] == pytest.approx(expect, abs=1e-12), i
    assert sm.margin_min == pytest.approx(np.nanmin(mg))
    # a move below the tolerance keeps the polygon: the margin is that of the old soles
    T2 = T.copy()
    T2[100:, :, 0, 3] += 0.5 * POLYGON_TOL
    mg2 = SupportMetrics(0.001).margins(w, zmp, contact, T2)
    assert np.array_equal(mg2[100:], mg[100:])


def test_fall_check_fast_path(setup):
    S, w = setup
    opts = default_options()
    mon = FallMonitor(opts, S.spec.com_height, 900.0, 0.001)
    w.set_configuration(S.q0)
    c, cv = np.asarray(w.skel.getCOM()), np.zeros(3)
    assert mon.check_fast(w, c, cv, 450.0, 450.0, True, True) == ""
    assert mon.check_fast(w, c, np.array([0.0, 30.0, 0.0]), 450.0, 450.0, True, True) \
        == "blowup"
    assert mon.check_fast(w, c - [0, 0, 0.3], cv, 450.0, 450.0, True, True) == "com_height"
    vel = np.zeros(w.ndof)
    vel[10] = np.nan
    w.skel.setVelocities(vel)
    assert mon.check_fast(w, c, cv, 450.0, 450.0, True, True) == "nan"
    vel[10] = np.inf
    w.skel.setVelocities(vel)
    assert mon.check_fast(w, c, cv, 450.0, 450.0, True, True) == "nan"
    w.skel.setVelocities(np.zeros(w.ndof))
    # the support foot unloaded for longer than fall_contact_ms
    for _ in range(mon.contact_ticks):
        assert mon.check_fast(w, c, cv, 900.0, 0.0, False, True) == ""
    assert mon.check_fast(w, c, cv, 900.0, 0.0, False, True) == "lost_contact"


def test_dart_stage_chooses_the_backend_on_the_robots_mpc_design(setup, monkeypatch, tmp_path):
    # the auto choice looks up (and makes) the cached numbers of the design it is given: the
    # dart stage gives it the design its MPC runs (the robot's COM height, feet, mass), once
    from workbench.codegen import loop
    from workbench.config import Scenario
    from workbench.study import stages

    S, _ = setup
    seen = []

    def choose(design, n_walks=1, **kw):
        seen.append(design)
        return loop.Choice("python", "chosen in the test")
    monkeypatch.setattr(loop, "choose", choose)
    d = Design.from_dict(D, source="test")
    m, _ = stages._dart(d, Scenario.from_dict({"name": "s", "duration": 0.004}), tmp_path)
    assert [x.values for x in seen] == [S.design_mpc.values]
    assert S.design_mpc.values["model.z_com"] != d.values["model.z_com"]
    assert m["mpc_backend"] == "python" and m["mpc_backend_reason"] == "chosen in the test"
    assert m["n_solves"] == 3 and not m["fell"]


# --- the momentum ZMP shift (zmp_momentum = "clip") ---------------------------------------------
def test_sole_excess_is_the_vector_to_the_nearest_point_of_the_rotated_sole():
    """Against the polygon distance of workbench.model.polygons: inside 0; outside the vector
    has the point's distance to the rectangle as its length and, taken off the point, leaves it
    on the rectangle's boundary; beyond half a sole outside it is cut at half the sole."""
    from workbench.sim.fullbody.momentum import sole_excess

    x, y, yaw, hl, hw = 0.3, -0.1, 0.4, 0.1, 0.06
    c, s = math.cos(yaw), math.sin(yaw)
    corners = np.array([[x + c * a - s * b, y + s * a + c * b]
                        for a, b in ((-hl, -hw), (hl, -hw), (hl, hw), (-hl, hw))])
    verts = convex_hull(corners)
    rng = np.random.default_rng(3)
    n_out = 0
    for p in rng.uniform([x - 0.25, y - 0.25], [x + 0.25, y + 0.25], (400, 2)):
        ox, oy = sole_excess(p[0], p[1], x, y, yaw, hl, hw)
        dist = distance_outside(p, verts)[0]
        loc = np.array([[c, s], [-s, c]]) @ (p - (x, y))
        if abs(loc[0]) > 2 * hl or abs(loc[1]) > 2 * hw:    # beyond half a sole: cut
            ex, ey = np.array([[c, s], [-s, c]]) @ (ox, oy)
            assert abs(ex) <= hl + 1e-12 and abs(ey) <= hw + 1e-12
            continue
        assert math.hypot(ox, oy) == pytest.approx(dist, abs=1e-12)
        if dist > 0:
            n_out += 1
            assert distance_outside(p - (ox, oy), verts)[0] < 1e-12
    assert n_out > 100


def _angular_momentum(m, q, v):
    """Angular momentum [N m s] of the model about its COM at (q, v), body by body:
    sum m_i (c_i - c) x v_ci + R_i I_i R_i^T w_i (each body's inertia in the world)."""
    d = m.createData()
    pin.forwardKinematics(m, d, q, v)
    c = pin.centerOfMass(m, d, q)
    L = np.zeros(3)
    for j in range(1, m.njoints):
        Y, M = m.inertias[j], d.oMi[j]
        vel = d.v[j]                                    # body frame
        w = M.rotation @ vel.angular
        ci = M.act(Y.lever)
        vci = M.rotation @ (vel.linear + np.cross(vel.angular, Y.lever))
        L += Y.mass * np.cross(ci - c, vci) + M.rotation @ Y.inertia @ M.rotation.T @ w
    return L


def test_momentum_shift_is_the_angular_momentum_rate_over_the_weight(setup):
    """MomentumZMP's d = (-dL_y, dL_x) / (m g) on a smooth motion (base swaying and turning,
    the left leg swinging) against the angular momentum summed body by body and differentiated
    numerically."""
    from workbench.sim.fullbody.momentum import MomentumZMP

    S, _ = setup
    m, dt, g = S.km.model, 1e-3, 9.81
    q0 = S.q0.copy()
    legs = [m.joints[m.getJointId(f"leg_left_{k}_joint")].idx_v for k in (1, 3, 4)]
    def motion(t):
        dq = np.zeros(m.nv)
        dq[0:3] = 0.02 * math.sin(3 * t), 0.03 * math.sin(2 * t), 0.0
        dq[5] = 0.1 * math.sin(2.5 * t)
        for k, i in enumerate(legs):
            dq[i] = 0.4 * math.sin(4 * t + k)
        return pin.integrate(m, q0, dq)
    mom = MomentumZMP(m, dt, g)
    mass = sum(Y.mass for Y in m.inertias)
    worst, ref_max = 0.0, 0.0
    ts = np.arange(0, 0.6, dt)
    for k, t in enumerate(ts[1:], 1):
        d = mom.update(motion(ts[k - 1]), motion(t))
        if k < 3:
            continue
        # the shift is the one at the mean time of the last three configurations (its finite
        # differences are taken from them)
        tm, h = t - dt, 1e-4
        Ls = [_angular_momentum(m, motion(tm + e), pin.difference(m, motion(tm + e - h),
                                                                   motion(tm + e + h)) / (2 * h))
              for e in (-h, h)]
        dL = (Ls[1] - Ls[0]) / (2 * h)
        ref = np.array([-dL[1], dL[0]]) / (mass * g)
        worst = max(worst, float(np.abs(np.array(d) - ref).max()))
        ref_max = max(ref_max, float(np.abs(ref).max()))
    assert ref_max > 0.01                   # the motion shifts the ZMP by centimetres
    assert worst < 0.02 * ref_max


def test_momentum_clip_leaves_the_unpushed_walk_as_it_is():
    """zmp_momentum = "clip" changes the COM reference only where p_d + d leaves the stance
    sole: on the first 2.2 s of the unpushed walk (a single support with the swing leg's
    momentum, ~2 cm of d along x) it never does, and the run is the same to the bit."""
    from workbench.config import Scenario
    from workbench.sim.fullbody import run_fullbody

    sc = Scenario.from_dict({"name": "short", "duration": 2.2})
    runs = [run_fullbody(Design.from_dict({**D, "dart.zmp_momentum": mode}, source="test"), sc)
            for mode in ("none", "clip")]
    assert runs[1].metrics["zmp_momentum_clip_s"] == 0.0
    for k in ("x", "xi", "p", "p_meas"):
        np.testing.assert_array_equal(runs[0].trace[k], runs[1].trace[k])
