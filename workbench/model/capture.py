"""The capture limit: the largest push any controller could recover from (issue 20).

A linear program over the ZMP trajectory, the footprints and, by enumeration, the touchdown
time of the first step, on the CP dynamics xi' = omega (xi - p) (eqs. 7-8): after a COM
velocity push of v [m/s] along the unit vector u at t = 0 the CP is xi_0 + v u / omega (xi_0 the
CP before it). The ZMP is constant on samples of ``dt`` and lies in the sole in force (an
axis-aligned rectangle of half sizes ``half`` about the foot's centre; the stance foot until the
first touchdown T, footprint k from T + (k - 1) ``t_step`` on; no double support: the next foot
takes over at once, which narrows what is possible a little, the double support's hull being
wider than either sole). Footprint k lies in the box
``lo_k <= c_k - c_{k-1} <= hi_k`` (world axes: the caller turns the kinematic region into it).
Captured: at the end of the horizon (``t_hold`` after the last touchdown) the CP lies in the last
sole, where a ZMP under it holds it for ever. For each number of steps and each T of
``t_touchdown`` the program maximises v (scipy's HiGHS); the limit is the largest of them.
On design C's walk (4 steps, the push at 2.3 s, the default region, T from 0.1 s after the push
to 0.4 s after the planned touchdown, the first step taken, three at most, the soles of
model.foot_length x model.foot_width) it gives 1.12 m/s outward and 0.296 inward (issue 20
quotes 1.09 / 0.305 from a formulation with the double support's hull and its own
assumptions; not reconciled yet). Without the double support's hull it is not an upper bound:
location_timing survives 0.30 m/s inward on that walk (benchmarks/bench_adapt_ladder.py).

Closed form (the test): one sole, no step, the CP at the sole's centre: v_max = omega half·|u|
along an axis (the CP may start at most at the sole's edge; with the ZMP on that edge it stays).

Not wired into the step-adaptation report yet (issue 20: each design's boundary as a fraction of
its limit): a function of the model layer, numpy and scipy only.
"""

from __future__ import annotations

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


def _solve(omega, xi0, u, stance, half, boxes, T, t_step, t_hold, dt):
    from scipy.optimize import linprog

    N = len(boxes)
    lands = [T + k * t_step for k in range(N)]
    t_end = (lands[-1] if N else 0.0) + t_hold
    n = max(int(np.ceil(t_end / dt - 1e-9)), 1)
    nv = 1 + 2 * n + 2 * N                     # v, p_j (x, y), c_k (x, y)
    a = np.exp(omega * dt)
    const = np.asarray(xi0, float).copy()
    coef = np.zeros((2, nv))
    coef[:, 0] = np.asarray(u, float) / omega
    A, b = [], []

    def box(expr_c, expr_A, lo, hi):
        """lo <= expr <= hi, expr = expr_c + expr_A x, per axis."""
        for ax in range(2):
            A.append(expr_A[ax]), b.append(hi[ax] - expr_c[ax])
            A.append(-expr_A[ax]), b.append(expr_c[ax] - lo[ax])

    def foot(k):
        """(const, coef) of the centre of footprint k (0: the stance foot)."""
        c, C = np.zeros(2), np.zeros((2, nv))
        if k == 0:
            c = np.asarray(stance, float)
        else:
            C[0, 1 + 2 * n + 2 * (k - 1)] = C[1, 2 + 2 * n + 2 * (k - 1)] = 1.0
        return c, C

    h = np.asarray(half, float)
    for j in range(n):
        k = int(np.searchsorted(lands, j * dt + 1e-12, side="right"))  # the foot in force
        P = np.zeros((2, nv))
        P[0, 1 + 2 * j] = P[1, 2 + 2 * j] = 1.0
        fc, fC = foot(k)
        box(-fc, P - fC, -h, h)
        const, coef = a * const, a * coef + (1 - a) * P   # xi_{j+1}
    fc, fC = foot(N)
    box(const - fc, coef - fC, -h, h)                   # captured in the last sole
    for k in range(1, N + 1):
        c1, C1 = foot(k)
        c0, C0 = foot(k - 1)
        box(c1 - c0, C1 - C0, boxes[k - 1][0], boxes[k - 1][1])
    cost = np.zeros(nv)
    cost[0] = -1.0
    bounds = [(0.0, V_CAP)] + [(None, None)] * (nv - 1)
    res = linprog(cost, A_ub=np.array(A), b_ub=np.array(b), bounds=bounds, method="highs")
    if res.status != 0:
        return None
    return float(res.x[0]), res.x[1 + 2 * n:].reshape(N, 2)


def capture_limit(omega: float, xi0, u, stance, half, boxes=(), t_touchdown=(0.0,),
                  t_step: float = 0.9, t_hold: float = 1.0, dt: float = 0.01) -> CaptureLimit:
    """The capture limit (module docstring), captured within at most len(``boxes``) steps
    (the best of 1, 2, ... steps: the first is taken; none without ``boxes``). ``boxes``: per step (lo (2,), hi (2,)) of c_k - c_{k-1}
    [m]; ``t_touchdown``: the candidate touchdown times of the first step after the push [s];
    ``t_step``: the time between later touchdowns [s]."""
    best = CaptureLimit(0.0, None, np.zeros((0, 2)))
    # the first step is taken (the swing foot lands within the timing window), later ones
    # may be: captured after N steps, 1 <= N <= len(boxes)
    for N in range(1 if len(boxes) else 0, len(boxes) + 1):
        for T in (t_touchdown if N else (None,)):
            out = _solve(omega, xi0, u, stance, half, list(boxes[:N]), T or 0.0, t_step,
                         t_hold, dt)
            if out is not None and out[0] > best.v + 1e-12:
                best = CaptureLimit(out[0], None if T is None else float(T), out[1])
    return best
