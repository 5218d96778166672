"""`workbench model new URDF`: a robot model file to start from, every guess commented.

The guesses, in order (each from the URDF's own kinematics and geometry):

* packages: a URDF inside example-robot-data's share directory is named by ``package://`` and
  the distribution; otherwise by its path, and each ``package://NAME`` of its meshes by the
  nearest ancestor directory called NAME;
* feet: per side (a name with ``left``/``l_``/``L`` + capital, or ``right``/...), the body with
  the lowest geometry at q = 0; the sole frame: a frame of that body named ``*sole*`` if there
  is one, else the body itself; the sole rectangle: 90 % of the foot geometry's extent in the
  sole frame, centred on it (``feet.sole = "rectangle"``, the offset to its centre);
* leg chains (``ik.joints``): the 1-dof joints from the root to each foot; ankles: the last two;
* posture: an SRDF ``half_sitting`` beside the URDF (``../srdf/*.srdf``) with ``skip_absent``,
  else q = 0; which of the sole frame's axes are up, left and forward, from the world
  positions of the feet and the base (`_sole_turn`; ``feet.sole_rpy`` when they are not z, y,
  x: ISB frames); ``posture.base_rpy`` turns a base whose sole frames, so turned, are not
  level and forward;
  the torso: a link named ``torso``/``chest``/``trunk`` (else the root), kept at its posture
  attitude if that is not level;
* COM height: the reachable standing range by IK (`workbench.report.model_check.com_range`),
  then the height of that range at which the legs reach the largest stride
  (`largest_stride`), which becomes ``walk.max_stride``.

It never overwrites a file unless asked (``--force``).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import pathlib
import re
import sys
import xml.etree.ElementTree as ET

import numpy as np

from workbench.errors import SpecError

log = logging.getLogger(__name__)


def _side(name: str) -> str | None:
    if re.match(r"^L[A-Z]", name) or re.search(r"(^|_)(left|l)(_|$)|left", name, re.I):
        return "left"
    if re.match(r"^R[A-Z]", name) or re.search(r"(^|_)(right|r)(_|$)|right", name, re.I):
        return "right"
    return None


def _packages(urdf: pathlib.Path) -> tuple[str, dict]:
    """(robot.urdf value, [packages] table) for a URDF."""
    from workbench.sim.robot import example_robot_data_share

    try:
        share = example_robot_data_share().resolve()
        rel = urdf.resolve().relative_to(share)
        return f"package://example-robot-data/{rel.as_posix()}", \
            {"example-robot-data": "dist:example-robot-data"}
    except (FileNotFoundError, ValueError) as err:  # not installed, or the URDF is not in it
        log.debug("%s is not a URDF of example-robot-data (%s): its packages are guessed from "
                  "its package:// URIs", urdf, err)
    pk = {}
    for name in sorted(set(re.findall(r"package://([^/]+)/", urdf.read_text()))):
        if name == "example-robot-data":
            pk[name] = "dist:example-robot-data"
            continue
        for anc in urdf.resolve().parents:
            if anc.name == name:
                pk[name] = str(anc)
                break
    return str(urdf.resolve()), pk


def _srdf_half_sitting(urdf: pathlib.Path) -> pathlib.Path | None:
    for p in sorted((urdf.resolve().parent.parent / "srdf").glob("*.srdf")):
        root = ET.parse(p).getroot()
        if any(g.get("name") == "half_sitting" for g in root.iter("group_state")):
            return p
    return None


def _toml_value(v) -> str:
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return f"{float(v):.6g}" if isinstance(v, float) else str(v)


def render(sections: list[tuple[str, list[tuple[str, object, str]]]], header: str) -> str:
    """The model file: sections of (key, value, comment) lines."""
    out = [header, ""]
    for name, rows in sections:
        out.append(f"[{name}]")
        for k, v, c in rows:
            line = f"{k} = {_toml_value(v)}"
            if c and len(line) >= 40:
                out.append(f"# {c}")
                out.append(line)
            else:
                out.append(f"{line:<40}# {c}" if c else line)
        out.append("")
    return "\n".join(out)


#: link names that say "foot"
FOOTISH = re.compile(r"foot|ankle|sole|toe", re.I)


def _feet(skel, km0) -> dict:
    """side -> (foot body, its lowest world z at q = 0): a link named like a foot
    (`FOOTISH`) with geometry if there is one, else the lowest geometry of the side."""
    from workbench.sim.dart_world import _geometry_bounds

    low = {}
    for i in range(skel.getNumBodyNodes()):
        bn = skel.getBodyNode(i)
        side = _side(bn.getName())
        if side is None:
            continue
        lo, hi = _geometry_bounds(bn)
        if lo is None:
            continue
        T = bn.getWorldTransform()
        c = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                      for z in (lo[2], hi[2])]) @ T.rotation().T + T.translation()
        z = float(c[:, 2].min())
        footish = FOOTISH.search(bn.getName()) is not None
        best = low.get(side)
        # a link named like a foot wins over any other (a human model's arms can hang lower
        # than its feet at q = 0), else the lowest geometry
        if best is None or (footish, -z) > (best[2], -best[1] + 1e-4):
            low[side] = (bn.getName(), z, footish)
    return {side: (name, z) for side, (name, z, _) in low.items()}


def _two_feet(skel, m, urdf: pathlib.Path) -> dict:
    """`_feet`, or a SpecError naming the left/right links found without geometry."""
    feet = _feet(skel, m)
    if set(feet) != {"left", "right"}:
        bare = [skel.getBodyNode(i).getName() for i in range(skel.getNumBodyNodes())
                if _side(skel.getBodyNode(i).getName()) is not None]
        raise SpecError(str(urdf), "feet", "two feet (links named left/right with geometry; "
                        "without any, write the model file by hand and declare each sole "
                        "rectangle on its foot link, models/README.md)",
                        f"feet with geometry {sorted(feet)}, left/right links without it: "
                        f"{', '.join(bare[:8])}{' ...' if len(bare) > 8 else ''}")
    return feet


def guess(urdf_path: str) -> tuple[dict, str]:
    """The guessed model (a dict of sections) and the robot's name."""
    import dartpy as dart
    import pinocchio as pin

    from workbench.sim.robot import _resolve_packages, srdf_group_state, urdf_joint_names

    urdf = pathlib.Path(urdf_path).resolve()  # (dartpy reads a relative path as a bad URI)
    if not urdf.exists():
        raise SpecError("<command line>", "URDF", "an existing URDF file", urdf_path)
    uri, pk = _packages(urdf)
    packages = _resolve_packages(pk, pathlib.Path.cwd(), str(urdf))
    loader = dart.utils.DartLoader()
    for n, d in packages.items():
        loader.addPackageDirectory(n, str(d))
    skel = loader.parseSkeleton(str(urdf))
    if skel is None:
        raise SpecError(str(urdf), "URDF", "a URDF dartpy can load", str(urdf))
    m = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    name = ET.parse(urdf).getroot().get("name") or urdf.stem
    srdf = _srdf_half_sitting(urdf)
    feet = _two_feet(skel, m, urdf)
    d, q, posture = m.createData(), pin.neutral(m), {}
    if srdf is not None:
        have = urdf_joint_names(urdf)
        posture = {j: v for j, v in srdf_group_state(srdf, "half_sitting", str(srdf), "").items()
                   if j in have and m.existJointName(j)}
        for j, v in posture.items():
            q[m.joints[m.getJointId(j)].idx_q] = v
    pin.framesForwardKinematics(m, d, q)
    sole, chains, ext = _sole_frames(m, skel, feet)
    offs = {}
    # the sole frames' axes that are forward, left and up (`_sole_turn`: from where the feet
    # and the base are, not from the frames' own axes), then the base turned so that the left
    # sole frame, so turned, is level and faces +x
    turn = _sole_turn(m, d, sole)
    for side in ("left", "right"):
        cs = ext[side] @ turn                                  # in the turned sole frame
        offs[side] = np.r_[0.5 * (cs.min(0)[:2] + cs.max(0)[:2]), cs.min(0)[2]]
        ext[side] = cs.max(0)[:2] - cs.min(0)[:2]
    Rl = d.oMf[m.getFrameId(sole["left"])].rotation @ turn
    Rr = d.oMf[m.getFrameId(sole["right"])].rotation @ turn
    base = pin.rpy.matrixToRpy(Rl.T)
    base_rpy = [0.0, 0.0, 0.0] if np.allclose(Rl, np.eye(3), atol=2e-3) else \
        [round(float(x), 4) for x in base]
    Rb = pin.rpy.rpyToMatrix(*base_rpy)
    pl = Rb @ d.oMf[m.getFrameId(sole["left"])].translation
    pr = Rb @ d.oMf[m.getFrameId(sole["right"])].translation
    length = round(0.9 * float(min(ext["left"][0], ext["right"][0])), 3)
    width = round(0.9 * float(min(ext["left"][1], ext["right"][1])), 3)
    off = offs["left"]
    lateral = round(float(abs((pl + Rb @ Rl @ off)[1] - (pr + Rb @ Rr @ offs["right"])[1])), 3)
    sole_rpy = [0.0, 0.0, 0.0] if np.allclose(turn, np.eye(3)) else \
        [round(float(x), 6) + 0.0 for x in pin.rpy.matrixToRpy(turn)]
    torso = next((f.name for f in m.frames if f.type == pin.FrameType.BODY
                  and re.fullmatch(r"(torso|chest|trunk)(_link)?", f.name, re.I)),
                 m.frames[m.getFrameId(m.names[1])].name if m.nframes > 1 else "base_link")
    if not m.existFrame(torso) or skel.getBodyNode(torso) is None:
        torso = skel.getRootBodyNode().getName()
    Rt = Rb @ d.oMf[m.getFrameId(torso)].rotation
    tilt = math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(Rt) - 1) / 2))))
    mass = float(sum(i.mass for i in m.inertias))
    model = _sections(name=name, uri=uri, srdf=srdf, pk=pk, base_rpy=base_rpy, sole=sole,
                      feet=feet, off=off, length=length, width=width, lateral=lateral, torso=torso,
                      tilt=tilt, chains=chains, mass=mass)
    if any(sole_rpy):
        model["feet"].insert(6, ("sole_rpy", sole_rpy, "guess: turns the sole frames so that "
                                 "z is up and x forward (a foot frame that is not: ISB)"))
    return model, name


