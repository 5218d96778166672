"""The closed loop of a full-body run: measure, MPC, COM reference, IK, physics, every tick."""

from __future__ import annotations

import contextlib
import json
import math
import pathlib
import time
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from workbench.config import Design, Scenario
from workbench.model.walk import Walk
from workbench.mpc import Status
from workbench.mpc.controller import Controller, make_controller
from workbench.sim.common import RunResult, SolveLog, push_ticks
from workbench.sim.dart_world import DartWorld
from workbench.sim.robot import load_robot_spec

from .com_reference import make_com_reference
from .metrics import Recorder, fullbody_metrics
from .momentum import MomentumZMP, sole_excess
from .monitor import FallMonitor, SupportMetrics
from .options import resolve_options
from .preparation import Setup, load_robot, prepare, robot_model_path
from .replay_rec import ReplayRecorder
from .sensor import ZMPSensor
from .swing import AdaptiveSwingPlanner, SwingPlanner, TouchdownDetector

#: file a run writes into its work directory: the resolved robot model and options (JSON)
SETTINGS_FILE = "fullbody_settings.json"
#: the IK's first ticks (warm start from the initial configuration) do not count in ik_err_max
IK_SETTLE = 0.005


def make_world(design: Design, opts: dict) -> DartWorld:
    """The DART world of the design's robot with the run's options (payload, ankles, contacts)."""
    spec, km = load_robot(design)
    return DartWorld(spec, km, dt=float(design.sim.dt), g=float(design.model.g),
                     collide_all_links=bool(opts["collide_all_links"]),
                     self_collision=opts["self_collision"],
                     ankle_stiffness=opts["ankle_stiffness"] or None,
                     ankle_damping=opts["ankle_damping"], payload_kg=opts["payload_kg"])


#: the parts of a run's loop that are timed (metrics ``time_<part>_s``): physics (servo
#: commands, push, DART step), ik (sole targets and the IK), com_ref, mpc (the controller's
#: step), measure (COM, contacts, sole transforms, CP), monitor (walk phase, fall check, foot
#: slip), record (sensor model and the trace rows); after the loop, metrics (ZMP margin, trace
#: and metrics). What the loop's wall time has beyond these is ``time_rest_s``.
TIMED = ("physics", "ik", "com_ref", "mpc", "measure", "monitor", "record")


class Measured(NamedTuple):
    """What a tick measures of the robot in DART (`_Loop._measure`)."""

    c: np.ndarray           #: COM [m] (3,), DART's (with the payload)
    cv: np.ndarray          #: COM velocity [m/s] (3,)
    pos: np.ndarray         #: joint positions (DART's generalized coordinates)
    vel: np.ndarray         #: joint velocities
    cx: float               #: COM x [m]
    cy: float               #: COM y [m]
    xix: float              #: CP x = cx + vx / omega [m] (the controller's omega)
    xiy: float              #: CP y [m]
    zx: float               #: contact ZMP x [m]
    zy: float               #: contact ZMP y [m]
    f_left: float           #: vertical contact force on the left sole [N]
    f_right: float          #: vertical contact force on the right sole [N]
    in_left: bool           #: the left sole carries weight (f_left > 0)
    in_right: bool          #: the right sole carries weight


