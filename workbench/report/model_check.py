"""`workbench model check FILE`: can this robot model walk? A few lines, one per fact or problem.

What it measures, each by the code the full-body stage runs (no copy of its rules):

* mass (pinocchio, the sum of the URDF's inertias) and leg length (hip to sole at q = 0: the
  distance from the left leg's top IK joint to the left sole frame);
* the reachable COM height range: standing on the initial feet (``walk.lateral`` apart), the
  heights at which the whole-body IK reaches the pose within the joint limits (the preparation's
  `_initial_configuration`), on a 1 cm grid;
* the largest stride at ``walk.com_height`` the legs reach at every step of a four-step walk
  (the preparation's `_check_reachable`), on a 2.5 cm grid up to ``walk.max_stride``;
* in DART: stands 2 s holding the initial configuration (servos at q0; the COM may drop at
  most `STAND_DROP` and both soles must carry the weight), then design D walks four steps
  (at `check_stride`) without falling.

Every problem is one line ``<model file>: <key>: ...``; `check_model` returns (facts, problems).
"""

from __future__ import annotations

import dataclasses
import logging
import math

import numpy as np

from workbench.errors import SpecError

log = logging.getLogger(__name__)

#: COM drop [m] allowed standing 2 s
STAND_DROP, STAND_S = 0.02, 2.0
#: the grids of the COM height [m] and stride [m] searches
Z_STEP, STRIDE_STEP, STRIDE_MAX = 0.01, 0.025, 0.3
#: the walk of the check: design D (Tables 2 and 3), four steps
CHECK_DESIGN = {"name": "D", "mpc.schedule": "table2_3", "mpc.terminal": "none",
                "mpc.solve_period": 0.002, "walk.n_steps": 4}


def _design(model: str, stride: float, n_steps: int = 4):
    from workbench.config import Design

    return Design.from_dict({**CHECK_DESIGN, "walk.n_steps": n_steps, "walk.stride": stride,
                             "robot.model": model}, source=model)


def leg_length(km) -> float:
    """Distance [m] at q = 0 from the highest IK joint of the left sole's chain to the sole."""
    import pinocchio as pin

    m = km.model
    d = m.createData()
    q = pin.neutral(m)
    pin.framesForwardKinematics(m, d, q)
    fid = m.getFrameId(km.sole_frames["left"])
    chain, j = [], m.frames[fid].parentJoint
    while j > 1:
        chain.append(m.names[j])
        j = m.parents[j]
    top = [n for n in chain if n in km.spec.ik_joints]
    if not top:
        return float("nan")
    return float(np.linalg.norm(d.oMi[m.getJointId(top[-1])].translation
                                - d.oMf[fid].translation))


def com_range(world, design) -> tuple[float, float] | None:
    """(lowest, highest) standing COM height [m] the IK reaches, or None."""
    from workbench.sim.fullbody.preparation import _initial_configuration
    from workbench.sim.ik import WholeBodyIK
    from workbench.sim.robot_design import design_for_robot

    spec, km = world.spec, world.km
    ik = WholeBodyIK(km)
    walk = design_for_robot(design, spec, km.mass).make_walk()      # the robot's stance
    leg = leg_length(km)
    ok = []
    for z in np.arange(0.3 * leg, 1.3 * leg, Z_STEP):
        world.spec = dataclasses.replace(spec, com_height=float(z))
        try:
            _initial_configuration(world.spec, km, ik, world, walk)
            ok.append(float(z))
        except SpecError as err:  # this height is out of the IK's reach: not in the range
            log.debug("COM height %.3f m: no standing configuration (%s)", z,
                      " ".join(str(err).split()))
    world.spec = spec
    return (min(ok), max(ok)) if ok else None


def largest_stride(world, model: str) -> float:
    """The largest stride [m] (grid `STRIDE_STEP`) whose four-step walk the legs reach at the
    model's COM height (0 if none)."""
    from workbench.sim.fullbody.preparation import _check_reachable, _initial_configuration
    from workbench.sim.ik import WholeBodyIK
    from workbench.sim.robot_design import design_for_robot

    spec, km = world.spec, world.km
    ik = WholeBodyIK(km)
    best, top = 0.0, spec.max_stride or STRIDE_MAX
    for s in np.arange(STRIDE_STEP, top + 1e-9, STRIDE_STEP):
        d = design_for_robot(_design(model, float(s)), spec, km.mass)
        walk = d.make_walk()
        try:
            q, sole_z = _initial_configuration(spec, km, ik, world, walk)
            _check_reachable(spec, ik, walk, q, sole_z, d)
        except SpecError:
            break
        best = float(s)
    return best


def check_stride(largest: float, foot_length: float) -> float:
    """The stride [m] of the check's DART walk: a modest one, min(0.2, 80 % of the largest the
    legs reach, 75 % of the sole's length), down to the `STRIDE_STEP` grid."""
    s = min(0.2, 0.8 * largest, 0.75 * foot_length)
    return max(STRIDE_STEP, math.floor(s / STRIDE_STEP + 1e-9) * STRIDE_STEP)