def _sole_frames(m, skel, feet: dict) -> tuple[dict, dict, dict]:
    """Per side: the sole frame (a ``*sole*`` frame of the foot body, else the body), the leg
    chain (the 1-dof joints from the root to the foot) and the corners (8, 3) of the foot
    geometry's bounding box in the sole frame [m]."""
    from workbench.sim.dart_world import _geometry_bounds

    sole, chains, corners = {}, {}, {}
    for side, (body, _) in feet.items():
        bid = m.getFrameId(body)
        pj = m.frames[bid].parentJoint
        cands = [f.name for f in m.frames if f.parentJoint == pj and "sole" in f.name.lower()]
        sole[side] = cands[0] if cands else body
        j, chain = pj, []
        while j > 1:
            if m.joints[j].nq == 1:
                chain.append(m.names[j])
            j = m.parents[j]
        chains[side] = chain[::-1]
        lo, hi = _geometry_bounds(skel.getBodyNode(body))
        c = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                      for z in (lo[2], hi[2])])
        rel = m.frames[bid].placement.inverse() * m.frames[m.getFrameId(sole[side])].placement
        corners[side] = (c - rel.translation) @ rel.rotation
    return sole, chains, corners


def _sole_turn(m, d, sole: dict) -> np.ndarray:
    """The rotation (3, 3) from the left sole frame to a frame with x forward, y left, z up,
    each axis one of the sole frame's own (signed): up is the axis closest to the direction
    from the feet to the base, left the one closest to the direction from the right foot to
    the left one (both from the world positions at the posture, d), forward left x up. The
    identity for a sole frame that is already so (every robot whose URDF follows REP 103);
    not for the ISB frames of a human model (y up)."""
    pl = d.oMf[m.getFrameId(sole["left"])].translation
    pr = d.oMf[m.getFrameId(sole["right"])].translation
    up = d.oMi[1].translation - 0.5 * (pl + pr)
    left = (pl - pr) - ((pl - pr) @ up) * up / max(up @ up, 1e-12)
    if np.linalg.norm(up) < 1e-3 or np.linalg.norm(left) < 1e-3:
        log.debug("the base is not above the feet or the feet coincide at the posture: the "
                  "sole frames' own axes are taken as forward, left, up")
        return np.eye(3)
    up, left = up / np.linalg.norm(up), left / np.linalg.norm(left)
    R = d.oMf[m.getFrameId(sole["left"])].rotation          # the sole frame's axes in the world

    def snap(v):
        c = R.T @ v                                            # v in the sole frame
        i = int(np.argmax(np.abs(c)))
        out = np.zeros(3)
        out[i] = np.sign(c[i])
        return out

    z, y = snap(up), snap(left)
    if abs(z @ y) > 0.5:            # up and left nearest the same axis: no turn to read
        log.debug("up and left are nearest the same axis of the sole frame: not turned")
        return np.eye(3)
    return np.column_stack([np.cross(y, z), y, z])


