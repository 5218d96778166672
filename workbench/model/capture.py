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
k - 1 and k of ``t_ds`` from its touchdown T + (k - 1) ``t_step``, then k alone (the walk's
last footprint: both for ever, ``final_ds``). Footprint k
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
    final_ds: bool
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
        if k == N and c.final_ds:  # the walk ends standing on both feet
            out.append((land, np.inf, (k - 1, k)))
            break
        nxt = c.T + k * c.t_step if k < N else np.inf
        out.append((land, min(land + c.t_ds, nxt), (k - 1, k)))
        out.append((min(land + c.t_ds, nxt), nxt, (k,)))
    return [s for s in out if s[1] > s[0]]


class _Program:
    """The rows A x <= b of one program in x = (v, p_i (x, y) per held phase, c_k (x, y))."""

    def __init__(self, c: _Case, n_held: int):
        self.c, self.n_held = c, n_held
        self.nv = 1 + 2 * n_held + 2 * len(c.boxes)
        self.A, self.b = [], []

    def row(self, expr_c, expr_A, ax, hi=None, lo=None) -> None:
        """lo <= expr_c[ax] + expr_A[ax] x <= hi."""
        if hi is not None:
            self.A.append(expr_A[ax]), self.b.append(hi - expr_c[ax])
        if lo is not None:
            self.A.append(-expr_A[ax]), self.b.append(expr_c[ax] - lo)

    def foot(self, k: int):
        """(const, coef) of the centre of footprint k."""
        C = np.zeros((2, self.nv))
        if k == -1:
            return np.asarray(self.c.lifting, float), C
        if k == 0:
            return np.asarray(self.c.stance, float), C
        j = 1 + 2 * self.n_held + 2 * (k - 1)
        C[0, j] = C[1, j + 1] = 1.0
        return np.zeros(2), C

    def sign(self, j: int, k: int, ax: int) -> float:
        """The sign of c_k - c_j along ax (fixed feet: their offset; else the case's, 0 when
        left open)."""
        if j < 1 and k < 1:
            return 1.0 if self.foot(k)[0][ax] - self.foot(j)[0][ax] >= 0 else -1.0
        return self.c.signs[k - 1][ax]

    def inside(self, expr_c, expr_A, feet: tuple) -> None:
        """expr (an affine point) in the support of `feet`: a sole, or both soles' box."""
        h = self.c.half
        for ax in range(2):
            if len(feet) == 1:
                fc, fC = self.foot(feet[0])
                self.row(expr_c - fc, expr_A - fC, ax, hi=h[ax], lo=-h[ax])
                continue
            sg = self.sign(*feet, ax)
            if sg == 0.0:  # open: the box of every place footprint k may take (a superset)
                fc, fC = self.foot(feet[0])
                lo, hi = self.c.boxes[feet[1] - 1][0][ax], self.c.boxes[feet[1] - 1][1][ax]
                self.row(expr_c - fc, expr_A - fC, ax, lo=-h[ax] + min(lo, 0.0),
                         hi=h[ax] + max(hi, 0.0))
                continue
            lo_k, hi_k = (feet[0], feet[1]) if sg > 0 else (feet[1], feet[0])
            lc, lC = self.foot(lo_k)
            hc, hC = self.foot(hi_k)
            self.row(expr_c - lc, expr_A - lC, ax, lo=-h[ax])  # >= the lower sole's edge
            self.row(expr_c - hc, expr_A - hC, ax, hi=h[ax])   # <= the upper sole's edge

    def footprint_boxes(self) -> None:
        """Each footprint in its box, narrowed to the case's sign of its offset (0: none)."""
        for k in range(1, len(self.c.boxes) + 1):
            c1, C1 = self.foot(k)
            c0, C0 = self.foot(k - 1)
            lo, hi = (np.array(v, float) for v in self.c.boxes[k - 1])
            for ax in range(2):
                s = self.c.signs[k - 1][ax]
                self.row(c1 - c0, C1 - C0, ax, hi=min(hi[ax], 0.0) if s < 0 else hi[ax],
                         lo=max(lo[ax], 0.0) if s > 0 else lo[ax])


