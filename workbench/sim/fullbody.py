"""Full-body validation of a design in DART: the humanoid of a robot model file walks the walk.

Controller stack, closed in the simulation (Sec. 3.6 and 4.2 of the paper)::

    footprints -> CP reference (Sec. 3.5) -> CP-MPC (eq. 20, re-solved every solve_period) -> p_d
    DART contact forces -> measured ZMP p (sensor: delay, noise, sample and hold, low-pass)
    COM reference (x_d, v_d), every 1 ms tick:
        sync    x_d += dt/tau_x (x_m - x_d),  v_d += dt/tau_v (v_m - v_d)   (measured COM state)
        eq.(24) v_d += dt k_f m omega^2 (p - p_d)              (zmp_law "velocity", default)
            or  x_d += dt k_f m omega^2 (p - p_d)              (zmp_law "position", literal)
        LIPM    (x_d, v_d) <- exact step of x'' = omega^2 (x - p_d)        (eq. 3 with p = p_d)
    whole-body IK (pinocchio): COM (x_d, z_com), both soles 6D (swing trajectory with clearance,
        touchdown at the planned time), torso upright         -> joint targets
    SERVO joints track the targets at 1 kHz (DART, 1 ms step)

The CP fed back to the MPC is DART's COM position and velocity, xi = c + c' / omega (eq. 6).

Why the COM reference is built this way (the robot is position controlled and its servos are
stiff, so the whole robot moves as the IK says unless it tips over a sole edge):

* The reference is the LIPM *state* driven by the MPC's ZMP: a rigid robot realises
  p = x_d - x_d''/omega^2, so the desired ZMP p_d is produced by the COM acceleration of the
  reference itself. The state is pulled towards the measured COM state (x_m: the COM the
  controller's kinematic model gives for DART's configuration, v_m its rate) with
  com_sync_tau / com_vsync_tau (50 ms). Without a push x_m = x_d and the sync does nothing.
  After a push the robot tips about a sole edge and its COM leaves the reference; a reference
  that ignores this (open loop, ``com_ref = "feedforward"``) keeps commanding the unpushed motion:
  the foot stays tilted, the MPC saturates p_d at the foot edge and the walk falls (9 N s at 2 s:
  falls at 3.65 s). Synced, the reference adopts the pushed state within ~50 ms, so the MPC's
  p_d acts on the real CP.
* Eq. (24) is a position-based force regulator for a robot whose contact force responds to the
  position error through a compliance. Here the force responds to the reference *acceleration*
  (F = m x_d''), one tick later: eq. (24) on the position then feeds the measured ZMP back
  through K omega_f / omega^2 (omega_f: the ZMP filter's bandwidth), unstable above
  k_f ~ 2e-4 with a 10 Hz filter (measured: k_f = 1e-3 gives 140 mm ZMP tracking error). Applied
  to the reference velocity (the rigid-robot form), the loop is p - p_d <- -(k_f m) (p - p_d),
  stable for any sensor delay when k_f m < 1, and it divides slow ZMP errors (swing-leg
  dynamics the LIPM ignores) by 1 + k_f m: default k_f = 5e-3 (k_f m = 0.45).

What a real robot adds, each configurable (``design.dart`` keys ``dart.<name>``, overridden by
``scenario.extra`` keys of the same name; see `OPTIONS`): pushes (force on the torso over a
duration), MPC model mismatch (COM height scale, payload mass the controller does not know), ZMP
sensor noise, delay and low-pass filter, compliant ankles.

A run never raises for the robot's behaviour: falls, NaNs and blow-ups end it with
``fell = True`` and a ``fall_reason``. Bad model input raises `SpecError`.
"""

from __future__ import annotations

import math
import pathlib
import time
from dataclasses import dataclass

import numpy as np

from workbench.config import Design, Scenario
from workbench.errors import SpecError
from workbench.model.polygons import convex_hull, distance_outside, halfplanes
from workbench.mpc import MPCController, Status
from workbench.sim.nominal import RunResult