def _sections(*, name, uri, srdf, pk, base_rpy, sole, feet,
              off, length, width, lateral, torso, tilt, chains, mass) -> dict:
    """The guessed model file: section -> rows (key, value, comment)."""
    return {
        "robot": [("name", name, "the URDF's robot name"),
                  ("urdf", uri, "")]
        + ([("srdf", _packages(srdf)[0] if uri.startswith("package://") else str(srdf),
             "found beside the URDF, it has half_sitting")] if srdf else []),
        "packages": [(k, v, "") for k, v in pk.items()],
        "posture": ([("group_state", "half_sitting", "from the SRDF"),
                     ("skip_absent", True, "its joints the URDF lacks are dropped")]
                    if srdf else [])
        + [("base_rpy", base_rpy, "guess: turns the base so that the soles are level, x "
            "forward")],
        "feet": [("left_sole_frame", sole["left"], "guess: " + ("a sole frame of the foot"
                                                              if sole["left"] != feet["left"][0]
                                                              else "the foot link itself")),
                 ("right_sole_frame", sole["right"], ""),
                 ("left_body", feet["left"][0], "guess: the left body with the lowest geometry"),
                 ("right_body", feet["right"][0], ""),
                 ("sole", "rectangle", "declared here: a box added in DART"),
                 ("sole_offset", [round(float(x), 4) for x in off],
                  "guess: centre of the foot geometry's bottom"),
                 ("length", length, "guess: 90 % of the foot geometry's extent along x [m]"),
                 ("width", width, "guess: 90 % of its extent along y [m]"),
                 ("zmp_margin", round(min(0.015, 0.15 * min(length, width)), 3), "[m]")],
        "walk": [("com_height", 1.0, "provisional"),
                 ("lateral", lateral, "guess: the feet's distance in the posture [m]"),
                 ("swing_clearance", 0.04, "[m]"),
                 ("touchdown_freeze", 0.2, "[s]")],
        "ik": [("torso_frame", torso, "guess: a link named torso/chest/trunk"),
               ("torso_upright", "posture" if tilt > 1.0 else "level",
                f"the torso frame is {tilt:.0f} deg from level in the posture"),
               ("joints", chains["left"] + chains["right"], "guess: the leg chains")],
        "actuation": [("type", "servo", ""),
                      ("servo_gain", 200.0, "[1/s]"),
                      ("ankle_joints", chains["left"][-2:] + chains["right"][-2:],
                       "guess: the last two joints of each leg"),
                      ("hold_stiffness", round(20.0 * mass), "guess: 20 N m/rad per kg"),
                      ("hold_damping", round(0.5 * mass, 1), "guess: 0.5 N m s/rad per kg")],
        "contact": [("friction", 1.0, ""), ("self_collision", False, "")],
    }


