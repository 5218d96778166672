"""A design resolved against its robot, and the files a robot's jobs read (no DART here).

`design_for_robot` is the one function that computes a robot's numbers for a design (COM height,
the ZMP rectangle = the sole shrunk by ``feet.zmp_margin``, lateral distance, mass, the touchdown
freeze of an adapting design). `resolve_robot_design` applies it to a design that names
``robot.model``: the study calls it once, when it resolves its designs
(`workbench.study.spec`), so that every stage (nominal, codegen, ``workbench codegen``, dart, the
loops' compiled step) runs the same resolved design and the dart stage's preparation finds
nothing to change. The mass is pinocchio's (the sum of the URDF's inertias, what the full-body
run's `KinematicModel` uses); building that model also checks the frame, link and joint names of
the model file against the URDF.

`robot_inputs` names the files a job of a robot reads, with their SHA-256 digests (the study
store keys its results by them: `workbench.study.store`); `file_digest` caches a digest by path,
modification time and size within a process, so hashing the meshes on every run is cheap.
"""

from __future__ import annotations

import hashlib
import os
import pathlib
import re

from workbench.config import Design
from workbench.sim.robot import PACKAGE_URI, RobotSpec, load_robot_spec, resolve_model_path

#: the robot of a design without ``robot.model`` in the dart stage (only there: its nominal and
#: codegen stages keep the design's own numbers)
DEFAULT_ROBOT = "talos"
#: the design keys a robot sets (`design_for_robot`)
ROBOT_KEYS = ("model.z_com", "model.foot_length", "model.foot_width", "walk.lateral",
              "model.mass", "mpc.t_touchdown_min")

_DIGESTS: dict[tuple, str] = {}
_ROBOTS: dict[tuple, tuple] = {}
_MESHES: dict[tuple, list] = {}


def file_digest(path: str | os.PathLike) -> str:
    """SHA-256 (hex) of a file's content, cached by (path, mtime_ns, size) in this process."""
    p = os.fspath(path)
    st = os.stat(p)
    key = (p, st.st_mtime_ns, st.st_size)
    d = _DIGESTS.get(key)
    if d is None:
        with open(p, "rb") as f:
            d = _DIGESTS[key] = hashlib.sha256(f.read()).hexdigest()
    return d


def mesh_files(spec: RobotSpec) -> list[tuple[str, pathlib.Path]]:
    """(URI as written, file) of every mesh of the URDF, sorted by URI (cached by the URDF's
    content)."""
    key = (str(spec.urdf), file_digest(spec.urdf), tuple(sorted(map(str, spec.packages.items()))))
    hit = _MESHES.get(key)
    if hit is None:
        hit = _MESHES[key] = _mesh_files(spec)
    return hit


def _mesh_files(spec: RobotSpec) -> list[tuple[str, pathlib.Path]]:
    out = []
    for uri in sorted(set(re.findall(r'<mesh[^>]*filename="([^"]+)"', spec.urdf.read_text()))):
        m = PACKAGE_URI.match(uri)
        if m:
            p = pathlib.Path(spec.packages[m.group(1)]) / m.group(2)
        else:
            p = pathlib.Path(uri) if pathlib.Path(uri).is_absolute() else spec.urdf.parent / uri
        out.append((uri, p))
    return out


def robot_inputs(spec: RobotSpec, full_body: bool) -> dict[str, list[str]]:
    """role -> [path, sha256] of the files a job of this robot reads: the model file and the URDF
    (its numbers and mass: every stage of a design that names the robot), with ``full_body``
    also the SRDF and the meshes (one digest over all of them, by URI; the path is the URDF's)."""
    out = {"robot.model": [spec.source, file_digest(spec.source)],
           "robot.urdf": [str(spec.urdf), file_digest(spec.urdf)]}
    if full_body:
        if spec.srdf is not None:
            out["robot.srdf"] = [str(spec.srdf), file_digest(spec.srdf)]
        h = hashlib.sha256()
        meshes = mesh_files(spec)
        for uri, p in meshes:
            h.update(f"{uri}\0{file_digest(p)}\n".encode())
        out["robot.meshes"] = [f"{len(meshes)} meshes of {spec.urdf.name}", h.hexdigest()]
    return out


def design_for_robot(design: Design, spec: RobotSpec, mass: float) -> Design:
    """The design with foot size (the sole shrunk by feet.zmp_margin), COM height, lateral
    distance and mass of the robot model; an adapting design's ``mpc.t_touchdown_min`` at least
    the model's ``walk.touchdown_freeze`` (how soon before touchdown its swing leg can still
    follow a new target). The design itself when it has the robot's numbers already."""
    upd = {"model.z_com": spec.com_height,
           "model.foot_length": spec.foot_length - 2 * spec.zmp_margin,
           "model.foot_width": spec.foot_width - 2 * spec.zmp_margin, "walk.lateral": spec.lateral,
           "model.mass": mass}
    if design.mpc.adapt != "none":
        upd["mpc.t_touchdown_min"] = max(float(design.mpc.t_touchdown_min), spec.touchdown_freeze)
    if all(design.values.get(k) == v for k, v in upd.items()):
        return design
    return design.with_updates(**upd)


def robot_of(model: str | os.PathLike) -> tuple[RobotSpec, float]:
    """(RobotSpec, mass [kg]) of a robot model file (a name or a path), cached in this process
    by the content of the model file and its URDF. Building the pinocchio model checks the
    frames, links and joints the file names against the URDF (`SpecError` naming the model
    file and the key)."""
    path = resolve_model_path(model)
    key = None
    if path.exists():
        key = (str(path.resolve()), file_digest(path))
        hit = _ROBOTS.get(key)
        if hit is not None and file_digest(hit[0].urdf) == hit[2]:
            return hit[0], hit[1]
    spec = load_robot_spec(model)
    from workbench.sim.ik import KinematicModel

    mass = KinematicModel(spec).mass
    if key is not None:
        _ROBOTS[key] = (spec, mass, file_digest(spec.urdf))
    return spec, mass


def resolve_robot_design(design: Design) -> Design:
    """The design with its robot's numbers (`design_for_robot`) when it names ``robot.model``;
    the design itself otherwise (today's defaults: nothing changes). Raises `SpecError` naming
    the model file and its key for a model that does not load."""
    model = design.robot.get("model")
    if not model:
        return design
    spec, mass = robot_of(model)
    return design_for_robot(design, spec, mass)


def robot_summary(design: Design) -> dict | None:
    """What a C package names of the design's robot: the model file and its URDF, each with the
    SHA-256 of its content (None for a design without ``robot.model``)."""
    model = design.robot.get("model")
    if not model:
        return None
    spec, _ = robot_of(model)
    return {"name": spec.name, "model": spec.source, "model_sha256": file_digest(spec.source),
            "urdf": str(spec.urdf), "urdf_sha256": file_digest(spec.urdf)}


def changed_by_robot(design: Design, resolved: Design) -> dict[str, tuple]:
    """key -> (the design's value, the robot's) of the keys the robot changed."""
    return {k: (design.values.get(k), resolved.values.get(k)) for k in ROBOT_KEYS
            if design.values.get(k) != resolved.values.get(k)}


__all__ = ["DEFAULT_ROBOT", "ROBOT_KEYS", "changed_by_robot", "design_for_robot",
           "file_digest", "mesh_files", "resolve_robot_design", "robot_inputs", "robot_of",
           "robot_summary"]