#: option -> (default, description). Set as ``dart.<name>`` in a design or ``<name>`` in a
#: scenario's extra keys (the scenario wins).
OPTIONS = {
    "zmp_gain": (5e-3, ("k_f of eq. (24): K = k_f m omega^2 [1/s or 1/s^2, see zmp_law]; "
                        "'velocity' law: stable for k_f m < 1, ZMP error x 1/(1 + k_f m)")),
    "zmp_leak": (1.0, "time constant [s] pulling the ZMP-control offset back to 0 (0 = none)"),
    "com_ref": ("lipm", ("COM reference: 'lipm' (LIPM state synced to the measured COM) | "
                         "'feedforward' (open-loop LIPM + eq. (24) offset)")),
    "zmp_law": ("velocity", ("com_ref = 'lipm': where eq. (24)'s k_f m omega^2 (p - p_d) acts: "
                             "'velocity' (v_d' += ..., rigid-robot form) | 'position' (x_d' += ...)")),
    "com_sync_tau": (0.05, ("com_ref = 'lipm': time constant [s] pulling the reference COM to "
                            "the model COM of the measured configuration (0 = none)")),
    "com_vsync_tau": (0.05, "same for the reference COM velocity [s] (0 = none)"),
    "zmp_offset_max": (0.05, "bound on the ZMP-control COM offset [m]"),
    "zmp_filter_hz": (10.0, "first-order low-pass of the measured ZMP [Hz] (0 = none)"),
    "zmp_noise_mm": (0.0, "ZMP sensor noise, std per axis [mm]"),
    "zmp_delay_ms": (0.0, "ZMP sensor delay [ms]"),
    "zmp_period_ms": (1.0, "ZMP sensor sampling period [ms] (sample and hold)"),
    "mismatch_z_com": (1.0, "MPC COM height = true COM height x this"),
    "payload_kg": (0.0, "mass added to the torso in DART only (unknown to IK and MPC) [kg]"),
    "ankle_stiffness": (0.0, "compliant ankles: joint spring [N m/rad] (0 = rigid servo)"),
    "ankle_damping": (None, "ankle damping [N m s/rad] (default 5 % of the stiffness)"),
    "push_duration": (0.1, "duration [s] over which a dv push is applied as a force"),
    "ik_iters": (1, "Gauss-Newton iterations of the IK per 1 ms tick"),
    "seed": (0, "random seed of the sensor noise"),
    "fall_com_drop": (0.25, "fall when the COM height drops by this much [m]"),
    "fall_tilt_deg": (30.0, "fall when the torso tilts more than this [deg]"),
    "fall_contact_ms": (100.0, "fall when the support foot bears < 5 % of the weight this long"),
    "blowup_speed": (20.0, "blow-up when the COM or a joint moves faster than this [m/s, rad/s]"),
    "duration": (None, "simulated time [s] (default: the whole walk)"),
    "collide_all_links": (False, "all links collide with the ground (default: soles only)"),
    "self_collision": (None, "self-collision with the SRDF's disabled pairs (default: model)"),
}

CHOICES = {"com_ref": ("lipm", "feedforward"), "zmp_law": ("velocity", "position")}


def _options(design: Design, scenario: Scenario) -> dict:
    src_d, src_s = design.source, "<scenario>"
    opts = {k: v[0] for k, v in OPTIONS.items()}
    for src, table, prefix in ((src_d, design.dart, "dart."), (src_s, scenario.extra, "")):
        for k, v in table.items():
            if k not in OPTIONS:
                if prefix == "":  # scenarios may carry keys of other stages
                    continue
                raise SpecError(src, prefix + k, "one of " + ", ".join(OPTIONS))
            d = OPTIONS[k][0]
            if k in CHOICES:
                if v not in CHOICES[k]:
                    raise SpecError(src, prefix + k, " or ".join(map(repr, CHOICES[k])), v)
            elif isinstance(d, bool) or k in ("self_collision", "collide_all_links"):
                if v is not None and not isinstance(v, bool):
                    raise SpecError(src, prefix + k, "true or false", v)
            elif v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))):
                raise SpecError(src, prefix + k, "a number", v)
            opts[k] = v
    for k in ("zmp_gain", "zmp_leak", "zmp_filter_hz", "zmp_noise_mm", "zmp_delay_ms",
              "payload_kg", "ankle_stiffness", "com_sync_tau", "com_vsync_tau"):
        if opts[k] < 0:
            raise SpecError(src_d, "dart." + k, "a non-negative number", opts[k])
    for k in ("zmp_period_ms", "mismatch_z_com", "push_duration", "ik_iters"):
        if opts[k] <= 0:
            raise SpecError(src_d, "dart." + k, "a positive number", opts[k])
    return opts


# --------------------------------------------------------------------------------------------
# set-up: model, design for the robot, initial configuration, reachability
# --------------------------------------------------------------------------------------------
@dataclass
class Setup:
    spec: object
    km: object
    ik: object
    design: Design          # design with the robot's foot, COM height, lateral distance, mass
    design_mpc: Design      # what the MPC believes (COM height mismatch)
    walk: object
    q0: np.ndarray          # initial configuration (pinocchio), soles on the ground
    sole_z: float           # sole frame height when the sole box touches the ground [m]


def robot_model_path(design: Design) -> str:
    return design.robot.get("model") or "talos"


