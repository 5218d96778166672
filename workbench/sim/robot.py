"""Robot model files (``models/*.toml``): which URDF/SRDF, feet, posture, walking parameters.

The annotated format is documented in ``models/README.md``. Everything the full-body simulation
needs to know about a robot lives in that file, so a second robot needs a second file and no code.

`load_robot_spec(path)` parses and validates the file (types, ranges, that the URDF/SRDF exist and
the packages they reference resolve); names of frames and joints are checked against the URDF when
the kinematic model is built (`workbench.sim.ik.KinematicModel`). Every problem is a
`workbench.errors.SpecError(model_file, key, expected, got)`.
"""

from __future__ import annotations

import importlib.metadata as md
import importlib.resources
import pathlib
import re
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

from workbench import tomlio
from workbench.config.keys import suggest
from workbench.errors import SpecError

#: the robot model files shipped with the package (package data ``workbench.models``: in the
#: repository ``workbench/models`` links to the top-level ``models/``, a wheel holds the files);
#: resolves a model name: "talos" -> MODELS_DIR / "talos.toml"
MODELS_DIR = pathlib.Path(str(importlib.resources.files("workbench.models")))
#: a package:// URI: (package, path inside the package)
PACKAGE_URI = re.compile(r"^package://([^/]+)/(.*)$")


@dataclass(frozen=True)
class RobotSpec:
    """A validated robot model file. Lengths in m, angles in rad, masses in kg."""

    source: str                      # the model file
    name: str
    urdf: pathlib.Path
    srdf: pathlib.Path | None
    packages: dict                   # package name -> directory (for package:// URIs)
    posture: dict                    # joint name -> position (SRDF group state + overrides)
    posture_name: str
    left_sole: str                   # pinocchio/URDF frame of the left sole
    right_sole: str
    left_foot_body: str              # link carrying the sole collision box
    right_foot_body: str
    foot_length: float
    foot_width: float
    zmp_margin: float                # the MPC's foot rectangle is the sole shrunk by this [m]
    torso_frame: str
    ik_joints: tuple                 # joints the whole-body IK may move (besides the free flyer)
    com_height: float
    lateral: float
    swing_clearance: float
    max_stride: float | None
    touchdown_freeze: float          # s: an adapting MPC's floor of mpc.t_touchdown_min
    servo_gain: float                # 1/s: SERVO velocity = dq_ref + gain*(q_ref - q)
    friction: float
    self_collision: bool
    detector: str                    # DART collision detector: fcl | dart | ode | bullet
    ankle_joints: tuple
    hold_stiffness: float            # N m/rad: joints outside ik.joints are springs (0 = servo)
    hold_damping: float              # N m s/rad
    #: "urdf": the sole is the foot link's box collision shape; "rectangle": a box of
    #: length x width is added in DART at the sole frame (+ sole_offset), the foot link's own
    #: collision shapes are removed
    sole_shape: str = "urdf"
    sole_offset: tuple = (0.0, 0.0, 0.0)   # m: sole centre in the left sole frame (right: y < 0)
    base_rpy: tuple = (0.0, 0.0, 0.0)      # rad: the free flyer's orientation in the posture
    torso_upright: str = "level"           # "level": torso frame level; "posture": as in posture
    raw: dict = field(repr=False, default_factory=dict)

    def sole_offset_of(self, side: str) -> tuple:
        """The sole centre in the side's sole frame [m] (the right foot's mirrored in y)."""
        x, y, z = self.sole_offset
        return (x, y, z) if side == "left" else (x, -y, z)


def _err(src, key, expected, got=None):
    return SpecError(src, key, expected, got)


def example_robot_data_share() -> pathlib.Path:
    """The installed example-robot-data share directory (the one with package.xml)."""
    return dist_share_dir("example-robot-data")