def _set(model: dict, section: str, key: str, value, comment: str) -> None:
    rows = model[section]
    for i, (k, _, _) in enumerate(rows):
        if k == key:
            rows[i] = (key, value, comment)
            return
    rows.append((key, value, comment))


def _bent_knees(km, leg: float) -> dict:
    """A standing posture with the knees bent (a straight knee is a singularity the IK does
    not leave): the knees at 0.3 rad towards their larger limit, then the IK puts the soles
    flat where they were and lowers the COM by 5 % of the leg; joint name -> value [rad]."""
    import pinocchio as pin

    from workbench.sim.ik import WholeBodyIK

    m, q = km.model, km.q_posture.copy()
    for j in km.spec.ik_joints:
        if "knee" in j.lower():
            i = km.idx_q(j)
            lo, hi = m.lowerPositionLimit[i], m.upperPositionLimit[i]
            q[i] = 0.3 if abs(hi) >= abs(lo) else -0.3
    L, R, Rt, com = km.fk(km.q_posture)
    ik = WholeBodyIK(km)
    q, _ = ik.solve(q, np.r_[com[:2], com[2] - 0.05 * leg], pin.SE3(L.rotation, L.translation),
                    pin.SE3(R.rotation, R.translation), Rt, iters=100)
    lo, hi = m.lowerPositionLimit, m.upperPositionLimit       # (an IK that diverged: clipped)
    return {j: _inside(float(q[km.idx_q(j)]), lo[km.idx_q(j)], hi[km.idx_q(j)])
            for j in km.spec.ik_joints}