def design_for_robot(design: Design, spec, mass: float) -> Design:
    """The design with foot size (the sole shrunk by feet.zmp_margin), COM height, lateral
    distance and mass of the robot model."""
    upd = {"model.z_com": spec.com_height,
           "model.foot_length": spec.foot_length - 2 * spec.zmp_margin,
           "model.foot_width": spec.foot_width - 2 * spec.zmp_margin, "walk.lateral": spec.lateral,
           "model.mass": mass}
    if all(design.values.get(k) == v for k, v in upd.items()):
        return design
    return design.with_updates(**upd)


def load_robot(design: Design):
    """(RobotSpec, KinematicModel) of the design's robot model file."""
    from workbench.sim.ik import KinematicModel
    from workbench.sim.robot import load_robot_spec

    spec = load_robot_spec(robot_model_path(design))
    return spec, KinematicModel(spec)


def prepare(design: Design, opts: dict | None = None, probe=None) -> Setup:
    """Load the robot model, check it against the walk, compute the initial configuration.

    probe: a `DartWorld` of the robot to measure the sole shapes with (built if None)."""
    from workbench.sim.ik import WholeBodyIK, foot_pose, yaw_rotation

    opts = opts or {k: v[0] for k, v in OPTIONS.items()}
    if probe is None:
        from workbench.sim.dart_world import DartWorld
        spec, km = load_robot(design)
        probe = DartWorld(spec, km)
    spec, km = probe.spec, probe.km
    ik = WholeBodyIK(km)
    d = design_for_robot(design, spec, km.mass)
    d_mpc = d if opts["mismatch_z_com"] == 1.0 else d.with_updates(
        **{"model.z_com": spec.com_height * opts["mismatch_z_com"]})
    walk = d.make_walk()
    src = spec.source
    # posture of the file: both soles flat and at the same height
    L, R, _, _ = km.fk(km.q_posture)
    for side, M in (("left", L), ("right", R)):
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, M.rotation[2, 2]))))
        if tilt > 1.0:
            raise SpecError(src, "posture", f"a posture with the {side} sole flat on the ground "
                            "(tilt <= 1 deg)", f"{tilt:.2f} deg")
    dz = abs(L.translation[2] - R.translation[2])
    if dz > 2e-3:
        raise SpecError(src, "posture", "a posture with both soles on the ground (height "
                        "difference <= 2 mm)", f"{dz * 1e3:.1f} mm")
    if spec.max_stride is not None and design.values["walk.stride"] > spec.max_stride:
        raise SpecError(src, "walk.max_stride", f"a walk with stride <= {spec.max_stride} m",
                        design.values["walk.stride"])
    # sole frame height above the sole box bottom, from the collision shapes
    probe.set_configuration(km.q_posture)
    sole_z = float(L.translation[2] - probe.sole_lowest_z())
    f0, f1 = walk.footprints[0], walk.footprints[1]
    feet0 = {f0.side: f0, f1.side: f1}
    q = km.q_posture.copy()
    q[2] += -min(L.translation[2], R.translation[2]) + sole_z
    com0 = np.r_[0.5 * (f0.center + f1.center), spec.com_height]
    yaw0 = 0.5 * (f0.yaw + f1.yaw)
    for _ in range(2):
        q, err = ik.solve(q, com0, foot_pose(feet0["left"].x, feet0["left"].y, feet0["left"].yaw,
                                             sole_z),
                          foot_pose(feet0["right"].x, feet0["right"].y, feet0["right"].yaw,
                                    sole_z), yaw_rotation(yaw0), iters=50)
        probe.set_configuration(q)
        low = probe.sole_lowest_z()
        sole_z -= low
        q[2] -= low
    if err > 1e-6 or km_limits(ik, q):
        raise SpecError(src, "walk.com_height", "a COM height the legs reach standing on the "
                        "initial feet", f"{spec.com_height} m (IK error {err:.2g}, joints at "
                        f"limits {km_limits(ik, q)})")
    _check_reachable(spec, ik, walk, q, sole_z, design)
    return Setup(spec, km, ik, d, d_mpc, walk, q, sole_z)


def km_limits(ik, q):
    return ik.within_limits(q, margin=1e-3)