def dist_share_dir(dist: str) -> pathlib.Path:
    """share/<dist> directory of an installed (cmeel) distribution, found from its file list."""
    try:
        files = md.files(dist) or []
    except md.PackageNotFoundError:
        files = []
    for f in files:
        s = str(f).replace("\\", "/")
        if s.endswith(f"share/{dist}/package.xml"):
            return pathlib.Path(f.locate()).parent
    # fallback: a cmeel prefix under sys.prefix
    cand = pathlib.Path(sys.prefix).glob(f"lib/python*/site-packages/cmeel.prefix/share/{dist}")
    for c in cand:
        if (c / "package.xml").exists():
            return c
    raise FileNotFoundError(dist)


def resolve_model_path(model: str | pathlib.Path) -> pathlib.Path:
    """A model name ("talos") or a path to a model TOML."""
    p = pathlib.Path(model)
    if p.suffix != ".toml" and not p.exists():
        p = MODELS_DIR / f"{model}.toml"
    return p


def _resolve_uri(uri: str, packages: dict, base: pathlib.Path, src: str, key: str) -> pathlib.Path:
    m = PACKAGE_URI.match(uri)
    if m:
        pkg, rest = m.groups()
        if pkg not in packages:
            raise _err(src, key, f"a package listed in [packages] (have {sorted(packages)})", pkg)
        p = pathlib.Path(packages[pkg]) / rest
    else:
        p = pathlib.Path(uri)
        if not p.is_absolute():
            p = base / p
    if not p.exists():
        raise _err(src, key, "an existing file", str(p))
    return p


def _resolve_packages(raw: dict, base: pathlib.Path, src: str) -> dict:
    out = {}
    for name, where in (raw or {}).items():
        key = f"packages.{name}"
        if not isinstance(where, str):
            raise _err(src, key, "a string 'dist:<distribution>' or a directory", where)
        if where.startswith("dist:"):
            try:
                out[name] = dist_share_dir(where[5:])
            except FileNotFoundError:
                raise _err(src, key, "an installed distribution providing share/<name>/package.xml",
                           where) from None
        else:
            d = pathlib.Path(where)
            d = d if d.is_absolute() else base / d
            if not d.is_dir():
                raise _err(src, key, "an existing package directory", str(d))
            out[name] = d
    return out


def srdf_group_state(srdf: pathlib.Path, state: str, src: str, key: str) -> dict:
    """Joint positions of an SRDF <group_state name=state>; the root joint is skipped."""
    root = ET.parse(srdf).getroot()
    for gs in root.iter("group_state"):
        if gs.get("name") == state:
            out = {}
            for j in gs.iter("joint"):
                vals = [float(v) for v in j.get("value").split()]
                if len(vals) == 1:
                    out[j.get("name")] = vals[0]
            return out
    names = sorted({g.get("name") for g in root.iter("group_state")})
    raise _err(src, key, f"a group_state of {srdf.name} (one of {names})", state)


def srdf_disabled_pairs(srdf: pathlib.Path) -> list[tuple[str, str]]:
    root = ET.parse(srdf).getroot()
    return [(d.get("link1"), d.get("link2")) for d in root.iter("disable_collisions")]


def urdf_joint_names(urdf: pathlib.Path) -> set:
    """The names of the moving (not fixed) joints of a URDF."""
    return {j.get("name") for j in ET.parse(urdf).getroot().iter("joint")
            if j.get("type") != "fixed"}


def _vec3(raw: dict, dotted: str, src: str, default=(0.0, 0.0, 0.0)) -> tuple:
    """An optional list of three numbers."""
    cur = raw
    for p in dotted.split("."):
        if not isinstance(cur, dict) or p not in cur:
            return tuple(default)
        cur = cur[p]
    if (not isinstance(cur, list) or len(cur) != 3
            or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in cur)):
        raise _err(src, dotted, "a list of three numbers", cur)
    return tuple(float(x) for x in cur)


