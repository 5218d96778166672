"""The capture limit: the largest push any controller could recover from (issue 20).

A linear program over the ZMP trajectory, the footprints and, by enumeration, the touchdown
time of the first step, on the CP dynamics xi' = omega (xi - p) (eqs. 7-8): after a COM
velocity push of v [m/s] along the unit vector u at t = 0 the CP is xi_0 + v u / omega (xi_0 the
CP before it). The ZMP lies in the support in force; one ZMP per support phase loses nothing
(over a phase the CP moves by a positive weighting of the ZMP, and the weighted mean of points
of a convex set is one of them), so the program is exact in continuous time, with the CP at the
phase boundaries by the exact flow:

* a single support: the sole, an axis-aligned rectangle of half sizes ``half`` about the
  foot's centre;
* a double support: the axis-aligned bounding box of both soles. It contains their convex
  hull (the true support), so the program is a relaxation and its optimum an upper bound of
  what any controller can recover from on that support. Per axis the box is linear in the
  footprints once the sign of their offset is known: a sign the footprint's box fixes is
  used, an open one is enumerated (one program per sign case).

The support timeline: an optional double support on the stance foot and the foot that is
about to lift (a push in double support, until ``t_liftoff``), the stance foot (footprint 0,
at ``stance``) until the first touchdown T, then for footprint k = 1..N: a double support on
k - 1 and k of ``t_ds`` from its touchdown T + (k - 1) ``t_step``, then k alone. Footprint k
lies in the box ``lo_k <= c_k - c_{k-1} <= hi_k`` (world axes: the caller turns the kinematic
region into it; lo = hi pins a footprint). Captured: when the last support starts, the CP
lies in it, where a ZMP under it holds it for ever (a CP outside it then never comes back: the
ZMP stays in the support and the CP diverges from it). For each number of steps and each T of
``t_touchdown`` the program maximises v (scipy's HiGHS); the limit is the largest of them (a
maximum over the candidates T: as fine as their grid).

Closed forms (the tests): one sole, no step, the CP at the sole's centre: v_max = omega half
along an axis (the CP may start at most at the sole's edge; with the ZMP on that edge it
stays); two soles side by side in double support: the same with the outer edge of the pair;
one step: v = omega (a + hi exp(-omega T)).

A function of the model layer, numpy and scipy only; `workbench.sim.capture` derives its
inputs from a design and a push.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

#: the largest push the program looks for [m/s] (keeps it bounded)
V_CAP = 20.0


@dataclass(frozen=True)
class CaptureLimit:
    """v [m/s] (0 when not even the unpushed state is capturable), the touchdown T [s] that
    attains it (None without steps), the footprints (N, 2) [m]."""

    v: float
    t_touchdown: float | None
    footprints: np.ndarray


@dataclass(frozen=True)
class _Case:
    """One program: the walk's numbers, N steps, the first touchdown T, the sign per step and
    axis of c_k - c_{k-1} assumed for the double support's box (+1, -1)."""

    omega: float
    xi0: np.ndarray
    u: np.ndarray
    stance: np.ndarray
    lifting: np.ndarray | None
    t_liftoff: float
    half: np.ndarray
    boxes: list
    T: float
    t_step: float
    t_ds: float
    signs: tuple


def _timeline(c: _Case) -> list[tuple[float, float, tuple]]:
    """(start, end, feet) of the supports from the push on; feet index the footprints (-1:
    the lifting foot, 0: the stance foot, k: footprint k)."""
    N = len(c.boxes)
    out = []
    t = 0.0
    first_td = c.T if N else np.inf
    if c.lifting is not None and c.t_liftoff > 0.0:
        out.append((0.0, min(c.t_liftoff, first_td), (-1, 0)))
        t = min(c.t_liftoff, first_td)
    if N == 0:
        out.append((t, np.inf, (0,)))
    else:
        out.append((t, c.T, (0,)))
    for k in range(1, N + 1):  # (none without steps)
        land = c.T + (k - 1) * c.t_step
        nxt = c.T + k * c.t_step if k < N else np.inf
        out.append((land, min(land + c.t_ds, nxt), (k - 1, k)))
        out.append((min(land + c.t_ds, nxt), nxt, (k,)))
    return [s for s in out if s[1] > s[0]]