def _check_reachable(spec, ik, walk, q0, sole_z, design):
    """IK at the extreme poses of every step: double support with the COM between the feet,
    mid-swing with the COM over the stance foot and the swing foot at clearance."""
    from workbench.sim.ik import foot_pose, yaw_rotation

    fp = walk.footprints
    q = q0.copy()
    for k in range(1, walk.n_steps + 1):
        prev, st, nxt = fp[k - 1], fp[k], fp[k + 1]
        poses = []
        mid = 0.5 * (prev.center + st.center)
        poses.append((mid, {prev.side: (prev, sole_z), st.side: (st, sole_z)}, "ds"))
        sw = 0.5 * (prev.center + nxt.center)
        from workbench.model.walk import Footprint
        swf = Footprint(float(sw[0]), float(sw[1]), 0.5 * (prev.yaw + nxt.yaw), prev.side)
        poses.append((st.center * 0.7 + mid * 0.3,
                      {st.side: (st, sole_z), prev.side: (swf, sole_z + spec.swing_clearance)},
                      "ss"))
        for com_xy, feet, kind in poses:
            Lf, Rf = feet["left"], feet["right"]
            yaw = 0.5 * (Lf[0].yaw + Rf[0].yaw)
            q, err = ik.solve(q, np.r_[com_xy, spec.com_height],
                              foot_pose(Lf[0].x, Lf[0].y, Lf[0].yaw, Lf[1]),
                              foot_pose(Rf[0].x, Rf[0].y, Rf[0].yaw, Rf[1]),
                              yaw_rotation(yaw), iters=60)
            lim = ik.within_limits(q, margin=0.0)
            if err > 1e-4 or lim:
                raise SpecError(spec.source, "walk.com_height",
                                f"a COM height and stride the legs reach (step {k}, {kind}: "
                                f"stride {design.values['walk.stride']} m)",
                                f"{spec.com_height} m: IK error {err:.3g}"
                                + (f", joints at limits {lim[:3]}" if lim else ""))


# --------------------------------------------------------------------------------------------
# the run
# --------------------------------------------------------------------------------------------
def _pose(cache, tgt):
    """SE3 of a sole target (x, y, z, yaw), cached for the (constant) stance targets."""
    from workbench.sim.ik import foot_pose

    M = cache.get(tgt)
    if M is None:
        M = foot_pose(tgt[0], tgt[1], tgt[3], tgt[2])
        if len(cache) < 64:
            cache[tgt] = M
    return M


def _yaw(cache, yaw):
    from workbench.sim.ik import yaw_rotation

    key = ("yaw", yaw)
    R = cache.get(key)
    if R is None:
        R = cache[key] = yaw_rotation(yaw)
    return R


def _swing(t, t0, t1, a, b, clearance, sole_z):
    """Swing-foot (x, y, z, yaw) at t: lift-off at t0 from a, touchdown at t1 on b."""
    s = min(max((t - t0) / (t1 - t0), 0.0), 1.0)
    sh = min(max((s - 0.1) / 0.8, 0.0), 1.0)
    h = sh * sh * sh * (10.0 + sh * (-15.0 + 6.0 * sh))       # quintic smoothstep
    z = sole_z + clearance * 16.0 * s * s * (1.0 - s) * (1.0 - s)
    return (a.x + h * (b.x - a.x), a.y + h * (b.y - a.y), z, a.yaw + h * (b.yaw - a.yaw))


