"""Set-up of a full-body run: the robot model, the design for the robot, the initial
configuration on the ground, and the check that the legs reach every step of the walk."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from workbench.config import Design
from workbench.errors import SpecError
from workbench.model.walk import Footprint, Walk
from workbench.sim.dart_world import DartWorld
from workbench.sim.ik import KinematicModel, WholeBodyIK, foot_pose, yaw_rotation
from workbench.sim.robot import RobotSpec, load_robot_spec
from workbench.sim.robot_design import DEFAULT_ROBOT, changed_by_robot, design_for_robot

from .options import default_options

__all__ = ["DEFAULT_ROBOT", "Setup", "design_for_robot", "load_robot", "prepare",
           "robot_model_path"]
#: a posture's soles count as flat up to this tilt [deg] and as level up to this height gap [m]
POSTURE_TILT_DEG, POSTURE_DZ = 1.0, 2e-3
#: margin [rad] to the joint limits of the initial configuration
LIMIT_MARGIN = 1e-3
#: largest IK error [m, rad] of the initial configuration and of the extreme poses of a step
IK_TOL_STANDING, IK_TOL_REACH = 1e-6, 1e-4
#: mid-swing pose of the reachability check: the COM this far from mid double support towards
#: the stance foot
REACH_COM_SHIFT = 0.7


@dataclass
class Setup:
    """What a run starts from."""

    spec: RobotSpec
    km: KinematicModel
    ik: WholeBodyIK
    design: Design          # design with the robot's foot, COM height, lateral distance, mass
    design_mpc: Design      # what the MPC believes (COM height mismatch)
    walk: Walk
    q0: np.ndarray          # initial configuration (pinocchio), soles on the ground
    sole_z: float           # sole frame height when the sole box touches the ground [m]
    #: key -> (design's value, robot's) of what the preparation changed: nothing for a design
    #: resolved against its robot by the study (`workbench.sim.robot_design`); a design without
    #: ``robot.model`` gets the default robot's numbers here
    changed: dict = None


def robot_model_path(design: Design) -> str:
    """The design's ``robot.model`` (a model name or a path), default `DEFAULT_ROBOT`."""
    return design.robot.get("model") or DEFAULT_ROBOT


def load_robot(design: Design) -> tuple[RobotSpec, KinematicModel]:
    """(RobotSpec, KinematicModel) of the design's robot model file."""
    spec = load_robot_spec(robot_model_path(design))
    return spec, KinematicModel(spec)


def prepare(design: Design, opts: dict | None = None, probe: DartWorld | None = None) -> Setup:
    """Load the robot model, check it against the walk, compute the initial configuration.

    Args:
        design: the design.
        opts: the run's options (`resolve_options`; default: all at their defaults).
        probe: a `DartWorld` of the robot to measure the sole shapes with (built if None).
    Raises:
        SpecError: a posture with a sole off the ground, a stride above the model's
            ``walk.max_stride``, or a COM height / stride the legs do not reach.
    """
    opts = opts or default_options()
    if probe is None:
        probe = DartWorld(*load_robot(design))
    spec, km = probe.spec, probe.km
    ik = WholeBodyIK(km)
    d = design_for_robot(design, spec, km.mass)
    d_mpc = d if opts["mismatch_z_com"] == 1.0 else d.with_updates(
        **{"model.z_com": spec.com_height * opts["mismatch_z_com"]})
    walk = d.make_walk()
    _check_posture(spec, km, design)
    q, sole_z = _initial_configuration(spec, km, ik, probe, walk)
    _check_reachable(spec, ik, walk, q, sole_z, design)
    return Setup(spec, km, ik, d, d_mpc, walk, q, sole_z, changed_by_robot(design, d))


def _check_posture(spec: RobotSpec, km: KinematicModel, design: Design) -> None:
    """The model file's posture has both soles flat at the same height; the stride is within
    the model's ``walk.max_stride``."""
    src = spec.source
    L, R, _, _ = km.fk(km.q_posture)
    for side, M in (("left", L), ("right", R)):
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, M.rotation[2, 2]))))
        if tilt > POSTURE_TILT_DEG:
            raise SpecError(src, "posture", f"a posture with the {side} sole flat on the ground "
                            f"(tilt <= {POSTURE_TILT_DEG:g} deg)", f"{tilt:.2f} deg")
    dz = abs(L.translation[2] - R.translation[2])
    if dz > POSTURE_DZ:
        raise SpecError(src, "posture", "a posture with both soles on the ground (height "
                        f"difference <= {POSTURE_DZ * 1e3:g} mm)", f"{dz * 1e3:.1f} mm")
    if spec.max_stride is not None and design.values["walk.stride"] > spec.max_stride:
        raise SpecError(src, "walk.max_stride", f"a walk with stride <= {spec.max_stride} m",
                        design.values["walk.stride"])


