"""The closed loop of a full-body run: measure, MPC, COM reference, IK, physics, every tick."""

from __future__ import annotations

import json
import math
import pathlib
import time
from collections.abc import Callable

import numpy as np

from workbench.config import Design, Scenario
from workbench.model.dynamics import cp_of
from workbench.model.walk import Walk
from workbench.mpc import MPCController, Status
from workbench.mpc.controller import Controller
from workbench.sim.common import RunResult, SolveLog, push_ticks
from workbench.sim.dart_world import DartWorld

from .com_reference import make_com_reference
from .metrics import Recorder, fullbody_metrics
from .monitor import FallMonitor, SupportMetrics
from .options import resolve_options
from .preparation import Setup, load_robot, prepare
from .sensor import ZMPSensor
from .swing import SwingPlanner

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


class _Loop:
    """The parts of one run and the loop that ticks them."""

    def __init__(self, S: Setup, world: DartWorld, ctrl: Controller, opts: dict,
                 scenario: Scenario, n_ticks: int):
        self.S, self.world, self.ctrl, self.n_ticks = S, world, ctrl, n_ticks
        dt, dmpc = world.dt, S.design_mpc
        self.omega = dmpc.omega                                 # the controller's omega
        self.per_solve = max(1, round(float(dmpc.mpc.solve_period) / dt))
        self.ik_iters, self.ik_settle = int(opts["ik_iters"]), round(IK_SETTLE / dt)
        mass = world.skel.getMass()                             # DART's (with the payload)
        self.push_force = push_ticks(scenario.pushes, dt, n_ticks + 1,
                                     dv_as_force=(mass, float(opts["push_duration"]))).force
        self.c0 = c0 = world.com()[0][:2].copy()
        self.sensor = ZMPSensor.from_options(opts, c0, dt)
        # the controller's mass: the payload is unknown to it
        self.com_ref = make_com_reference(opts, c0, dt, self.omega, S.km.mass)
        self.swing = SwingPlanner(S.walk, S.spec.swing_clearance, S.sole_z)
        self.falls = FallMonitor(opts, S.spec.com_height, mass * float(S.design.model.g), dt)
        self.support = SupportMetrics(dt)
        self.log, self.rec = SolveLog(), Recorder(n_ticks, dt)
        self.fall: tuple | None = None
        self.ik_err_max = 0.0
        self.times = {"physics": 0.0, "ik": 0.0, "mpc": 0.0}

    def run(self) -> int:
        """Tick until the end or a fall; returns the number of ticks recorded."""
        world, S, rec, times, dt = self.world, self.S, self.rec, self.times, self.world.dt
        q_ref, p_d = S.q0.copy(), self.c0.copy()
        z_com, pin_idx = S.spec.com_height, world.pin_q_idx
        i = 0
        for i in range(self.n_ticks + 1):
            t = i * dt
            # ---- measure ----
            c, cv = world.com()
            zmp, _, per = world.contact_state()
            xi = cp_of(c[:2], cv[:2], self.omega)
            rec.record(i, x=c, xi=xi, p_meas=zmp, fz=(per["left"], per["right"]))
            ph_i, ph = self.swing.phase(t)
            reason = self.falls.check(world, c, cv, per, ph)
            if reason:
                self.fall = (t, reason)
                return max(i, 1)
            feet = self.support.feet(world, ph_i, ph)
            rec.record(i, feet=(feet["left"][[0, 1, 3]], feet["right"][[0, 1, 3]]),
                       zmp_margin=self.support.margin(world, zmp, per))
            p = self.sensor.update(zmp)
            # ---- MPC ----
            if i % self.per_solve == 0:
                tm = time.perf_counter()
                plan = self.ctrl.step(t, xi, p_d)
                times["mpc"] += time.perf_counter() - tm
                if plan.status != Status.FAILED and np.all(np.isfinite(plan.p)):
                    p_d = np.asarray(plan.p, float)
                self.log.add(plan)
            # ---- COM reference and IK towards the next tick's targets ----
            tk = time.perf_counter()
            xc = self.com_ref.update(p, p_d, world.model_com(c))
            q_new, err = S.ik.solve(q_ref, np.array([xc[0], xc[1], z_com]),
                                    *self.swing.targets(t + dt, ph), iters=self.ik_iters,
                                    final_check=False)
            if i > self.ik_settle:
                self.ik_err_max = max(self.ik_err_max, err)
            v_ref = (q_new[pin_idx] - q_ref[pin_idx]) / dt
            q_ref = q_new
            times["ik"] += time.perf_counter() - tk
            rec.record(i, p_sensor=p, p=p_d, x_ref=xc)
            # ---- physics ----
            tp = time.perf_counter()
            world.command(q_ref, v_ref)
            f = self.push_force[i]
            if f.any():
                world.push([f[0], f[1], 0.0])
            world.step()
            times["physics"] += time.perf_counter() - tp
        return i + 1


