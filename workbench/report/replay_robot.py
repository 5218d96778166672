"""The robot of a replay: its kinematic tree and simplified visual meshes, for the browser.

The robot model file (``models/talos.toml``) names the URDF and its packages, as the dart stage
loads it; pinocchio parses the kinematic tree and the VISUAL geometry (the meshes through the
package's share directory, loaded by coal), and each mesh is decimated by quadric edge collapse
(`fast_simplification`) to about `KEEP` of its triangles: TALOS's 159 k visual triangles
(6.8 MB of STL) become a few hundred kB, written once per report directory
(`replay/<robot>_robot.js`) and shared by every replay there. Scales (the right limbs' mirror)
are baked into the vertices, with the triangles' winding flipped where a scale mirrors.
"""

from __future__ import annotations

import base64
import functools
import json
from pathlib import Path

import numpy as np

#: fraction of a mesh's triangles kept, and the floor per mesh
KEEP, MIN_TRIANGLES = 0.1, 80
#: revolute joint types of pinocchio and their axis (others: a unit axis read from the model)
AXES = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0),
        "JointModelRZ": (0.0, 0.0, 1.0)}


def b64(a: np.ndarray) -> str:
    """Base64 of an array's bytes (little endian, as the browser's typed arrays read them)."""
    return base64.b64encode(np.ascontiguousarray(a).tobytes()).decode()


def _col_major(M: np.ndarray) -> list:
    """A 4x4 matrix as three.js's ``Matrix4.fromArray`` reads it (column-major), rounded."""
    return [round(float(x), 7) for x in np.asarray(M).T.ravel()]