def run_fullbody(design: Design, scenario: Scenario | None = None,
                 workdir: pathlib.Path | None = None, compiled_step=None) -> RunResult:
    """Walk the design's walk with the full-body robot in DART.

    Args:
        design: the design (``robot.model`` names the robot model file, default "talos"; its foot
            size, COM height, lateral distance and mass replace the design's).
        scenario: pushes and ``extra`` options (see `OPTIONS`).
        workdir: if given, ``fullbody_settings.json`` is written there: the resolved robot
            model (file, URDF, feet, COM height, actuation) and controller options used (the
            trace is returned; the pipeline stores it).
        compiled_step: optional replacement of the Python MPC: an object with
            ``step(t, xi, p_prev) -> Plan`` (e.g. a compiled C solver wrapper), or a callable
            ``f(setup_design_mpc, walk) -> such an object``.

    Returns:
        `RunResult(metrics, trace)`.
    """
    from workbench.sim.dart_world import DartWorld

    t_wall0 = time.perf_counter()
    scenario = scenario or Scenario()
    opts = _options(design, scenario)
    spec, km = load_robot(design)
    world = DartWorld(spec, km, dt=float(design.sim.dt),
                      collide_all_links=bool(opts["collide_all_links"]),
                      self_collision=opts["self_collision"],
                      ankle_stiffness=opts["ankle_stiffness"] or None,
                      ankle_damping=opts["ankle_damping"], payload_kg=opts["payload_kg"])
    S = prepare(design, opts, probe=world)
    ik, walk = S.ik, S.walk
    dmpc = S.design_mpc
    if compiled_step is None:
        ctrl = MPCController(dmpc, walk)
    elif hasattr(compiled_step, "step"):
        ctrl = compiled_step
    else:
        ctrl = compiled_step(dmpc, walk)
    ref = ctrl.reference if hasattr(ctrl, "reference") else MPCController(dmpc, walk).reference

    if workdir is not None:
        _write_settings(pathlib.Path(workdir), spec, S, opts, world)
    world.set_configuration(S.q0)
    world.place_on_ground()
    dt = world.dt
    omega_m = dmpc.omega                     # the controller's omega
    mass_m = km.mass                         # the controller's mass (payload unknown)
    duration = float(opts["duration"] or S.design.duration)
    n_ticks = round(duration / dt)
    per_solve = max(1, round(float(dmpc.mpc.solve_period) / dt))
    weight = world.skel.getMass() * 9.81
    z_com = spec.com_height

    # pushes -> force per tick
    push_f = {}
    for p in scenario.pushes:
        if p.force is not None:
            f, dur = np.asarray(p.force, float), p.duration
        else:
            dur = float(opts["push_duration"])
            f = np.asarray(p.dv, float) * world.skel.getMass() / dur
        i0, i1 = round(p.t / dt), round((p.t + dur) / dt)
        for i in range(i0, max(i1, i0 + 1)):
            push_f[i] = push_f.get(i, np.zeros(2)) + f

    # sensor model
    rng = np.random.default_rng(int(opts["seed"]))
    delay_n = round(opts["zmp_delay_ms"] * 1e-3 / dt)
    period_n = max(1, round(opts["zmp_period_ms"] * 1e-3 / dt))
    noise = opts["zmp_noise_mm"] * 1e-3
    fc = opts["zmp_filter_hz"]
    alpha = 1.0 - math.exp(-2 * math.pi * fc * dt) if fc > 0 else 1.0
    K = opts["zmp_gain"] * mass_m * omega_m ** 2
    leak = 1.0 / opts["zmp_leak"] if opts["zmp_leak"] > 0 else 0.0
    dmax = opts["zmp_offset_max"]
    lipm_ref = opts["com_ref"] == "lipm"
    c_prev = None
    zmp_on_v = opts["zmp_law"] == "velocity"
    bx = dt / opts["com_sync_tau"] if opts["com_sync_tau"] > 0 else 0.0
    bv = dt / opts["com_vsync_tau"] if opts["com_vsync_tau"] > 0 else 0.0

    # state of the controller
    q_ref = S.q0.copy()
    c0, _ = world.com()
    x_ff = c0[:2].copy()
    v_ff = np.zeros(2)
    dx = np.zeros(2)
    p_d = x_ff.copy()
    p_hist = [c0[:2].copy()] * (delay_n + 1)
    p_sens = c0[:2].copy()
    p_filt = c0[:2].copy()
    ep, em = math.exp(omega_m * dt), math.exp(-omega_m * dt)
    ch, sh = 0.5 * (ep + em), 0.5 * (ep - em)

    T = np.arange(n_ticks + 1) * dt
    XI = np.full((n_ticks + 1, 2), np.nan)
    X = np.full((n_ticks + 1, 3), np.nan)
    XC = np.full((n_ticks + 1, 2), np.nan)
    PD = np.full((n_ticks + 1, 2), np.nan)
    PM = np.full((n_ticks + 1, 2), np.nan)
    PS = np.full((n_ticks + 1, 2), np.nan)
    FZ = np.full((n_ticks + 1, 2), np.nan)
    MG = np.full(n_ticks + 1, np.nan)                # ZMP margin [m]
    FEET = np.full((n_ticks + 1, 2, 3), np.nan)     # (left, right) x, y, yaw of the soles
    solve_t, solve_P, solve_tc, solve_st, solve_time = [], [], [], [], []
    t_phys = t_ik = t_mpc = 0.0
    fell, reason, fall_t = False, "", None
    low_contact = 0
    contact_lim = round(opts["fall_contact_ms"] * 1e-3 / dt)
    tilt_lim = math.radians(opts["fall_tilt_deg"])
    vmax = float(opts["blowup_speed"])
    fallback = 0
    phase_cache = {}
    anchors = {}
    slip_max = 0.0
    margin_min = np.inf
    last_phase = -1
    v_ref = np.zeros(len(world.dart_idx))
    ik_iters = int(opts["ik_iters"])
    ik_err_max = 0.0
    feet_now, pose_cache = {}, {}
    poly_key, poly_pts, poly_v, poly_h = None, None, None, None
    i = 0
    t_loop0 = time.perf_counter()
    t_setup = t_loop0 - t_wall0
    for i in range(n_ticks + 1):
        t = i * dt
        # ---- measure ----
        c, cv = world.com()
        zmp, _, per = world.contact_state()
        pos = world.skel.getPositions()
        vel = world.skel.getVelocities()
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(vel))):
            fell, reason = True, "nan"
        elif np.abs(vel[6:]).max() > vmax * 5 or np.linalg.norm(cv) > vmax:
            fell, reason = True, "blowup"
        xi = c[:2] + cv[:2] / omega_m
        X[i], XI[i], PM[i] = c, xi, zmp
        FZ[i] = per["left"], per["right"]
        ph_i = max(int(walk.phase_index(t)), 0)
        if ph_i not in phase_cache:
            phase_cache[ph_i] = walk.phase(t)
        ph = phase_cache[ph_i]
        if not fell:
            Rb = world.skel.getRootBodyNode().getWorldTransform().rotation()
            torso_tilt = math.acos(max(-1.0, min(1.0, world.torso.getWorldTransform()
                                                  .rotation()[2, 2])))
            if c[2] < z_com - opts["fall_com_drop"]:
                fell, reason = True, "com_height"
            elif torso_tilt > tilt_lim or math.acos(max(-1.0, min(1.0, Rb[2, 2]))) > tilt_lim:
                fell, reason = True, "torso_tilt"
            else:
                sup = [f.side for f in ph.feet]
                f_sup = sum(per[s] for s in sup)
                low_contact = low_contact + 1 if f_sup < 0.05 * weight else 0
                if low_contact > contact_lim:
                    fell, reason = True, "lost_contact"
        if fell:
            fall_t = t
            break
        # foot slip: stance sole vs where its support phase began (sampled every 10 ms)
        if ph_i != last_phase or i % 10 == 0:
            feet_now = world.foot_poses()
            if ph_i != last_phase:
                anchors = {f.side: feet_now[f.side][:2].copy() for f in ph.feet}
                last_phase = ph_i
            for s_, a_ in anchors.items():
                slip_max = max(slip_max, float(np.hypot(*(feet_now[s_][:2] - a_))))
        FEET[i, 0] = feet_now["left"][[0, 1, 3]]
        FEET[i, 1] = feet_now["right"][[0, 1, 3]]
        # ZMP margin: signed distance (positive inside) of the measured ZMP to the edge of the
        # support polygon of the feet in contact now (hull of their sole boxes' ground
        # projections at this tick's poses; recomputed only when a sole moved by > 0.1 mm)
        if math.isfinite(zmp[0]):
            key = tuple(s_ for s_ in ("left", "right") if per[s_] > 0.0)
            if key:
                pts = world.sole_footprints()
                pts = np.vstack([pts[s_] for s_ in key])
                if poly_key != key or np.abs(pts - poly_pts).max() > 1e-4:
                    poly_key, poly_pts = key, pts
                    poly_v = convex_hull(pts)
                    poly_h = halfplanes(poly_v)
                mg = float(np.min(poly_h[1] - poly_h[0] @ zmp))
                if mg < 0.0:
                    mg = -float(distance_outside(zmp, poly_v)[0])
                margin_min = min(margin_min, mg)
                MG[i] = mg
        # ---- ZMP sensor: delay, sample and hold, noise, low-pass ----
        p_hist.append(zmp if np.all(np.isfinite(zmp)) else p_hist[-1])
        p_hist.pop(0)
        if i % period_n == 0:
            p_sens = p_hist[0] + (rng.normal(0.0, noise, 2) if noise > 0 else 0.0)
        p_filt = p_filt + alpha * (p_sens - p_filt)
        PS[i] = p_filt
        # ---- MPC ----
        if i % per_solve == 0:
            tm = time.perf_counter()
            plan = ctrl.step(t, xi, p_d)
            t_mpc += time.perf_counter() - tm
            st = int(plan.status)
            if st in (1, 2):
                fallback += 1
            if plan.status != Status.FAILED and np.all(np.isfinite(plan.p)):
                p_d = np.asarray(plan.p, float)
            solve_t.append(t)
            solve_P.append(np.asarray(plan.P))
            solve_tc.append(np.asarray(plan.t_control))
            solve_st.append(st)
            solve_time.append(plan.solve_time)
        PD[i] = p_d
        # ---- COM reference: LIPM feed-forward + ZMP control (eq. 24) ----
        tk = time.perf_counter()
        if lipm_ref:
            # the reference state follows the measured COM state (as the controller's model
            # computes it from the measured configuration: a payload it does not know shifts
            # DART's COM, not this one) ...
            c_est = world.model_com(c)
            if c_prev is None:
                c_prev = c_est
            x_ff += bx * (c_est - x_ff)
            v_ff += bv * ((c_est - c_prev) / dt - v_ff)
            c_prev = c_est
            # ... the ZMP controller (eq. 24) corrects it from the measured ZMP ...
            if zmp_on_v:    # rigid-robot form: on the reference velocity, v_d' += K (p - p_d)
                v_ff += dt * K * (p_filt - p_d)
            else:           # literal eq. (24): on the reference position, x_d' += K (p - p_d)
                x_ff += dt * K * (p_filt - p_d)
            # ... and the LIPM (eq. 3) with the desired ZMP moves it one tick (exact)
            e_ff = x_ff - p_d
            x_ff, v_ff = p_d + ch * e_ff + sh * v_ff / omega_m, omega_m * sh * e_ff + ch * v_ff
            xc = x_ff.copy()
        else:
            e_ff = x_ff - p_d
            x_ff, v_ff = p_d + ch * e_ff + sh * v_ff / omega_m, omega_m * sh * e_ff + ch * v_ff
            dx = dx + dt * (K * (p_filt - p_d) - leak * dx)
            nd = math.hypot(dx[0], dx[1])
            if nd > dmax:
                dx *= dmax / nd
            xc = x_ff + dx
        XC[i] = xc
        # ---- feet ----
        if ph.kind == "ss":
            st_f = ph.feet[0]
            k = (ph.index) // 2
            a, bb = walk.footprints[k - 1], walk.footprints[k + 1]
            sw = _swing(t + dt, ph.t_start, ph.t_end, a, bb, spec.swing_clearance, S.sole_z)
            tgt = {st_f.side: (st_f.x, st_f.y, S.sole_z, st_f.yaw), a.side: sw}
        else:
            tgt = {f.side: (f.x, f.y, S.sole_z, f.yaw) for f in ph.feet}
        Lt, Rt = tgt["left"], tgt["right"]
        q_new, err = ik.solve(q_ref, np.array([xc[0], xc[1], z_com]), _pose(pose_cache, Lt),
                              _pose(pose_cache, Rt), _yaw(pose_cache, 0.5 * (Lt[3] + Rt[3])),
                              iters=ik_iters, final_check=False)
        ik_err_max = max(ik_err_max, err) if i > 5 else ik_err_max
        v_ref = (q_new[world.pin_q_idx] - q_ref[world.pin_q_idx]) / dt
        q_ref = q_new
        t_ik += time.perf_counter() - tk
        # ---- physics ----
        tp = time.perf_counter()
        world.command(q_ref, v_ref)
        if i in push_f:
            f2 = push_f[i]
            world.push([f2[0], f2[1], 0.0])
        world.step()
        t_phys += time.perf_counter() - tp
    n = (i + 1) if not fell else i
    n = max(n, 1)
    wall = time.perf_counter() - t_wall0
    loop_wall = time.perf_counter() - t_loop0
    ts = T[:n]
    xi_ref = ref.xi(ts)
    err = np.linalg.norm(XI[:n] - xi_ref, axis=1)
    zerr = PD[:n] - PM[:n]
    zok = np.all(np.isfinite(zerr), axis=1)
    zn = np.linalg.norm(zerr[zok], axis=1)
    # the same on 20 ms averages (DART's rigid contacts chatter at 1 ms: single-tick ZMP jumps of
    # ~15 mm that no controller can follow)
    w20 = np.ones(20) / 20
    zf = np.stack([np.convolve(np.where(zok, zerr[:, j], 0.0), w20, "valid")
                   / np.maximum(np.convolve(zok.astype(float), w20, "valid"), 1e-9)
                   for j in range(2)], axis=1) if n >= 20 else np.zeros((0, 2))
    zfn = np.linalg.norm(zf, axis=1)
    sim_t = float(ts[-1]) if len(ts) else 0.0
    steps_done = sum(1 for k in range(1, walk.n_steps + 1)
                     if walk.step_start(k) + walk.t_step <= (fall_t if fell else sim_t + 1e-9))
    lo, hi = walk.bounds_of_true_polygon(ts)
    metrics = {
        "fell": bool(fell),
        "fall_time_s": float(fall_t) if fell else None,
        "fall_reason": reason if fell else "",
        "cp_err_rms_mm": float(np.sqrt(np.mean(err ** 2)) * 1e3),
        "cp_err_max_mm": float(err.max() * 1e3),
        "zmp_track_rms_mm": float(np.sqrt(np.mean(zn ** 2)) * 1e3) if len(zn) else float("nan"),
        "zmp_track_rms_20ms_mm": float(np.sqrt(np.mean(zfn ** 2)) * 1e3) if len(zfn)
        else float("nan"),
        "zmp_margin_min_mm": float(margin_min * 1e3) if np.isfinite(margin_min) else float("nan"),
        "foot_slip_max_mm": float(slip_max * 1e3),
        "qp_solve_median_us": float(np.median(solve_time) * 1e6) if solve_time else float("nan"),
        "n_solves": len(solve_t),
        "fallback_count": int(fallback),
        "failed_count": int(sum(1 for s in solve_st if s == 3)),
        "steps_completed": int(steps_done),
        "n_steps": int(walk.n_steps),
        "ended_standing": bool(not fell and sim_t >= S.design.duration - 1e-6
                               and float(np.linalg.norm(world.com()[1][:2])) < 0.05),
        "ik_err_max_mm": float(ik_err_max * 1e3),
        "sim_time_s": sim_t,
        "wall_s": wall,
        "rtf": sim_t / loop_wall if loop_wall > 0 else float("nan"),
        "rtf_with_setup": sim_t / wall if wall > 0 else float("nan"),
        "time_setup_s": t_setup,
        "time_physics_s": t_phys,
        "time_ik_s": t_ik,
        "time_mpc_s": t_mpc,
        "robot": spec.name,
        "z_com": z_com,
        "mass_kg": float(world.skel.getMass()),
    }
    trace = {"t": ts, "xi": XI[:n], "xi_ref": xi_ref, "x": X[:n, :2], "com_z": X[:n, 2],
             "x_ref": XC[:n], "p": PD[:n], "p_meas": PM[:n], "p_sensor": PS[:n],
             "p_ref": ref.zmp(ts), "fz": FZ[:n], "zmp_margin": MG[:n], "feet": FEET[:n], "support_lo": lo, "support_hi": hi,
             "solve_t": np.array(solve_t), "solve_P": np.array(solve_P),
             "solve_tc": np.array(solve_tc), "solve_status": np.array(solve_st, dtype=int),
             "solve_time": np.array(solve_time)}
    return RunResult(metrics, trace)


