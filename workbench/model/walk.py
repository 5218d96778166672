"""Footprints, support timing and support polygons of a walk (Sec. 3.3, eq. 21).

A walk is a footprint sequence f_0 .. f_{n+1} with timing:

* f_0, f_1 are the initial feet, side by side; f_1 is the first stance foot;
* the initial double support on {f_0, f_1} lasts ``t_init``;
* step k = 1..n is ``t_ds`` of double support on {f_{k-1}, f_k}, then ``t_ss`` of single support
  on f_k while the swing foot travels from f_{k-1} to f_{k+1};
* after step n the robot stands on {f_n, f_{n+1}} (feet side by side) for ``t_final``.

A walk may give each step its own single support (``t_ss_steps``, n durations): a controller
that adapts step timing (`workbench.mpc.adapt`) moves a touchdown by changing the single support
of the step before it, and every later phase moves with it.

Phases are indexed 0 (initial DS), 2k-1 (DS of step k), 2k (SS of step k), 2n+1 (final DS).

`DEFAULTS` is the walk "paper-forward" of docs/scenarios.md; the design keys ``walk.*`` and
``model.foot_*`` take their defaults from it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .polygons import (
    HULL_ROWS,
    INACTIVE,
    INSIDE_TOL,
    Constraints,
    convex_hull,
    distance_outside,
    halfplanes,
    project_onto,
    rectangles_overlap,
)

#: A phase that starts less than this after a time t [s] is in force at t (a start a rounding
#: error off the tick grid): the support at t is the one the ZMP applied from t stands on. The
#: one convention of the MPC's applied sample (`phase_in_force`), the plant's projection
#: (`sim/nominal.py`) and the ZMP violation metric (`violation`): `phase_in_force_at`.
EPS_T = 1e-9

#: The walk "paper-forward" of docs/scenarios.md: 8 steps of 0.2 m, feet 0.19 m apart [m, s].
DEFAULTS = {
    "n_steps": 8, "stride": 0.2, "lateral": 0.19,
    "t_init": 0.9, "t_ds": 0.1, "t_ss": 0.8, "t_final": 2.0,
    "foot_length": 0.19, "foot_width": 0.095,
}


@dataclass(frozen=True)
class Footprint:
    """A foot placement: centre (x, y) [m], yaw [rad] and which foot ("left" or "right")."""

    x: float
    y: float
    yaw: float = 0.0
    side: str = "left"

    @property
    def center(self) -> np.ndarray:
        return np.array([self.x, self.y])

    def rotation(self) -> np.ndarray:
        """R(alpha): foot coordinates -> world coordinates (a planar rotation)."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        return np.array([[c, -s], [s, c]])

    def corners(self, length: float, width: float) -> np.ndarray:
        """The four corners (4, 2) of the foot rectangle, counter-clockwise [m]."""
        hl, hw = 0.5 * length, 0.5 * width
        local = np.array([[-hl, -hw], [hl, -hw], [hl, hw], [-hl, hw]])
        return self.center + local @ self.rotation().T


@dataclass(frozen=True)
class Phase:
    """A support phase: kind "ds" or "ss", the feet on the ground, its time span [s]."""

    index: int
    kind: str
    feet: tuple
    t_start: float
    t_end: float