def _solve(c: _Case):
    """(v, footprints (N, 2)) of one program, or None when it is infeasible."""
    from scipy.optimize import linprog
    from scipy.sparse import csr_matrix

    N = len(c.boxes)
    timeline = _timeline(c)
    *held, last = timeline                     # the last support holds for ever
    nv = 1 + 2 * len(held) + 2 * N             # v, p_i (x, y) per phase, c_k (x, y)
    A, b = [], []

    def row(expr_c, expr_A, ax, hi=None, lo=None):
        """lo <= expr_c[ax] + expr_A[ax] x <= hi."""
        if hi is not None:
            A.append(expr_A[ax]), b.append(hi - expr_c[ax])
        if lo is not None:
            A.append(-expr_A[ax]), b.append(expr_c[ax] - lo)

    def foot(k):
        """(const, coef) of the centre of footprint k."""
        C = np.zeros((2, nv))
        if k == -1:
            return np.asarray(c.lifting, float), C
        if k == 0:
            return np.asarray(c.stance, float), C
        C[0, 1 + 2 * len(held) + 2 * (k - 1)] = C[1, 2 + 2 * len(held) + 2 * (k - 1)] = 1.0
        return np.zeros(2), C

    def sign(j, k, ax):
        """The sign of c_k - c_j along ax (fixed feet: their offset; else the case's)."""
        if j < 1 and k < 1:
            return 1.0 if foot(k)[0][ax] - foot(j)[0][ax] >= 0 else -1.0
        return c.signs[k - 1][ax]

    def inside(expr_c, expr_A, feet):
        """expr (an affine point) in the support of `feet`: a sole, or both soles' box."""
        for ax in range(2):
            if len(feet) == 1:
                fc, fC = foot(feet[0])
                row(expr_c - fc, expr_A - fC, ax, hi=c.half[ax], lo=-c.half[ax])
                continue
            lo_k, hi_k = (feet[0], feet[1]) if sign(*feet, ax) > 0 else (feet[1], feet[0])
            lc, lC = foot(lo_k)
            hc, hC = foot(hi_k)
            row(expr_c - lc, expr_A - lC, ax, lo=-c.half[ax])  # >= the lower sole's edge
            row(expr_c - hc, expr_A - hC, ax, hi=c.half[ax])   # <= the upper sole's edge

    const = np.asarray(c.xi0, float).copy()
    coef = np.zeros((2, nv))
    coef[:, 0] = np.asarray(c.u, float) / c.omega
    for i, (t0, t1, feet) in enumerate(held):
        # one ZMP per support phase loses nothing: over a phase the CP moves by a positive
        # weighting of the ZMP, and the weighted mean of points of a convex set is one of them
        P = np.zeros((2, nv))
        P[0, 1 + 2 * i] = P[1, 2 + 2 * i] = 1.0
        inside(np.zeros(2), P, feet)
        a = np.exp(c.omega * (t1 - t0))
        const, coef = a * const, a * coef + (1 - a) * P   # the CP at the phase's end
    inside(const, coef, last[2])                        # captured by the support that stays
    for k in range(1, N + 1):
        c1, C1 = foot(k)
        c0, C0 = foot(k - 1)
        lo, hi = (np.array(v, float) for v in c.boxes[k - 1])
        for ax in range(2):  # the box, narrowed to the case's sign of the offset (0: none)
            s = c.signs[k - 1][ax]
            row(c1 - c0, C1 - C0, ax, hi=min(hi[ax], 0.0) if s < 0 else hi[ax],
                lo=max(lo[ax], 0.0) if s > 0 else lo[ax])
    cost = np.zeros(nv)
    cost[0] = -1.0
    bounds = [(0.0, V_CAP)] + [(None, None)] * (nv - 1)
    res = linprog(cost, A_ub=csr_matrix(np.array(A)), b_ub=np.array(b), bounds=bounds,
                  method="highs")
    if res.status != 0:
        return None
    return float(res.x[0]), res.x[1 + 2 * len(held):].reshape(N, 2)


def _sign_cases(boxes: list) -> list[tuple]:
    """Every sign assignment per step and axis that the boxes leave open (a box within
    [0, inf) or (-inf, 0] on an axis fixes that sign)."""
    options = []
    for lo, hi in boxes:
        per_axis = []
        for ax in range(2):
            if lo[ax] >= 0.0:
                per_axis.append((1.0,))
            elif hi[ax] <= 0.0:
                per_axis.append((-1.0,))
            else:
                per_axis.append((1.0, -1.0))
        options.append(list(itertools.product(*per_axis)))
    return list(itertools.product(*options)) if options else [()]


def capture_limit(omega: float, xi0, u, stance, half, boxes=(), t_touchdown=(0.0,),
                  t_step: float = 0.9, t_ds: float = 0.0, lifting=None,
                  t_liftoff: float = 0.0) -> CaptureLimit:
    """The capture limit (module docstring), captured within at most len(``boxes``) steps
    (the best of 1, 2, ... steps: the first is taken; none without ``boxes``).

    Args:
        omega: sqrt(g / z_com) [1/s].
        xi0: the CP just before the push (2,) [m]; u: the push's unit direction (2,).
        stance: the centre of the stance sole (2,) [m]; half: the sole's half sizes (2,) [m].
        boxes: per step (lo (2,), hi (2,)) of c_k - c_{k-1} [m].
        t_touchdown: the candidate touchdown times of the first step after the push [s].
        t_step: the time between later touchdowns [s]; t_ds: each touchdown's double support
            [s] (0: the new foot takes over at once).
        lifting, t_liftoff: a push in double support: the centre (2,) [m] of the foot that
            lifts at t_liftoff [s] after the push (None: the push is in single support).

    Returns:
        the largest v [m/s] over the candidates, with its touchdown and footprints.
    """
    best = CaptureLimit(0.0, None, np.zeros((0, 2)))
    boxes = list(boxes)
    base = dict(omega=omega, xi0=np.asarray(xi0, float), u=np.asarray(u, float),
                stance=np.asarray(stance, float),
                lifting=None if lifting is None else np.asarray(lifting, float),
                t_liftoff=float(t_liftoff), half=np.asarray(half, float), t_step=t_step,
                t_ds=t_ds)
    # the first step is taken (the swing foot lands within the timing window), later ones
    # may be: captured after N steps, 1 <= N <= len(boxes)
    for N in range(1 if boxes else 0, len(boxes) + 1):
        for T in (t_touchdown if N else (None,)):
            # (without a double support of the footprints no sign matters: 0, no case)
            cases = _sign_cases(boxes[:N]) if t_ds > 0.0 else [((0.0, 0.0),) * N]
            for signs in cases:
                out = _solve(_Case(boxes=boxes[:N], T=T or 0.0, signs=signs, **base))
                if out is not None and out[0] > best.v + 1e-12:
                    best = CaptureLimit(out[0], None if T is None else float(T), out[1])
    return best