def _write_settings(workdir: pathlib.Path, spec, S: Setup, opts: dict, world) -> None:
    """The resolved robot model and controller options of a run, as JSON (small, cheap)."""
    import json

    keep = ("source", "name", "urdf", "srdf", "posture_name", "left_sole", "right_sole",
            "foot_length", "foot_width", "zmp_margin", "torso_frame", "ik_joints", "com_height",
            "lateral", "swing_clearance", "max_stride", "servo_gain", "friction",
            "self_collision", "ankle_joints", "hold_stiffness", "hold_damping")
    out = {"robot": {k: getattr(spec, k) for k in keep},
           "mass_kg": float(world.skel.getMass()), "sole_z": S.sole_z,
           "mpc_model": {k: S.design_mpc.values[k] for k in
                         ("model.z_com", "model.mass", "model.foot_length", "model.foot_width",
                          "walk.lateral")},
           "options": opts}
    workdir.mkdir(parents=True, exist_ok=True)
    (workdir / "fullbody_settings.json").write_text(json.dumps(out, indent=1, default=str))


def push_boundary(design: Design, direction=(0.0, 1.0), t_push: float = 2.0,
                  duration: float = 0.1, lo: float = 0.0, hi: float = 40.0, tol: float = 1.0,
                  extra: dict | None = None, sim_duration: float | None = None) -> dict:
    """Bisection of the largest push impulse [N s] (force along `direction` for `duration` s
    on the torso at `t_push`) the design survives.

    Returns {"impulse_Ns", "force_N", "direction", "runs": [(impulse, fell, reason)], ...}:
    the largest impulse survived and the smallest that made it fall are within `tol`.
    """
    u = np.asarray(direction, float)
    u = u / np.linalg.norm(u)
    runs = []

    def falls(imp):
        f = (u * imp / duration).tolist()
        ex = dict(extra or {})
        if sim_duration is not None:
            ex["duration"] = sim_duration
        sc = Scenario.from_dict({"name": "push", "pushes": [
            {"t": t_push, "force": f, "duration": duration}], **ex})
        m = run_fullbody(design, sc).metrics
        runs.append((float(imp), bool(m["fell"]), m["fall_reason"]))
        return m["fell"]

    if falls(lo):
        return {"impulse_Ns": float("nan"), "force_N": float("nan"), "direction": u.tolist(),
                "runs": runs, "note": "falls without push"}
    if not falls(hi):
        return {"impulse_Ns": float(hi), "force_N": hi / duration, "direction": u.tolist(),
                "runs": runs, "note": f"survives the upper bound {hi} N s"}
    a, b = lo, hi
    while b - a > tol:
        m = 0.5 * (a + b)
        if falls(m):
            b = m
        else:
            a = m
    return {"impulse_Ns": float(a), "force_N": a / duration, "fall_impulse_Ns": float(b),
            "direction": u.tolist(), "duration_s": duration, "t_push_s": t_push, "runs": runs}
