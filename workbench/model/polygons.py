"""Convex support polygons and linear ZMP constraint rows (eq. 21): pure geometry in metres.

Polygons are (k, 2) arrays of counter-clockwise vertices [m]; a half-plane form is outward unit
normals n (k, 2) with offsets b (k,) [m], inside iff n p <= b.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: One-sided rows are padded to this count in "hull" mode (hull of two rectangles has <= 8 edges).
HULL_ROWS = 8
#: Bound used for an inactive one-sided constraint side [m].
INACTIVE = 1.0e6
#: A point within this distance [m] of every edge line of a polygon is inside it: the
#: feasibility tolerance the MPC's solutions are checked to (`workbench.mpc.status.FEAS_TOL`;
#: IPOPT's active rows are 10 nm out), a micrometre no sole notices. `project_onto` leaves
#: such a point unchanged.
INSIDE_TOL = 1.0e-6


@dataclass(frozen=True)
class Constraints:
    """Linear ZMP constraints lb <= a @ p <= ub, one block of R rows per time.

    a: (K, R, 2), lb and ub: (K, R).
    """

    a: np.ndarray
    lb: np.ndarray
    ub: np.ndarray

    def violation(self, p: np.ndarray) -> np.ndarray:
        """Largest row violation per time (K,) [m] of points p (K, 2) (0 when satisfied)."""
        v = np.einsum("krj,kj->kr", self.a, p)
        return np.maximum(np.maximum(self.lb - v, v - self.ub), 0.0).max(axis=1)


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull (Andrew's monotone chain) of (n, 2) points."""
    pts = sorted(map(tuple, np.round(np.asarray(points, float), 12)))
    if len(pts) <= 2:
        return np.array(pts)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 1e-15:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 1e-15:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def halfplanes(verts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Outward normals n (k, 2) and offsets b (k,) of a CCW convex polygon: inside iff n p <= b."""
    e = np.roll(verts, -1, axis=0) - verts
    n = np.stack([e[:, 1], -e[:, 0]], axis=1)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return n, np.einsum("kj,kj->k", n, verts)


def rectangles_overlap(a: np.ndarray, b: np.ndarray, tol: float = 1e-9) -> bool:
    """Whether two convex polygons (CCW vertices) overlap with positive area (separating axes)."""
    for poly in (a, b):
        n, off = halfplanes(poly)
        for nk, ok in zip(n, off):
            if np.min(b @ nk if poly is a else a @ nk) >= ok - tol:
                return False
    return True


def distance_outside(points: np.ndarray, verts: np.ndarray, planes=None) -> np.ndarray:
    """Euclidean distance [m] of points (n, 2) to a CCW convex polygon; 0 inside. planes: its
    `halfplanes`, if known."""
    points = np.atleast_2d(points)
    n, b = halfplanes(verts) if planes is None else planes
    out = np.zeros(len(points))
    # the distance to the edges of the points not inside only (each point's own arithmetic)
    k = np.flatnonzero(~(points @ n.T - b <= 0).all(axis=1))
    if len(k) == 0:
        return out
    a, e = verts, np.roll(verts, -1, axis=0) - verts
    rel = points[k, None, :] - a[None]
    s = np.clip(np.einsum("nkj,kj->nk", rel, e) / np.einsum("kj,kj->k", e, e), 0.0, 1.0)
    out[k] = np.linalg.norm(rel - s[..., None] * e[None], axis=2).min(axis=1)
    return out


def project_onto(points: np.ndarray, verts: np.ndarray, planes=None,
                 tol: float = INSIDE_TOL) -> np.ndarray:
    """The nearest points (n, 2) of a CCW convex polygon to points (n, 2) [m]: a point inside
    (within ``tol`` of every edge line) is returned unchanged (the same floats), one outside goes
    to the nearest point of the nearest edge. planes: the polygon's `halfplanes`, if known."""
    points = np.array(np.atleast_2d(points), float)
    n, b = halfplanes(verts) if planes is None else planes
    k = np.flatnonzero(~(points @ n.T - b <= tol).all(axis=1))
    if len(k) == 0:
        return points
    a, e = verts, np.roll(verts, -1, axis=0) - verts
    rel = points[k, None, :] - a[None]
    s = np.clip(np.einsum("nkj,kj->nk", rel, e) / np.einsum("kj,kj->k", e, e), 0.0, 1.0)
    near = a[None] + s[..., None] * e[None]                      # (n, k, 2)
    j = np.argmin(np.linalg.norm(points[k, None, :] - near, axis=2), axis=1)
    points[k] = near[np.arange(len(k)), j]
    return points