def _initial_configuration(spec: RobotSpec, km: KinematicModel, ik: WholeBodyIK,
                           probe: DartWorld, walk: Walk) -> tuple[np.ndarray, float]:
    """(q0, sole_z): the COM at the model's height above the middle of the first two
    footprints, the soles flat on them; sole_z is the sole frame height [m] at which the sole
    collision boxes touch z = 0 (measured on the probe's shapes)."""
    L, R, _, _ = km.fk(km.q_posture)
    probe.set_configuration(km.q_posture)
    sole_z = float(L.translation[2] - probe.sole_lowest_z())
    f0, f1 = walk.footprints[0], walk.footprints[1]
    feet0 = {f0.side: f0, f1.side: f1}
    q = km.q_posture.copy()
    q[2] += -min(L.translation[2], R.translation[2]) + sole_z
    com0 = np.r_[0.5 * (f0.center + f1.center), spec.com_height]
    yaw0 = 0.5 * (f0.yaw + f1.yaw)
    left, right = feet0["left"], feet0["right"]
    for _ in range(2):
        q, err = ik.solve(q, com0, foot_pose(left.x, left.y, left.yaw, sole_z),
                          foot_pose(right.x, right.y, right.yaw, sole_z), yaw_rotation(yaw0),
                          iters=50)
        probe.set_configuration(q)
        low = probe.sole_lowest_z()
        sole_z -= low
        q[2] -= low
    lim = ik.within_limits(q, margin=LIMIT_MARGIN)
    if err > IK_TOL_STANDING or lim:
        raise SpecError(spec.source, "walk.com_height", "a COM height the legs reach standing "
                        "on the initial feet", f"{spec.com_height} m (IK error {err:.2g}, joints "
                        f"at limits {lim[:3]}{' ...' if len(lim) > 3 else ''})")
    return q, sole_z


def _extreme_poses(spec: RobotSpec, walk: Walk, sole_z: float):
    """(step, kind, COM xy, {side: (Footprint, sole height)}) of every step: double support
    with the COM between the feet ("ds"), mid-swing with the COM towards the stance foot and
    the swing foot halfway at clearance height ("ss")."""
    fp = walk.footprints
    for k in range(1, walk.n_steps + 1):
        prev, st, nxt = fp[k - 1], fp[k], fp[k + 1]
        mid = 0.5 * (prev.center + st.center)
        yield k, "ds", mid, {prev.side: (prev, sole_z), st.side: (st, sole_z)}
        sw = 0.5 * (prev.center + nxt.center)
        swf = Footprint(float(sw[0]), float(sw[1]), 0.5 * (prev.yaw + nxt.yaw), prev.side)
        yield (k, "ss", st.center * REACH_COM_SHIFT + mid * (1.0 - REACH_COM_SHIFT),
               {st.side: (st, sole_z), prev.side: (swf, sole_z + spec.swing_clearance)})


def _check_reachable(spec: RobotSpec, ik: WholeBodyIK, walk: Walk, q0: np.ndarray,
                     sole_z: float, design: Design) -> None:
    """IK at the extreme poses of every step (`_extreme_poses`) within the joint limits."""
    q = q0.copy()
    for k, kind, com_xy, feet in _extreme_poses(spec, walk, sole_z):
        (lf, lz), (rf, rz) = feet["left"], feet["right"]
        q, err = ik.solve(q, np.r_[com_xy, spec.com_height], foot_pose(lf.x, lf.y, lf.yaw, lz),
                          foot_pose(rf.x, rf.y, rf.yaw, rz), yaw_rotation(0.5 * (lf.yaw + rf.yaw)),
                          iters=60)
        lim = ik.within_limits(q, margin=0.0)
        if err > IK_TOL_REACH or lim:
            raise SpecError(spec.source, "walk.com_height",
                            f"a COM height and stride the legs reach (step {k}, {kind}: "
                            f"stride {design.values['walk.stride']} m)",
                            f"{spec.com_height} m: IK error {err:.3g}"
                            + (f", joints at limits {lim[:3]}" if lim else ""))