def _cylinder(radius: float, half: float, n: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """A closed cylinder along z (coal's convention): vertices and CCW triangles."""
    a = np.arange(n) * 2 * np.pi / n
    ring = np.c_[radius * np.cos(a), radius * np.sin(a)]
    v = np.r_[np.c_[ring, -half * np.ones(n)], np.c_[ring, half * np.ones(n)],
              [[0, 0, -half], [0, 0, half]]]
    f = []
    for i in range(n):
        j = (i + 1) % n
        f += [(i, j, n + j), (i, n + j, n + i), (2 * n, j, i), (2 * n + 1, n + i, n + j)]
    return v, np.array(f)


def _box(half: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A box of half sides `half`: vertices and outward CCW triangles."""
    v = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * half
    f = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
         (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    return v, np.array(f)


def _triangles(geo) -> tuple[np.ndarray, np.ndarray] | None:
    """Vertices (n, 3) and triangles (m, 3) of a coal geometry (mesh, cylinder or box)."""
    kind = type(geo).__name__
    if kind.startswith("BVHModel"):
        v = np.array(geo.vertices(), float).reshape(-1, 3)
        f = np.array([(t[0], t[1], t[2]) for t in map(geo.tri_indices, range(geo.num_tris))],
                     int).reshape(-1, 3)
        return v, f
    if kind == "Cylinder":
        return _cylinder(geo.radius, geo.halfLength)
    if kind == "Box":
        return _box(np.asarray(geo.halfSide, float))
    return None


def _decimate(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    import fast_simplification

    target = max(MIN_TRIANGLES, int(len(f) * KEEP))
    if len(f) <= target:
        return v, f
    v2, f2 = fast_simplification.simplify(v, f.astype(np.int32), target_count=target)
    return np.asarray(v2), np.asarray(f2)


def _mesh_entry(v: np.ndarray, f: np.ndarray, source: str) -> dict:
    wide = len(v) > 65535
    return {"v": b64(v.astype("<f4")), "f": b64(f.astype("<u4" if wide else "<u2")),
            "wide": wide, "n_tri": int(len(f)), "file": source}


def _source(g) -> str:
    """The mesh file a visual geometry was loaded from (its name: "pelvis.STL"), or the
    primitive it is ("box", "cylinder")."""
    kind = type(g.geometry).__name__
    return Path(g.meshPath).name if kind.startswith("BVHModel") else kind.lower()


@functools.lru_cache(maxsize=4)
def robot_asset(model: str) -> str:
    """The robot of model file (or name) `model` as JSON: ``joints`` (name, parent index, placement
    in the parent joint's frame, axis or "free", q index), ``meshes`` (base64 float32 vertices,
    uint16/32 triangles, the mesh file's name they were read from) and ``geoms`` (joint, mesh,
    placement, colour).

    Slow (about 3 s for TALOS: meshes loaded and decimated), hence cached per process."""
    import pinocchio as pin

    from workbench.sim.robot import load_robot_spec

    spec = load_robot_spec(model)
    m = pin.buildModelFromUrdf(str(spec.urdf), pin.JointModelFreeFlyer())
    dirs = [str(p.parent) for p in spec.packages.values()]
    vis = pin.buildGeomFromUrdf(m, str(spec.urdf), pin.GeometryType.VISUAL, package_dirs=dirs)
    joints = []
    for j in range(1, m.njoints):
        jm, short = m.joints[j], m.joints[j].shortname()
        if short == "JointModelFreeFlyer":
            axis = "free"
        elif short in AXES:
            axis = AXES[short]
        elif short == "JointModelRevoluteUnaligned":
            axis = tuple(float(x) for x in jm.extract().axis)
        else:
            axis = None             # drawn as fixed (no such joint in the shipped models)
        joints.append({"name": m.names[j], "parent": int(m.parents[j]) - 1,
                       "M": _col_major(m.jointPlacements[j].homogeneous), "axis": axis,
                       "iq": int(jm.idx_q)})
    meshes, geoms, seen = [], [], {}
    for g in vis.geometryObjects:
        scale = np.asarray(g.meshScale, float)
        key = (g.meshPath, tuple(scale), type(g.geometry).__name__)
        if key not in seen:
            tri = _triangles(g.geometry)
            if tri is None:
                continue
            v, f = tri
            v = v * scale
            if np.prod(scale) < 0:
                f = f[:, ::-1]
            seen[key] = len(meshes)
            meshes.append(_mesh_entry(*_decimate(v, f), _source(g)))
        geoms.append({"name": g.name, "joint": int(g.parentJoint) - 1, "mesh": seen[key],
                      "M": _col_major(g.placement.homogeneous),
                      "color": [round(float(c), 3) for c in g.meshColor]})
    return json.dumps({"name": spec.name, "joints": joints, "meshes": meshes, "geoms": geoms},
                      separators=(",", ":"))


@functools.lru_cache(maxsize=4)
def _kinematics(model: str):
    import pinocchio as pin

    from workbench.sim.robot import load_robot_spec

    spec = load_robot_spec(model)
    m = pin.buildModelFromUrdf(str(spec.urdf), pin.JointModelFreeFlyer())
    return spec, m


def skeleton(model: str, base: np.ndarray, q: np.ndarray, names
             ) -> tuple[np.ndarray, list, list]:
    """The stick figure of configurations: the world positions (k, p, 3) of the joints' origins
    and of the two sole frames, the segments (index pairs) between them and the points' names.

    `base` (k, 7) is the base pose (x, y, z, qx, qy, qz, qw), `q` (k, nj) the joint positions
    named by `names` (the trace's ``replay_*``); joints the trace does not name stay at 0."""
    import pinocchio as pin

    spec, m = _kinematics(model)
    d = m.createData()
    col = {str(n): i for i, n in enumerate(names)}
    idx = [(m.joints[j].idx_q, col[m.names[j]]) for j in range(2, m.njoints) if m.names[j] in col]
    soles = [m.getFrameId(f) for f in (spec.left_sole, spec.right_sole)]
    n_j = m.njoints - 1
    segs = [(int(m.parents[j]) - 1, j - 1) for j in range(2, m.njoints)]
    segs += [(int(m.frames[f].parentJoint) - 1, n_j + s) for s, f in enumerate(soles)]
    out = np.zeros((len(base), n_j + 2, 3))
    for k in range(len(base)):
        qk = pin.neutral(m)
        qk[:7] = base[k]
        for iq, c in idx:
            qk[iq] = q[k, c]
        pin.forwardKinematics(m, d, qk)
        pin.updateFramePlacements(m, d)
        out[k, :n_j] = [d.oMi[j].translation for j in range(1, m.njoints)]
        out[k, n_j:] = [d.oMf[f].translation for f in soles]
    labels = [m.names[j] for j in range(1, m.njoints)] + [spec.left_sole, spec.right_sole]
    return out, segs, labels