@dataclass(frozen=True)
class Walk:
    """A timed footprint sequence (see the module docstring).

    Args:
        footprints: f_0 .. f_{n+1}.
        t_init, t_ds, t_ss, t_final: phase durations [s].
        foot_length, foot_width: foot rectangle along foot x and foot y [m].
    """

    footprints: tuple
    t_init: float = DEFAULTS["t_init"]
    t_ds: float = DEFAULTS["t_ds"]
    t_ss: float = DEFAULTS["t_ss"]
    t_final: float = DEFAULTS["t_final"]
    foot_length: float = DEFAULTS["foot_length"]
    foot_width: float = DEFAULTS["foot_width"]
    t_ss_steps: tuple | None = None
    check_overlap: bool = field(default=True, repr=False, compare=False)
    _starts: np.ndarray = field(init=False, repr=False, compare=False)
    #: (phase index, mode) -> support polygon (read-only), (index, "planes") -> the true
    #: polygon's `halfplanes`, (index, "rows") -> the same as floats: a walk is immutable
    _polygons: dict = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        if len(self.footprints) < 3:
            raise ValueError(f"a walk needs at least 3 footprints, got {len(self.footprints)}")
        for name in ("t_init", "t_ss"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("t_ds", "t_final"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        n = self.n_steps
        ss = self.single_supports
        if len(ss) != n or not all(np.isfinite(ss)) or min(ss) <= 0:
            raise ValueError(f"t_ss_steps must be {n} positive durations, got {self.t_ss_steps}")
        # phase start times: 0, then per step k: DS start, SS start; then final DS
        # (uniform steps: t_init + k t_step, exactly as the paper's timing is written)
        uniform = self.t_ss_steps is None
        starts, t0 = [0.0], self.t_init
        for k in range(1, n + 1):
            starts += [t0, t0 + self.t_ds]
            t0 = self.t_init + k * self.t_step if uniform else t0 + self.t_ds + ss[k - 1]
        starts.append(t0)
        object.__setattr__(self, "_starts", np.array(starts))
        object.__setattr__(self, "_polygons", {})
        if not self.check_overlap:
            return
        for i in range(len(self.footprints) - 1):
            a, b = (f.corners(self.foot_length, self.foot_width)
                    for f in self.footprints[i:i + 2])
            if rectangles_overlap(a, b):
                raise ValueError(f"footprints {i} and {i + 1} overlap (both are on the ground "
                                 "together in a double support)")

    # --- timing ---------------------------------------------------------------------------
    @property
    def n_steps(self) -> int:
        """Number of timed steps (forward steps plus the closing step)."""
        return len(self.footprints) - 2

    @property
    def t_step(self) -> float:
        """Nominal step duration t_ds + t_ss [s] (a step's own: `step_end` - `step_start`)."""
        return self.t_ds + self.t_ss

    @property
    def single_supports(self) -> tuple:
        """Single support duration of each step 1..n [s]."""
        if self.t_ss_steps is None:
            return (float(self.t_ss),) * self.n_steps
        return tuple(float(x) for x in self.t_ss_steps)

    @property
    def t_end_of_steps(self) -> float:
        """Time at which the last step ends and the final double support starts [s]."""
        return float(self._starts[-1])

    @property
    def duration(self) -> float:
        return self.t_end_of_steps + self.t_final

    def step_start(self, k: int) -> float:
        """Start time of step k = 1..n [s] (the touchdown of footprint f_k for k >= 2)."""
        return float(self._starts[2 * k - 1])

    def step_end(self, k: int) -> float:
        """End time of step k = 1..n [s] (the touchdown of footprint f_{k+1})."""
        return float(self._starts[2 * k + 1])

    def touchdown(self, f: int) -> float:
        """Time at which footprint f is on the ground [s] (0 for the initial feet f_0, f_1)."""
        return 0.0 if f <= 1 else float(self._starts[2 * f - 1])

    def with_plan(self, centers: dict | None = None, t_ss_steps=None,
                  yaws: dict | None = None) -> Walk:
        """This walk with some footprints moved (f -> (x, y), side kept; yaw kept unless `yaws`
        gives f -> yaw [rad]) and/or the single supports replaced: the walk as an adapting
        controller executes it (no overlap check: its own kinematic region keeps the feet
        apart)."""
        fp = list(self.footprints)
        yaws = yaws or {}
        for f in set(centers or {}) | set(yaws):
            c = (centers or {}).get(f, fp[f].center)
            fp[f] = Footprint(float(c[0]), float(c[1]), float(yaws.get(f, fp[f].yaw)),
                              fp[f].side)
        ss = self.t_ss_steps if t_ss_steps is None else tuple(float(x) for x in t_ss_steps)
        return Walk(tuple(fp), self.t_init, self.t_ds, self.t_ss, self.t_final,
                    self.foot_length, self.foot_width, ss, check_overlap=False)

    def centers(self) -> np.ndarray:
        """Footprint centres (n + 2, 2) [m]."""
        return np.array([f.center for f in self.footprints])

    def phase_index(self, t) -> np.ndarray:
        """Phase index of each time (vectorised); phases with zero length are skipped. (The
        MPC's prediction samples and the references: a phase that starts a rounding error after
        t is not in force at t here, see `phase_in_force_at`.)"""
        t = np.asarray(t, float)
        return np.searchsorted(self._starts, t, side="right") - 1

    def phase_in_force_at(self, t) -> np.ndarray:
        """The phase in force just after each time t (vectorised; a phase that starts within
        `EPS_T` after t included), at least 0: the support on which a ZMP applied from t
        stands. The plant, the violation metric and the MPC's applied sample use it."""
        t = np.asarray(t, float)
        return np.maximum(np.searchsorted(self._starts, t + EPS_T, side="right") - 1, 0)

    def phase_feet_index(self, index: int) -> tuple:
        """Indices of the footprints on the ground in a phase."""
        n = self.n_steps
        if index <= 0:
            return (0, 1)
        if index >= 2 * n + 1:
            return (n, n + 1)
        k = (index + 1) // 2
        return (k - 1, k) if index % 2 == 1 else (k,)

    def phase_feet(self, index: int) -> tuple:
        return tuple(self.footprints[i] for i in self.phase_feet_index(index))

    def phase(self, t: float) -> Phase:
        """The support phase at time t [s]."""
        i = int(self.phase_index(t))
        i = max(i, 0)
        t0 = self._starts[i]
        t1 = self._starts[i + 1] if i + 1 < len(self._starts) else np.inf
        feet = self.phase_feet(i)
        return Phase(i, "ss" if len(feet) == 1 else "ds", feet, float(t0), float(t1))

    # --- support polygons -----------------------------------------------------------------
    def polygon_of_phase(self, index: int, mode: str = "hull") -> np.ndarray:
        """CCW vertices of the support polygon of a phase.

        mode: "box" (double support approximated by the axis-aligned bounding box of both feet,
        the paper's approximation), "hull" or "true" (exact convex hull of both feet). The
        array is read-only (computed once per phase and mode).
        """
        key = (index, mode)
        v = self._polygons.get(key)
        if v is None:
            v = self._polygons[key] = self._polygon(index, mode)
            v.flags.writeable = False
        return v

    def _polygon(self, index: int, mode: str) -> np.ndarray:
        feet = self.phase_feet(index)
        corners = np.vstack([f.corners(self.foot_length, self.foot_width) for f in feet])
        if len(feet) == 1:
            return corners
        if mode == "box":
            lo, hi = corners.min(axis=0), corners.max(axis=0)
            return np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
        if mode in ("hull", "true"):
            return convex_hull(corners)
        raise ValueError(f"unknown polygon mode {mode!r}, expected 'box', 'hull' or 'true'")

    def support_polygon(self, t: float, mode: str = "hull") -> np.ndarray:
        return self.polygon_of_phase(max(int(self.phase_index(t)), 0), mode)

    def constraints(self, ts, mode: str = "box") -> Constraints:
        """ZMP constraint rows at each time in ts (K,).

        mode "box": 2 two-sided rows per time: the rotated stance rectangle of eq. (21),
        f_min <= R(alpha)^T (p - r) <= f_max, in single support; the axis-aligned box of both feet
        in double support. mode "hull": HULL_ROWS one-sided rows n p <= b (the exact hull in
        double support, the rectangle in single support), padded with inactive rows.
        """
        ts = np.atleast_1d(np.asarray(ts, float))
        return self.constraints_of_phases(np.maximum(self.phase_index(ts), 0), mode)

    def constraints_of_phases(self, idx, mode: str = "box") -> Constraints:
        """The ZMP constraint rows of `constraints` for the phases idx (K,) (e.g. a phase in
        force over a whole control sample, `phase_in_force`)."""
        idx = np.asarray(idx, int)
        K = len(idx)
        if mode == "box":
            a, lb, ub = np.zeros((K, 2, 2)), np.zeros((K, 2)), np.zeros((K, 2))
        elif mode == "hull":
            a = np.zeros((K, HULL_ROWS, 2))
            lb = np.full((K, HULL_ROWS), -INACTIVE)
            ub = np.full((K, HULL_ROWS), INACTIVE)
        else:
            raise ValueError(f"unknown constraint mode {mode!r}, expected 'box' or 'hull'")
        cache: dict = {}
        for k, i in enumerate(idx):
            if i not in cache:
                cache[i] = self._phase_rows(int(i), mode)
            a[k], lb[k], ub[k] = cache[i]
        return Constraints(a, lb, ub)

    def support_table(self, mode: str = "box") -> tuple:
        """The ZMP rows of every phase, for a lookup by time elsewhere (e.g. in C).

        Returns (starts (P,) [s], a (P, R, 2), lb (P, R), ub (P, R) [m]): phase j holds from
        starts[j]; the rows of a time t are those of the last phase with starts[j] <= t (the
        first phase before 0), as in `constraints`.
        """
        rows = [self._phase_rows(j, mode) for j in range(len(self._starts))]
        return (self._starts.copy(), np.array([r[0] for r in rows]),
                np.array([r[1] for r in rows]), np.array([r[2] for r in rows]))

    def _phase_rows(self, index: int, mode: str):
        feet = self.phase_feet(index)
        if mode == "box":
            if len(feet) == 1:
                f = feet[0]
                RT = f.rotation().T
                c = RT @ f.center
                h = np.array([0.5 * self.foot_length, 0.5 * self.foot_width])
                return RT, c - h, c + h
            v = self.polygon_of_phase(index, "box")
            return np.eye(2), v.min(axis=0), v.max(axis=0)
        v = self.polygon_of_phase(index, "hull")
        n, b = halfplanes(v)
        a = np.zeros((HULL_ROWS, 2))
        ub = np.full(HULL_ROWS, INACTIVE)
        a[: len(n)], ub[: len(n)] = n, b
        return a, np.full(HULL_ROWS, -INACTIVE), ub

    def row_attribution(self, index: int, mode: str = "box") -> tuple:
        """Which footprint each bound of a phase's ZMP rows moves with (for footprints that
        move, `workbench.mpc.adapt`): (feet, w_lo (R, F), w_hi (R, F)) with feet the phase's
        footprint indices. A bound moves with the foot whose corners attain it, half each on a
        tie (an edge of the hull from one foot to the other); inactive bounds move with none.
        A shift d_f of footprint f moves a row's upper bound by ``w_hi[r, f] (a_r . d_f)``
        (exactly while the same corners attain it)."""
        feet = self.phase_feet_index(index)
        a, lb, ub = self._phase_rows(index, mode)
        vals = np.stack([self.footprints[f].corners(self.foot_length, self.foot_width) @ a.T
                         for f in feet])  # (F, 4, R)
        w = []
        for ext, bound in ((vals.min(axis=1), lb), (vals.max(axis=1), ub)):
            best = ext.min(axis=0) if bound is lb else ext.max(axis=0)
            hit = (np.abs(ext - best) <= 1e-9).T.astype(float)  # (R, F)
            hit /= hit.sum(axis=1, keepdims=True)
            hit[np.abs(bound) >= INACTIVE] = 0.0
            w.append(hit)
        return feet, w[0], w[1]

    def phase_starts(self) -> np.ndarray:
        """Start time of every phase (2n + 2,) [s] (a copy; phase 0 also holds before 0)."""
        return self._starts.copy()

    def phase_in_force(self, t0: float, t1: float, eps: float = EPS_T) -> int:
        """The phase whose support holds over all of [t0, t1] [s]: the phase at t0
        (`phase_in_force_at`) when no phase starts strictly inside (more than eps [s] from
        either end), else the first single support among the phases of the span (its foot
        stands in the double supports before and after it: a liftoff inside the span gives the
        single support that follows, a touchdown the one it ends); the phase at t0 when the
        span has no single support."""
        i = int(self.phase_in_force_at(t0))
        st = self._starts
        js = np.flatnonzero((st > t0 + eps) & (st < t1 - eps)).tolist()
        if not js:
            return i
        for j in [i] + js:
            if len(self.phase_feet_index(j)) == 1 and (j + 1 >= len(st) or st[j + 1] > st[j]):
                return j
        return i

    def true_planes(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        """The `halfplanes` of a phase's true support polygon (computed once)."""
        planes = self._polygons.get((index, "planes"))
        if planes is None:
            planes = self._polygons[index, "planes"] = \
                halfplanes(self.polygon_of_phase(index, "true"))
        return planes

    def apply_zmp(self, index: int, p) -> tuple[tuple, bool]:
        """The centre of pressure the soles of a phase can apply for a commanded ZMP p (an
        (x, y) pair) [m]: p itself inside the true support polygon (within `INSIDE_TOL` of
        every edge line), else its nearest point on the polygon (`project_onto`); and whether
        it was saturated (projected). Python floats, for the plant's loop."""
        rows = self._polygons.get((index, "rows"))
        if rows is None:
            n, b = self.true_planes(index)
            rows = self._polygons[index, "rows"] = tuple(zip(n[:, 0].tolist(),
                                                             n[:, 1].tolist(), b.tolist()))
        px, py = p
        tol = INSIDE_TOL
        for nx, ny, b in rows:
            if nx * px + ny * py - b > tol:
                break
        else:
            return (px, py), False
        q = project_onto(np.array([[px, py]]), self.polygon_of_phase(index, "true"),
                         self.true_planes(index))[0]
        return (float(q[0]), float(q[1])), True

    def violation(self, ts, p) -> np.ndarray:
        """Distance [m] of ZMPs p (K, 2) outside the true support polygon at times ts (K,)."""
        ts = np.atleast_1d(np.asarray(ts, float))
        p = np.atleast_2d(p)
        out = np.zeros(len(ts))
        for a, b, i in _runs(self.phase_in_force_at(ts)):
            v = self.polygon_of_phase(i, "true")
            out[a:b] = distance_outside(p[a:b], v, self.true_planes(i))
        return out

    def bounds_of_true_polygon(self, ts) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounds (lo, hi), each (K, 2), of the true support polygon at ts."""
        idx = self.phase_in_force_at(np.atleast_1d(ts))
        lo, hi = np.zeros((len(idx), 2)), np.zeros((len(idx), 2))
        for a, b, i in _runs(idx):
            v = self.polygon_of_phase(i, "true")
            lo[a:b], hi[a:b] = v.min(axis=0), v.max(axis=0)
        return lo, hi


def _runs(idx: np.ndarray) -> list[tuple[int, int, int]]:
    """(start, end, value) of the runs of equal values of idx (1-D): the ticks of one phase,
    contiguous in a time series."""
    if len(idx) == 0:
        return []
    cut = np.flatnonzero(np.diff(idx)) + 1
    starts = np.concatenate([[0], cut])
    ends = np.concatenate([cut, [len(idx)]])
    return list(zip(starts.tolist(), ends.tolist(), idx[starts].tolist()))


def _other(side: str) -> str:
    return "right" if side == "left" else "left"


def turning_walk(
    n_steps: int = DEFAULTS["n_steps"],
    stride: float = DEFAULTS["stride"],
    lateral: float = DEFAULTS["lateral"],
    yaw_per_step: float = 0.0,
    first: str = "left",
    **timing,
) -> Walk:
    """A walk of `n_steps` forward steps along an arc, then a closing step (feet together).

    The path point of footprint k is advanced by `stride` [m] along the heading, the heading turns
    by `yaw_per_step` [rad] per step; feet sit `lateral`/2 [m] on either side of the path.
    With yaw_per_step = 0 this is the straight walk of docs/scenarios.md.
    """
    if n_steps < 1:
        raise ValueError(f"n_steps must be >= 1, got {n_steps}")
    if first not in ("left", "right"):
        raise ValueError(f"first must be 'left' or 'right', got {first!r}")
    half = 0.5 * lateral
    path, heading = [np.zeros(2)], [0.0]
    for k in range(1, n_steps + 1):
        th = k * yaw_per_step
        path.append(path[-1] + stride * np.array([np.cos(th), np.sin(th)]))
        heading.append(th)

    def place(s, th, side):
        sign = 1.0 if side == "left" else -1.0
        c = s + sign * half * np.array([-np.sin(th), np.cos(th)])
        return Footprint(float(c[0]), float(c[1]), float(th), side)

    feet = [place(path[0], 0.0, _other(first))]
    side = first
    for k in range(n_steps + 1):
        feet.append(place(path[k], heading[k], side))
        side = _other(side)
    feet.append(place(path[n_steps], heading[n_steps], side))
    return Walk(tuple(feet), **timing)


def straight_walk(n_steps: int = DEFAULTS["n_steps"], stride: float = DEFAULTS["stride"],
                  lateral: float = DEFAULTS["lateral"], **kw) -> Walk:
    """The straight forward walk "paper-forward" of docs/scenarios.md (defaults)."""
    return turning_walk(n_steps, stride, lateral, 0.0, **kw)