def _solve(c: _Case):
    """(v, footprints (N, 2)) of one program, or None when it is infeasible."""
    from scipy.optimize import linprog
    from scipy.sparse import csr_matrix

    *held, last = _timeline(c)                 # the last support holds for ever
    pr = _Program(c, len(held))
    const = np.asarray(c.xi0, float).copy()
    coef = np.zeros((2, pr.nv))
    coef[:, 0] = np.asarray(c.u, float) / c.omega
    for i, (t0, t1, feet) in enumerate(held):
        # one ZMP per support phase loses nothing: over a phase the CP moves by a positive
        # weighting of the ZMP, and the weighted mean of points of a convex set is one of them
        P = np.zeros((2, pr.nv))
        P[0, 1 + 2 * i] = P[1, 2 + 2 * i] = 1.0
        pr.inside(np.zeros(2), P, feet)
        a = np.exp(c.omega * (t1 - t0))
        const, coef = a * const, a * coef + (1 - a) * P   # the CP at the phase's end
    pr.inside(const, coef, last[2])                     # captured by the support that stays
    pr.footprint_boxes()
    cost = np.zeros(pr.nv)
    cost[0] = -1.0
    bounds = [(0.0, V_CAP)] + [(None, None)] * (pr.nv - 1)
    res = linprog(cost, A_ub=csr_matrix(np.array(pr.A)), b_ub=np.array(pr.b), bounds=bounds,
                  method="highs")
    if res.status != 0:
        return None
    return float(res.x[0]), res.x[1 + 2 * len(held):].reshape(len(c.boxes), 2)


#: steps whose open signs are enumerated; later ones take the superset of sign 0
SIGN_STEPS = 3


def _sign_cases(boxes: list) -> list[tuple]:
    """Every sign assignment per step and axis that the boxes leave open (a box within
    [0, inf) or (-inf, 0] on an axis fixes that sign), for the first `SIGN_STEPS` steps; an
    open sign of a later step stays 0 (its double support: the box of every place the
    footprint may take, a superset)."""
    options = []
    for k, (lo, hi) in enumerate(boxes):
        per_axis = []
        for ax in range(2):
            if lo[ax] >= 0.0:
                per_axis.append((1.0,))
            elif hi[ax] <= 0.0:
                per_axis.append((-1.0,))
            else:
                per_axis.append((1.0, -1.0) if k < SIGN_STEPS else (0.0,))
        options.append(list(itertools.product(*per_axis)))
    return list(itertools.product(*options)) if options else [()]


def capture_limit(omega: float, xi0, u, stance, half, boxes=(), t_touchdown=(0.0,),
                  t_step: float = 0.9, t_ds: float = 0.0, lifting=None,
                  t_liftoff: float = 0.0, final_ds: bool = False) -> CaptureLimit:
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
        final_ds: the last footprint ends the walk: it and the one before stand for ever
            (captured in their double support), for the program with all the steps.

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
    n_all = len(boxes)
    # the first step is taken (the swing foot lands within the timing window), later ones
    # may be: captured after N steps, 1 <= N <= len(boxes)
    for N in range(1 if boxes else 0, len(boxes) + 1):
        for T in (t_touchdown if N else (None,)):
            fin = final_ds and N == n_all
            # (without a double support of the footprints no sign matters: 0, no case)
            cases = _sign_cases(boxes[:N]) if t_ds > 0.0 or fin else [((0.0, 0.0),) * N]
            for signs in cases:
                out = _solve(_Case(boxes=boxes[:N], T=T or 0.0, signs=signs, final_ds=fin,
                                   **base))
                if out is not None and out[0] > best.v + 1e-12:
                    best = CaptureLimit(out[0], None if T is None else float(T), out[1])
    return best