def _get(d: dict, dotted: str, src: str, kind, default=..., check=None, expected=None):
    cur = d
    parts = dotted.split(".")
    for p in parts:
        if not isinstance(cur, dict) or p not in cur:
            if default is ...:
                name = kind.__name__ if isinstance(kind, type) else kind
                raise _err(src, dotted, expected or f"a {name}")
            return default
        cur = cur[p]
    v = cur
    if kind is float:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise _err(src, dotted, expected or "a number", v)
        v = float(v)
    elif kind is bool:
        if not isinstance(v, bool):
            raise _err(src, dotted, expected or "true or false", v)
    elif kind is str:
        if not isinstance(v, str) or not v:
            raise _err(src, dotted, expected or "a non-empty string", v)
    elif kind is list and (not isinstance(v, list) or not all(isinstance(x, str) for x in v)):
        raise _err(src, dotted, expected or "a list of strings", v)
    if check is not None and not check(v):
        raise _err(src, dotted, expected or "a valid value", v)
    return v


def _posture(raw: dict, posture_name: str, srdf: pathlib.Path | None, src: str,
             urdf: pathlib.Path | None = None) -> dict:
    """Joint name -> position [rad]: the SRDF group_state ``posture.group_state`` (if any;
    with ``posture.skip_absent`` its joints that the URDF lacks are dropped), overridden by the
    table ``posture.joints``."""
    posture = {}
    if posture_name:
        if srdf is None:
            raise _err(src, "posture.group_state", "robot.srdf to be set to read a group_state")
        posture.update(srdf_group_state(srdf, posture_name, src, "posture.group_state"))
        if _get(raw, "posture.skip_absent", src, bool, default=False) and urdf is not None:
            have = urdf_joint_names(urdf)
            posture = {j: v for j, v in posture.items() if j in have}
    over = raw.get("posture", {}).get("joints", {})
    if not isinstance(over, dict):
        raise _err(src, "posture.joints", "a table joint name -> position [rad]", over)
    for j, v in over.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise _err(src, f"posture.joints.{j}", "a number [rad]", v)
        posture[j] = float(v)
    return posture


