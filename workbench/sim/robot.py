"""Robot model files (``models/*.toml``): which URDF/SRDF, feet, posture, walking parameters.

The annotated format is documented in ``models/README.md``. Everything the full-body simulation
needs to know about a robot lives in that file, so a second robot needs a second file and no code.

`load_robot_spec(path)` reads the file, checks it against the key table
`workbench.config.robot_keys.MODEL_KEYS` (types, units, ranges, defaults; the table
`workbench list keys --model` prints), resolves the files it names (the URDF/SRDF exist, the
packages they reference resolve, every mesh exists) and builds the `RobotSpec`; names of frames
and joints are checked against the URDF when the kinematic model is built
(`workbench.sim.ik.KinematicModel`). Every problem is a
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
from workbench.config.robot_keys import MODEL_KEYS, model_values
from workbench.errors import SpecError

#: the robot model files shipped with the package (package data ``workbench.models``: in the
#: repository ``workbench/models`` links to the top-level ``models/``, a wheel holds the files);
#: resolves a model name: "talos" -> MODELS_DIR / "talos.toml"
MODELS_DIR = pathlib.Path(str(importlib.resources.files("workbench.models")))
#: a package:// URI: (package, path inside the package)
PACKAGE_URI = re.compile(r"^package://([^/]+)/(.*)$")


@dataclass(frozen=True)
class RobotSpec:
    """A validated robot model file. Lengths in m, angles in rad, masses in kg. The fields
    that a key of the file fills are named by its `ModelKey.field`
    (`workbench.config.robot_keys.MODEL_KEYS`, with the defaults); ``urdf``, ``srdf``,
    ``packages`` and ``posture`` are resolved from their keys, ``raw`` is the parsed file."""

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
    sole_rpy: tuple = (0.0, 0.0, 0.0)      # rad: the sole frame turned in feet.*_sole_frame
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


def _posture(values: dict, srdf: pathlib.Path | None, urdf: pathlib.Path, src: str) -> dict:
    """Joint name -> position [rad]: the SRDF group_state ``posture.group_state`` (if any;
    with ``posture.skip_absent`` its joints that the URDF lacks are dropped), overridden by the
    table ``posture.joints``."""
    posture = {}
    state = values["posture.group_state"]
    if state:
        posture.update(srdf_group_state(srdf, state, src, "posture.group_state"))
        if values["posture.skip_absent"]:
            have = urdf_joint_names(urdf)
            posture = {j: v for j, v in posture.items() if j in have}
    posture.update(values["posture.joints"])
    return posture


def _model_file(model: str | pathlib.Path) -> pathlib.Path:
    """The model file of a name or a path; a missing one is a SpecError listing the shipped
    models (with the closest)."""
    path = resolve_model_path(model)
    if not path.exists():
        known = sorted(p.stem for p in MODELS_DIR.glob("*.toml"))
        hint = suggest(str(model), known).removeprefix("; ")
        raise _err(str(path), "robot.model", "an existing model TOML file or the name of a "
                   f"shipped model ({', '.join(known)}{'; ' + hint if hint else ''})", str(model))
    return path


def load_robot_spec(model: str | pathlib.Path) -> RobotSpec:
    """Parse and validate a robot model file (a name of `MODELS_DIR` or a path).

    The steps: read the TOML; check it against the key table
    (`workbench.config.robot_keys.MODEL_KEYS`: types, ranges, defaults); resolve the files it
    names (packages, URDF, SRDF, every mesh); read the posture; build the spec from the
    table's fields.

    Raises:
        SpecError: naming the model file and the key, for any problem of the file.
    """
    path = _model_file(model)
    src = str(path)
    raw = tomlio.read(path, src, "robot.model", "an existing model TOML file")
    values = model_values(raw, src)
    packages = _resolve_packages(values["packages"], path.parent, src)
    urdf = _resolve_uri(values["robot.urdf"], packages, path.parent, src, "robot.urdf")
    srdf = values["robot.srdf"]
    srdf = _resolve_uri(srdf, packages, path.parent, src, "robot.srdf") if srdf else None
    _check_meshes(urdf, packages, src)
    fields = {k.field: values[key] for key, k in MODEL_KEYS.items() if k.field}
    return RobotSpec(source=src, urdf=urdf, srdf=srdf, packages=packages,
                     posture=_posture(values, srdf, urdf, src), raw=raw, **fields)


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