class _Loop:
    """The parts of one run and the loop that ticks them: every tick measures, checks,
    controls, actuates and integrates (`run`), each step a method of its own."""

    def __init__(self, S: Setup, world: DartWorld, ctrl: Controller, opts: dict,
                 scenario: Scenario, n_ticks: int):
        self.S, self.world, self.ctrl, self.n_ticks = S, world, ctrl, n_ticks
        dt, dmpc = world.dt, S.design_mpc
        self.omega = dmpc.omega                                 # the controller's omega
        self.per_solve = max(1, round(float(dmpc.mpc.solve_period) / dt))
        self.ik_iters, self.ik_settle = int(opts["ik_iters"]), round(IK_SETTLE / dt)
        mass = world.skel.getMass()                             # DART's (with the payload)
        force = push_ticks(scenario.pushes, dt, n_ticks + 1,
                           dv_as_force=(mass, float(opts["push_duration"]))).force
        self.push_at = {int(i): [float(force[i, 0]), float(force[i, 1]), 0.0]
                        for i in np.flatnonzero(np.any(force != 0.0, axis=1))}
        self.c0 = c0 = world.com()[0][:2].copy()
        self.sensor = ZMPSensor.from_options(opts, c0, dt)
        # the controller's mass: the payload is unknown to it
        self.com_ref = make_com_reference(opts, c0, dt, self.omega, S.km.mass)
        # zmp_momentum = "clip": the ZMP shift of the commanded motion's angular momentum, and
        # the stance sole's half sizes it is kept within (`_com_target`)
        self.momentum = MomentumZMP(S.km.model, dt, float(S.design.model.g)) \
            if opts["zmp_momentum"] == "clip" else None
        margin = float(opts["zmp_momentum_margin"])
        self._sole_half = (0.5 * S.spec.foot_length - margin, 0.5 * S.spec.foot_width - margin)
        self.clip_ticks = 0             # ticks whose COM reference the clip changed
        # an adapting MPC re-plans the walk: the swing follows the walk it executes
        self.adaptive = bool(getattr(ctrl, "adaptive", False))
        self.swing = (AdaptiveSwingPlanner if self.adaptive else SwingPlanner)(
            S.walk, S.spec.swing_clearance, S.sole_z)
        self.falls = FallMonitor(opts, S.spec.com_height, mass * float(S.design.model.g), dt,
                                 up_from_start=S.spec.torso_upright == "posture"
                                 or any(S.spec.base_rpy))
        self.touchdowns = TouchdownDetector(mass * float(S.design.model.g)) \
            if self.adaptive and opts["touchdown"] == "contact" else None
        self.support = SupportMetrics(dt)
        self.log, self.rec = SolveLog(), Recorder(n_ticks, dt)
        self.replay = ReplayRecorder(world, dt)
        self.fall: tuple | None = None
        self.ik_err_max = 0.0
        self.times = dict.fromkeys(TIMED, 0.0)
        self.n_monitored = 0            # ticks that passed the fall check (their support data)
        # the state the ticks carry: the joint reference the servos track (the IK's last
        # solution), the desired ZMP [m] the MPC holds until its next solve (a failed or
        # non-finite plan keeps the previous one)
        self._q_ref = S.q0.copy()
        self._p_held = (float(c0[0]), float(c0[1]))
        self._skel = world.skel
        self._sole_left, self._sole_right = world.sole_boxes()
        self._payload = world.payload_kg != 0.0
        self._ph_idx: list | None = None
        self._support_of: dict = {}     # per phase index: (stands on left, on right)
        # the recorder's rows (Python lists, into arrays after the loop: no numpy call a tick)
        rows = self.rec.rows
        self._measured, self._control_rows = rows.measured, rows.control
        self._soles, self._feet_at = rows.soles, rows.feet_at

    def zmp_margins(self) -> None:
        """The ZMP margin of every monitored tick into the recorder (after the loop)."""
        rec, n = self.rec, self.n_monitored
        zmp = rec.measured[:n, 5:7]
        rec.zmp_margin[:n] = self.support.margins(self.world, zmp, rec.contact[:n],
                                                  rec.sole_T[:n])

    def run(self) -> int:
        """Tick until the end or a fall; returns the number of ticks recorded.

        A tick at t = i dt [s]: `_measure` DART's state; `_phase` of the walk (re-planned on
        an early touchdown, `_landed`); `_fallen` ends the run, else `_record_support` and
        `_sense` (the ZMP sensor, the replay's sample); `_control` (the MPC every solve
        period), `_com_target`, `_ik` towards the next tick's targets, `_record_control`;
        `_actuate` (servo commands) and `_integrate` (push, DART step). Each part is timed into
        `times` (`TIMED`); the trace rows are written into arrays after the loop."""
        dt, rec, pc = self.world.dt, self.rec, time.perf_counter
        if not self.adaptive:           # the phase of every tick, looked up once
            self._ph_idx = np.maximum(self.S.walk.phase_index(rec.t), 0).tolist()
        measure, phase, fallen, record_support = (self._measure, self._phase, self._fallen,
                                                  self._record_support)
        sense, control, com_target, ik = self._sense, self._control, self._com_target, self._ik
        record_control, actuate, integrate = (self._record_control, self._actuate,
                                              self._integrate)
        t_phys = t_ik = t_com = t_mpc = t_meas = t_mon = t_rec = 0.0
        i = 0
        try:
            for i in range(self.n_ticks + 1):
                t = i * dt
                t0 = pc()
                m = measure(i)
                t1 = pc()
                pi, ph = phase(i, t, m.f_left, m.f_right)
                reason = fallen(m, pi, ph)
                if reason:
                    self.fall = (t, reason)
                    self.n_monitored = i
                    t_meas += t1 - t0
                    t_mon += pc() - t1
                    return max(i, 1)
                record_support(pi, ph)
                t2 = pc()
                px, py = sense(i, m)
                t3 = pc()
                control(i, t, m)
                t4 = pc()
                xcx, xcy = com_target(m, px, py, ph)
                t5 = pc()
                q_new = ik(i, t + dt, xcx, xcy, ph)
                t6 = pc()
                record_control(px, py, xcx, xcy)
                t7 = pc()
                actuate(q_new, m.pos)
                integrate(i)
                t8 = pc()
                t_meas += t1 - t0
                t_mon += t2 - t1
                t_rec += (t3 - t2) + (t7 - t6)
                t_mpc += t4 - t3
                t_com += t5 - t4
                t_ik += t6 - t5
                t_phys += t8 - t7
            self.n_monitored = i + 1
            return i + 1
        finally:
            t0 = pc()
            rec.fill()
            t_rec += pc() - t0
            self.times.update(physics=t_phys, ik=t_ik, com_ref=t_com, mpc=t_mpc,
                              measure=t_meas, monitor=t_mon, record=t_rec)

    # ---- measure ----------------------------------------------------------------------------
    def _measure(self, i: int) -> Measured:
        """DART's state at tick i, read once (the fall check and the servo commands use it):
        the COM [m] and its velocity [m/s], the CP [m], the contact ZMP [m] and the soles'
        vertical forces [N]. Appends the tick's trace row, and the world transforms of the
        soles in contact (the ZMP margin reads only those, after the loop)."""
        skel, omega = self._skel, self.omega
        c, cv = skel.getCOM(), skel.getCOMLinearVelocity()
        pos, vel = skel.getPositions(), skel.getVelocities()
        zx, zy, _, f_left, f_right = self.world.contact_zmp()
        cx, cy, cz = c.tolist()
        cvx, cvy, _ = cv.tolist()
        xix, xiy = cx + cvx / omega, cy + cvy / omega
        in_left, in_right = f_left > 0.0, f_right > 0.0
        if in_left or in_right:
            self._soles.append((i, self._sole_left.getWorldTransform().matrix() if in_left
                                else None,
                                self._sole_right.getWorldTransform().matrix() if in_right
                                else None))
        self._measured.append((cx, cy, cz, xix, xiy, zx, zy, f_left, f_right))
        # tuple.__new__: the tuple without Measured's keyword-taking __new__ (a tick's cost)
        return tuple.__new__(Measured, (c, cv, pos, vel, cx, cy, xix, xiy, zx, zy, f_left,
                                        f_right, in_left, in_right))

    # ---- check ------------------------------------------------------------------------------
    def _phase(self, i: int, t: float, f_left: float, f_right: float) -> tuple:
        """The walk's phase at tick i, t [s]: (its index, the phase) of the walk as planned,
        or, when the MPC adapts it, of the walk as executed (re-planned from where the swing
        foot stands when it lands early: `_landed`; forces [N])."""
        swing = self.swing
        if not self.adaptive:
            pi = self._ph_idx[i]
            return pi, swing.phase_of(pi, t)
        pi = swing.phase_index(t)
        ph = swing.phase_of(pi, t)
        if ph.kind == "ss" and self._landed(t, ph, f_left, f_right):
            pi = swing.phase_index(t)
            ph = swing.phase_of(pi, t)
        return pi, ph

    def _landed(self, t: float, ph, f_left: float, f_right: float) -> bool:
        """An adapting design's swing foot that carries weight early re-plans the walk from
        where it stands (`TouchdownDetector`, `AdaptiveController.land`)."""
        if self.touchdowns is None:
            return False
        f = self.touchdowns.landed(t, self.swing.walk, ph, f_left, f_right)
        if f is None:
            return False
        x, y, _, yaw = self.world.foot_poses()[self.swing.walk.footprints[f].side]
        if not self.ctrl.land(t, f, (x, y), yaw):
            return False
        self.swing.follow(self.ctrl.walk)
        return True

    def _fallen(self, m: Measured, pi: int, ph) -> str:
        """Why the robot has fallen at this tick ("" or None if it has not: `FallMonitor`),
        from the measurement and the feet phase pi stands on."""
        sup = self._support_of.get(pi)
        if sup is None:
            sides = {f.side for f in ph.feet}
            sup = self._support_of[pi] = ("left" in sides, "right" in sides)
        return self.falls.check_fast(self.world, m.c, m.cv, m.f_left, m.f_right, *sup,
                                     m.pos, m.vel)

    def _record_support(self, pi: int, ph) -> None:
        """The support feet of the tick (`SupportMetrics.feet`: foot slip), a new sample
        only when they change; the tick's row points at the latest."""
        feet_samples = self.rec.feet_samples
        feet = self.support.feet(self.world, pi, ph)
        if feet is not None:
            feet_samples.append(feet)
        self._feet_at.append(len(feet_samples) - 1)

    def _sense(self, i: int, m: Measured) -> tuple[float, float]:
        """The ZMP [m] the controller measures (`ZMPSensor`: delay, filter, noise on the
        contact ZMP); the replay's sample every ``replay.every`` ticks."""
        px, py = self.sensor.update_xy(m.zx, m.zy)
        if i % self.replay.every == 0:
            self.replay.sample(i, (m.in_left, m.in_right))
        return px, py

    # ---- control ----------------------------------------------------------------------------
    def _control(self, i: int, t: float, m: Measured) -> None:
        """The MPC's step at t [s] on every solve period's tick, from the measured CP [m] and
        the ZMP held [m]: its first ZMP is held next, unless the plan failed or is not finite
        (then the previous one); the plan into the solve log; an adapted walk to the swing."""
        if i % self.per_solve != 0:
            return
        ctrl = self.ctrl
        plan = ctrl.step(t, np.array((m.xix, m.xiy)), np.array(self._p_held))
        p0x, p0y = plan.p.tolist()
        if plan.status != Status.FAILED and math.isfinite(p0x) and math.isfinite(p0y):
            self._p_held = (p0x, p0y)
        self.log.add(plan)
        if self.adaptive:
            self.swing.follow(ctrl.walk)

    def _com_target(self, m: Measured, px: float, py: float, ph) -> tuple[float, float]:
        """The COM target [m] of the next tick (`make_com_reference`) from the measured ZMP
        (px, py) [m], the held one and the COM [m] the controller's model sees (without a
        payload: DART's). With ``zmp_momentum = "clip"``, in single support (phase ph), the held
        ZMP less the part of it plus the momentum shift d that lies beyond the stance sole
        (`momentum`)."""
        cx, cy = m.cx, m.cy
        if self._payload:
            cx, cy = self.world.model_com(m.c)
        pdx, pdy = self._p_held
        if self.momentum is not None and ph.kind == "ss":
            dx, dy = self.momentum.shift
            f = ph.feet[0]
            ox, oy = sole_excess(pdx + dx, pdy + dy, f.x, f.y, f.yaw, *self._sole_half)
            if ox or oy:
                pdx, pdy = pdx - ox, pdy - oy
                self.clip_ticks += 1
        return self.com_ref.update_xy(px, py, pdx, pdy, float(cx), float(cy))

    def _ik(self, i: int, t_next: float, xcx: float, xcy: float, ph) -> np.ndarray:
        """The joint positions of tick i + 1 (t_next [s]): ``ik_iters`` IK iterations from
        the joint reference towards the COM target [m] at the robot's COM height and the
        swing's sole targets; its error [m] after the first ticks into ``ik_err_max``."""
        q_new, err = self.S.ik.solve(self._q_ref, np.array((xcx, xcy, self.S.spec.com_height)),
                                     *self.swing.targets(t_next, ph), iters=self.ik_iters,
                                     final_check=False)
        if i > self.ik_settle and err > self.ik_err_max:
            self.ik_err_max = err
        if self.momentum is not None:
            self.momentum.update(self._q_ref, q_new)
        return q_new

    def _record_control(self, px: float, py: float, xcx: float, xcy: float) -> None:
        """The tick's control row: measured ZMP, held ZMP, COM target [m]."""
        pdx, pdy = self._p_held
        self._control_rows.append((px, py, pdx, pdy, xcx, xcy))

    # ---- actuate, integrate ----------------------------------------------------------------
    def _actuate(self, q_new: np.ndarray, pos: np.ndarray) -> None:
        """The servo commands towards q_new, with its rate from the joint reference over dt
        (DART's positions as measured this tick); q_new is the next reference."""
        self.world.command_step(q_new, self._q_ref, self.world.dt, pos)
        self._q_ref = q_new

    def _integrate(self, i: int) -> None:
        """One DART step of dt, under the push force [N] of tick i if any (into the replay)."""
        f = self.push_at.get(i)
        if f is not None:
            self.world.push(f)
            self.replay.push(i, f)
        self.world.step()