def _inside(v: float, lo: float, hi: float, digits: int = 5) -> float:
    """v clipped to [lo, hi] and rounded to `digits` decimals toward the inside (a joint at
    its limit, 0.785398, must not be written as 0.7854, just outside it)."""
    s = 10.0 ** digits
    r = round(min(max(v, lo), hi), digits)
    if r > hi:
        r = math.floor(hi * s) / s
    if r < lo:
        r = math.ceil(lo * s) / s
    return r


def new_model(urdf_path: str, out: pathlib.Path) -> str:
    """Guess, write `out`, then fill in the COM height and the largest stride by IK."""
    from workbench.report.model_check import (
        STRIDE_MAX,
        _design,
        com_range,
        largest_stride,
        leg_length,
    )
    from workbench.sim.dart_world import DartWorld
    from workbench.sim.ik import KinematicModel
    from workbench.sim.robot import load_robot_spec

    model, name = guess(urdf_path)
    header = (f"# {name}: written by `workbench model new {urdf_path}`. Every value marked "
              "'guess' is one: check it,\n# then run `workbench model check` on this file. "
              "Format: models/README.md.")
    out.write_text(render(list(model.items()), header))
    km = KinematicModel(load_robot_spec(out))
    leg = leg_length(km)
    if not any(k == "group_state" for k, _, _ in model["posture"]):
        _set(model, "posture", "joints", _bent_knees(km, leg),
             "guess: knees bent, soles flat (IK from q = 0) [rad]")
        out.write_text(render(list(model.items()), header))
    _set(model, "walk", "com_height", round(0.85 * leg, 3), "provisional")
    out.write_text(render(list(model.items()), header))
    # one world for the search: the candidates differ only in the spec's lateral and height
    spec0 = load_robot_spec(out)
    world = DartWorld(spec0, KinematicModel(spec0))
    lat0 = next(v for k, v, _ in model["walk"] if k == "lateral")
    width = next(v for k, v, _ in model["feet"] if k == "width")
    best, rng_best = (-1.0, None, lat0), None
    # the feet's distance in the posture, or closer (a wide stance can put a hip roll at its
    # limit over the stance foot): the stance and COM height that reach the largest stride
    for lat in sorted({round(max(f * lat0, width + 0.03), 3) for f in (1.0, 0.85, 0.7)},
                      reverse=True):
        world.spec = dataclasses.replace(spec0, lateral=lat)
        rng = com_range(world, _design(str(out), 0.05))
        if rng is None:
            continue
        rng_best = rng_best or rng
        for z in np.linspace(rng[0], rng[1], 5)[1:]:
            z = round(float(z) - 0.005, 3)
            world.spec = dataclasses.replace(spec0, lateral=lat, com_height=z)
            s = largest_stride(world, str(out))
            if s > best[0] + 1e-9:
                best, rng_best = (s, z, lat), rng
            if s >= STRIDE_MAX - 1e-9:
                break
        if best[0] >= STRIDE_MAX - 1e-9:
            break
    if rng_best is None:
        return str(out)
    s, z, lat = best
    _set(model, "walk", "lateral", lat, f"by IK: the stance (posture: {lat0} m or closer) that "
         "reaches the largest stride [m]")
    _set(model, "walk", "com_height", z if z is not None else rng_best[1],
         f"by IK: reachable standing {rng_best[0]:.2f} - {rng_best[1]:.2f} m; this height "
         "reaches the largest stride [m]")
    if s > 0:
        _set(model, "walk", "max_stride", s, "by IK: the largest stride of a 4-step walk at "
             "com_height [m]")
    out.write_text(render(list(model.items()), header))
    return str(out)


def new_command(urdf: str, out: str | None, force: bool = False) -> int:
    """``workbench model new``."""
    path = pathlib.Path(out) if out else None
    if path is None:
        name = ET.parse(urdf).getroot().get("name") if pathlib.Path(urdf).exists() else "robot"
        path = pathlib.Path(f"{name}.toml")
    if path.exists() and not force:
        raise SpecError("<command line>", "--out", "a file that does not exist yet (or --force)",
                        str(path))
    print(f"wrote {new_model(urdf, path)}", file=sys.stdout)
    return 0