def load_robot_spec(model: str | pathlib.Path) -> RobotSpec:
    """Parse and validate a robot model file (a name of `MODELS_DIR` or a path)."""
    path = resolve_model_path(model)
    src = str(path)
    if not path.exists():
        known = sorted(p.stem for p in MODELS_DIR.glob("*.toml"))
        hint = suggest(str(model), known).removeprefix("; ")
        raise _err(src, "robot.model", "an existing model TOML file or the name of a shipped "
                   f"model ({', '.join(known)}{'; ' + hint if hint else ''})", str(model))
    raw = tomlio.read(path, src, "robot.model", "an existing model TOML file")
    base = path.parent

    def pos(v):
        return v > 0

    name = _get(raw, "robot.name", src, str)
    packages = _resolve_packages(raw.get("packages", {}), base, src)
    urdf = _resolve_uri(_get(raw, "robot.urdf", src, str), packages, base, src, "robot.urdf")
    srdf_uri = _get(raw, "robot.srdf", src, str, default=None)
    srdf = _resolve_uri(srdf_uri, packages, base, src, "robot.srdf") if srdf_uri else None
    _check_meshes(urdf, packages, src)
    posture_name = _get(raw, "posture.group_state", src, str, default="")
    posture = _posture(raw, posture_name, srdf, src, urdf)
    spec = RobotSpec(
        source=src,
        name=name,
        urdf=urdf,
        srdf=srdf,
        packages=packages,
        posture=posture,
        posture_name=posture_name,
        left_sole=_get(raw, "feet.left_sole_frame", src, str),
        right_sole=_get(raw, "feet.right_sole_frame", src, str),
        left_foot_body=_get(raw, "feet.left_body", src, str),
        right_foot_body=_get(raw, "feet.right_body", src, str),
        foot_length=_get(raw, "feet.length", src, float, check=pos, expected="a length > 0 [m]"),
        foot_width=_get(raw, "feet.width", src, float, check=pos, expected="a width > 0 [m]"),
        zmp_margin=_get(raw, "feet.zmp_margin", src, float, default=0.0,
                        check=lambda v: v >= 0, expected="a margin >= 0 [m]"),
        torso_frame=_get(raw, "ik.torso_frame", src, str),
        ik_joints=tuple(_get(raw, "ik.joints", src, list, check=lambda v: len(v) > 0)),
        com_height=_get(raw, "walk.com_height", src, float, check=pos, expected="a height > 0 [m]"),
        lateral=_get(raw, "walk.lateral", src, float, check=pos, expected="a distance > 0 [m]"),
        swing_clearance=_get(raw, "walk.swing_clearance", src, float, default=0.05,
                             check=lambda v: 0 < v < 0.5, expected="a height in (0, 0.5) [m]"),
        max_stride=_get(raw, "walk.max_stride", src, float, default=None, check=pos),
        touchdown_freeze=_get(raw, "walk.touchdown_freeze", src, float, default=0.0,
                              check=lambda v: 0 <= v < 2, expected="a time in [0, 2) [s]"),
        servo_gain=_get(raw, "actuation.servo_gain", src, float, default=200.0, check=pos,
                        expected="a gain > 0 [1/s]"),
        friction=_get(raw, "contact.friction", src, float, default=1.0, check=pos),
        self_collision=_get(raw, "contact.self_collision", src, bool, default=False),
        detector=_get(raw, "contact.detector", src, str, default="fcl",
                      check=lambda v: v in ("fcl", "dart", "ode", "bullet"),
                      expected="one of fcl, dart, ode, bullet"),
        ankle_joints=tuple(_get(raw, "actuation.ankle_joints", src, list, default=[])),
        hold_stiffness=_get(raw, "actuation.hold_stiffness", src, float, default=0.0,
                            check=lambda v: v >= 0, expected="a stiffness >= 0 [N m/rad]"),
        hold_damping=_get(raw, "actuation.hold_damping", src, float, default=50.0,
                          check=lambda v: v >= 0, expected="a damping >= 0 [N m s/rad]"),
        sole_shape=_get(raw, "feet.sole", src, str, default="urdf",
                        check=lambda v: v in ("urdf", "rectangle"),
                        expected="'urdf' (the foot link's box) or 'rectangle' (declared here)"),
        sole_offset=_vec3(raw, "feet.sole_offset", src),
        base_rpy=_vec3(raw, "posture.base_rpy", src),
        torso_upright=_get(raw, "ik.torso_upright", src, str, default="level",
                           check=lambda v: v in ("level", "posture"),
                           expected="'level' or 'posture'"),
        raw=raw,
    )
    if 2 * spec.zmp_margin >= min(spec.foot_length, spec.foot_width):
        raise _err(src, "feet.zmp_margin", "less than half the foot width", spec.zmp_margin)
    act = _get(raw, "actuation.type", src, str, default="servo")
    if act != "servo":
        raise _err(src, "actuation.type", "'servo' (joint velocity servo tracking the IK targets)",
                   act)
    return spec


def _check_meshes(urdf: pathlib.Path, packages: dict, src: str) -> None:
    """Every package:// mesh of the URDF must resolve to an existing file."""
    text = urdf.read_text()
    missing = []
    for uri in sorted(set(re.findall(r'<mesh[^>]*filename="([^"]+)"', text))):
        m = PACKAGE_URI.match(uri)
        if m:
            pkg, rest = m.groups()
            if pkg not in packages:
                raise _err(src, "packages", f"an entry for package '{pkg}' used by {urdf.name}",
                           pkg)
            if not (pathlib.Path(packages[pkg]) / rest).exists():
                missing.append(uri)
        elif not (urdf.parent / uri).exists() and not pathlib.Path(uri).exists():
            missing.append(uri)
    if missing:
        raise _err(src, "packages", f"mesh files referenced by {urdf.name} to exist",
                   f"{len(missing)} missing, e.g. {missing[0]}")