@contextlib.contextmanager
def single_threaded_blas():
    """numpy's BLAS on one thread while the loop runs (restored after): the IK's matrices are
    18 x 18, so threads only cost, and on one core a BLAS thread competes with the loop for it
    (measured: the IK's median time per tick after a DART step about halves). The same
    routines, single-threaded at these sizes either way: the same numbers."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:         # the dependency is declared; without it the default threads
        yield
        return
    with threadpool_limits(limits=1, user_api="blas"):
        yield


def run_fullbody(design: Design, scenario: Scenario | None = None,
                 workdir: pathlib.Path | None = None,
                 controller: Callable[[Design, Walk], Controller] | None = None) -> RunResult:
    """Walk the design's walk with the full-body robot in DART.

    Args:
        design: the design (``robot.model`` names the robot model file, default "talos"; its foot
            size, COM height, lateral distance and mass replace the design's: a study resolves
            a design that names its robot once, at load time, so the preparation's
            `design_for_robot` changes nothing then; ``changed_by_robot`` in `SETTINGS_FILE`
            says what it changed).
        scenario: pushes and ``extra`` options (see `OPTIONS`).
        workdir: if given, `SETTINGS_FILE` is written there: the resolved robot
            model (file, URDF, feet, COM height, actuation) and controller options used (the
            trace is returned; the pipeline stores it).
        controller: factory ``(design the MPC believes, walk) -> Controller`` (default
            `make_controller`: `MPCController`, or the adapting controller when ``mpc.adapt``
            is not "none"; e.g. one on a compiled C step). An adapting controller's executed
            walk (``ctrl.walk``) drives the swing feet, the support bookkeeping and the walk
            metrics; its ``metrics`` and ``trace`` are added to the run's.

    Returns:
        `RunResult(metrics, trace)`.
    """
    t_wall0 = time.perf_counter()
    loop = _set_up(design, scenario or Scenario(), workdir, controller)
    t_loop0 = time.perf_counter()
    with single_threaded_blas():
        n = loop.run()
    t_loop1 = time.perf_counter()
    loop.zmp_margins()
    tr, m = _trace_and_metrics(loop, n)
    m.update(_run_metrics(loop, m["sim_time_s"], (t_wall0, t_loop0, t_loop1,
                                                  time.perf_counter())))
    if loop.adaptive:
        m.update(loop.ctrl.metrics(m["sim_time_s"]))
        m["swing_retargets"] = loop.swing.n_retargets
        tr.update(loop.ctrl.trace())
    return RunResult(m, tr)


def _set_up(design: Design, scenario: Scenario, workdir: pathlib.Path | None,
            controller: Callable[[Design, Walk], Controller] | None) -> _Loop:
    """The run's options, world, preparation and controller (the settings into workdir),
    the robot standing in its initial configuration on the ground, and the loop of
    ``duration`` (the scenario's, else the design's) [s]."""
    opts = resolve_options(design, scenario, load_robot_spec(robot_model_path(design)))
    world = make_world(design, opts)
    S = prepare(design, opts, probe=world)
    ctrl = (controller or make_controller)(S.design_mpc, S.walk)
    if workdir is not None:
        _write_settings(pathlib.Path(workdir), S, opts, world)
    world.set_configuration(S.q0)
    world.place_on_ground()
    n_ticks = round(float(opts["duration"] or S.design.duration) / world.dt)
    return _Loop(S, world, ctrl, opts, scenario, n_ticks)


def _trace_and_metrics(loop: _Loop, n: int) -> tuple[dict, dict]:
    """The trace of the n ticks recorded and the walk metrics (`fullbody_metrics`) of the
    walk as executed."""
    S, world, ctrl = loop.S, loop.world, loop.ctrl
    walk = ctrl.walk if loop.adaptive else S.walk       # the walk as executed
    tr = {**loop.rec.trace(n, ctrl.reference, walk, loop.log), **loop.replay.trace(walk)}
    m = fullbody_metrics(tr, walk, loop.log, float(S.design_mpc.mpc.solve_period), world.dt,
                         loop.fall, S.design.duration, float(np.linalg.norm(world.com()[1][:2])),
                         design=S.design_mpc)
    return tr, m


def _run_metrics(loop: _Loop, sim_t: float, clock: tuple) -> dict:
    """The loop's own metrics: ZMP margin [mm], foot slip [mm], IK error [mm], and the time
    split [s] and real-time factors from the perf_counter times (start, loop start, loop
    end, end) of the run and of sim_t [s] simulated."""
    t_wall0, t_loop0, t_loop1, t_end = clock
    wall, loop_wall = t_end - t_wall0, t_end - t_loop0
    support = loop.support
    return {
        "zmp_margin_min_mm": support.margin_min * 1e3
        if math.isfinite(support.margin_min) else float("nan"),
        "foot_slip_max_mm": support.slip_max * 1e3,
        "ik_err_max_mm": loop.ik_err_max * 1e3,
        "zmp_momentum_clip_s": loop.clip_ticks * loop.world.dt,
        "wall_s": wall,
        "rtf": sim_t / loop_wall if loop_wall > 0 else float("nan"),
        "rtf_with_setup": sim_t / wall if wall > 0 else float("nan"),
        "time_setup_s": t_loop0 - t_wall0,
        **{f"time_{k}_s": v for k, v in loop.times.items()},
        "time_metrics_s": t_end - t_loop1,
        "time_rest_s": (t_loop1 - t_loop0) - sum(loop.times.values()),
        "robot": loop.S.spec.name,
        "z_com": loop.S.spec.com_height,
        "mass_kg": float(loop.world.skel.getMass()),
    }


def _write_settings(workdir: pathlib.Path, S: Setup, opts: dict, world: DartWorld) -> None:
    """The resolved robot model and controller options of a run, as JSON (small, cheap)."""
    keep = ("source", "name", "urdf", "srdf", "posture_name", "left_sole", "right_sole",
            "foot_length", "foot_width", "zmp_margin", "torso_frame", "ik_joints", "com_height",
            "lateral", "swing_clearance", "max_stride", "servo_gain", "friction",
            "self_collision", "ankle_joints", "hold_stiffness", "hold_damping")
    out = {"robot": {k: getattr(S.spec, k) for k in keep},
           "mass_kg": float(world.skel.getMass()), "sole_z": S.sole_z,
           "mpc_model": {k: S.design_mpc.values[k] for k in
                         ("model.z_com", "model.mass", "model.foot_length", "model.foot_width",
                          "walk.lateral")},
           "options": opts,
           # what the preparation changed in the design it was given: {} when the study
           # resolved it against its robot (workbench.sim.robot_design)
           "changed_by_robot": {k: list(v) for k, v in (S.changed or {}).items()}}
    workdir.mkdir(parents=True, exist_ok=True)
    (workdir / SETTINGS_FILE).write_text(json.dumps(out, indent=1, default=str))