def stands(model: str, stride: float) -> tuple[float, float]:
    """Hold the initial configuration 2 s in DART: (COM drop [m], smallest share of the weight
    on the lighter sole at the end)."""
    from workbench.sim.fullbody import default_options, make_world, prepare

    design = _design(model, stride)
    world = make_world(design, default_options())
    S = prepare(design, probe=world)
    world.set_configuration(S.q0)
    world.place_on_ground()
    z0 = world.com()[0][2]
    dq = np.zeros(S.km.model.nv)
    for _ in range(round(STAND_S / world.dt)):
        world.command(S.q0, dq)
        world.step()
    _, fz, per = world.contact_state()
    share = min(per.values()) / fz if fz > 0 else 0.0
    return float(z0 - world.com()[0][2]), float(share)


def check_model(path: str, dart: bool = True) -> tuple[list[str], list[str]]:
    """(facts, problems) of a model file; `dart`: also stand and walk in DART."""
    from workbench.sim.dart_world import DartWorld
    from workbench.sim.fullbody import run_fullbody
    from workbench.sim.fullbody.preparation import prepare
    from workbench.sim.ik import KinematicModel
    from workbench.sim.robot import load_robot_spec, resolve_model_path

    src = str(resolve_model_path(path))
    try:
        spec = load_robot_spec(path)
        km = KinematicModel(spec)
        world = DartWorld(spec, km)
    except SpecError as e:
        return [], [" ".join(str(e).split())]
    facts, problems = [f"robot {spec.name}: mass {km.mass:.1f} kg, leg length "
                       f"{leg_length(km):.3f} m"], []
    stride0 = min(0.1, spec.max_stride or 0.1)
    rng = com_range(world, _design(src, stride0))
    if rng is None:
        problems.append(f"{src}: walk.com_height: expected a COM height the legs reach standing, "
                        "got none in the searched range")
        return facts, problems
    facts.append(f"COM height reachable standing: {rng[0]:.2f} - {rng[1]:.2f} m "
                 f"(walk.com_height {spec.com_height:.3f} m)")
    if not rng[0] - 1e-9 <= spec.com_height <= rng[1] + 1e-9:
        problems.append(f"{src}: walk.com_height: expected a height in the reachable range "
                        f"{rng[0]:.2f} - {rng[1]:.2f} m, got {spec.com_height} m")
        return facts, problems
    big = largest_stride(world, src)
    facts.append(f"largest stride at walk.com_height (4 steps, IK): {big:.3f} m"
                 + (f" (walk.max_stride {spec.max_stride} m)" if spec.max_stride else ""))
    if big <= 0:
        problems.append(f"{src}: walk.com_height: expected a height at which the legs reach a "
                        f"stride of {STRIDE_STEP} m, got {spec.com_height} m")
        return facts, problems
    if not dart:
        return facts, problems
    stride = check_stride(big, spec.foot_length)
    try:
        prepare(_design(src, stride), probe=world)
    except SpecError as e:
        problems.append(" ".join(str(e).split()))
        return facts, problems
    drop, share = stands(src, stride)
    facts.append(f"stands {STAND_S:g} s in DART: COM drop {drop * 1e3:.1f} mm, lighter sole "
                 f"{share * 100:.0f} % of the weight")
    if drop > STAND_DROP or share < 0.2:
        problems.append(f"{src}: posture: expected the robot to stand {STAND_S:g} s in DART "
                        f"(COM drop <= {STAND_DROP * 1e3:g} mm, both soles loaded), got a drop "
                        f"of {drop * 1e3:.1f} mm, {share * 100:.0f} % on the lighter sole")
        return facts, problems
    m = run_fullbody(_design(src, stride)).metrics
    facts.append(f"walks 4 steps of design D in DART (stride {stride:.3f} m): "
                 + (f"fell ({m['fall_reason']} at {m['sim_time_s']:.2f} s)" if m["fell"] else
                    f"ok, CP error rms {m['cp_err_rms_mm']:.1f} mm, RTF {m['rtf']:.2f}"))
    if m["fell"]:
        problems.append(f"{src}: walk: expected design D to walk 4 steps (stride {stride:.3f} m) "
                        f"in DART, got a fall ({m['fall_reason']} at {m['sim_time_s']:.2f} s)")
    return facts, problems


def check_command(path: str, dart: bool = True) -> int:
    """``workbench model check``: prints the facts, then the problems (one line each, stderr);
    0 if there are none, else 2."""
    import sys

    facts, problems = check_model(path, dart)
    for f in facts:
        print(f)
    for p in problems:
        print("error: " + p, file=sys.stderr)
    if not problems:
        print(f"{path}: ok")
    return 2 if problems else 0