def run_fullbody(design: Design, scenario: Scenario | None = None,
                 workdir: pathlib.Path | None = None,
                 controller: Callable[[Design, Walk], Controller] | None = None) -> RunResult:
    """Walk the design's walk with the full-body robot in DART.

    Args:
        design: the design (``robot.model`` names the robot model file, default "talos"; its foot
            size, COM height, lateral distance and mass replace the design's).
        scenario: pushes and ``extra`` options (see `OPTIONS`).
        workdir: if given, `SETTINGS_FILE` is written there: the resolved robot
            model (file, URDF, feet, COM height, actuation) and controller options used (the
            trace is returned; the pipeline stores it).
        controller: factory ``(design the MPC believes, walk) -> Controller`` (default
            `MPCController`; e.g. one on a compiled C step).

    Returns:
        `RunResult(metrics, trace)`.
    """
    t_wall0 = time.perf_counter()
    scenario = scenario or Scenario()
    opts = resolve_options(design, scenario)
    world = make_world(design, opts)
    S = prepare(design, opts, probe=world)
    ctrl = (controller or MPCController)(S.design_mpc, S.walk)
    if workdir is not None:
        _write_settings(pathlib.Path(workdir), S, opts, world)
    world.set_configuration(S.q0)
    world.place_on_ground()
    n_ticks = round(float(opts["duration"] or S.design.duration) / world.dt)
    loop = _Loop(S, world, ctrl, opts, scenario, n_ticks)
    t_loop0 = time.perf_counter()
    n = loop.run()
    t_end = time.perf_counter()
    tr = loop.rec.trace(n, ctrl.reference, S.walk, loop.log)
    m = fullbody_metrics(tr, S.walk, loop.log, float(S.design_mpc.mpc.solve_period), world.dt,
                         loop.fall, S.design.duration, float(np.linalg.norm(world.com()[1][:2])))
    sim_t, wall, loop_wall = m["sim_time_s"], t_end - t_wall0, t_end - t_loop0
    m.update({
        "zmp_margin_min_mm": loop.support.margin_min * 1e3
        if math.isfinite(loop.support.margin_min) else float("nan"),
        "foot_slip_max_mm": loop.support.slip_max * 1e3,
        "ik_err_max_mm": loop.ik_err_max * 1e3,
        "wall_s": wall,
        "rtf": sim_t / loop_wall if loop_wall > 0 else float("nan"),
        "rtf_with_setup": sim_t / wall if wall > 0 else float("nan"),
        "time_setup_s": t_loop0 - t_wall0,
        **{f"time_{k}_s": v for k, v in loop.times.items()},
        "robot": S.spec.name,
        "z_com": S.spec.com_height,
        "mass_kg": float(world.skel.getMass()),
    })
    return RunResult(m, tr)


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
           "options": opts}
    workdir.mkdir(parents=True, exist_ok=True)
    (workdir / SETTINGS_FILE).write_text(json.dumps(out, indent=1, default=str))
