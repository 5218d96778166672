"""Capture-point reference from footprints (Sec. 3.5, eq. 22).

The reference ZMP is piecewise constant over *segments*: segment 0 is the initial double support,
segment k = 1..n is step k (its double and single support) with the ZMP at the centre of the
stance foot f_k, segment n+1 is the final stance with the ZMP at the feet midpoint.

At a time in segment j the reference previews the current segment and the ``preview`` next ones
(3 in the paper, or all). The last previewed segment is treated as a stop: its CP stays at its
own ZMP point. Backwards from there (Sec. 3.5)

    xi_ini,i = p_i + (xi_eos,i - p_i) e^{-omega T_i},      xi_eos,i-1 = xi_ini,i

and inside segment i, xi(t) = p_i + e^{omega (t - t_i)} (xi_ini,i - p_i)  (eq. 22).
In segment 0 the ZMP p_0 is chosen so that the CP starts exactly at the rest point (the COM at
rest between the initial feet):  p_0 = (xi_rest - e^{-omega T_0} xi_eos,0) / (1 - e^{-omega T_0}).
"""

from __future__ import annotations

import numpy as np

from .walk import Walk


class CPReference:
    """CP reference of a walk, evaluated at arbitrary (non-uniform) times.

    Args:
        walk: the footprints and timing.
        omega: LIPM natural frequency [1/s].
        preview: number of next segments previewed (3 in the paper), or "all".
    """

    def __init__(self, walk: Walk, omega: float, preview: int | str = 3):
        if preview != "all" and (not isinstance(preview, int) or preview < 1):
            raise ValueError(f"preview must be a positive integer or 'all', got {preview!r}")
        self.walk, self.omega, self.preview = walk, float(omega), preview
        n = walk.n_steps
        f = walk.footprints
        self.n_segments = n + 2
        self.seg_start = np.array([0.0] + [walk.step_start(k) for k in range(1, n + 1)]
                                  + [walk.t_end_of_steps])
        self.seg_len = np.diff(np.append(self.seg_start, np.inf))
        self.rest = 0.5 * (f[0].center + f[1].center)
        zmp = np.zeros((n + 2, 2))
        zmp[1 : n + 1] = [f[k].center for k in range(1, n + 1)]
        zmp[n + 1] = 0.5 * (f[n].center + f[n + 1].center)
        self._last = np.array([self._window_end(j) for j in range(n + 2)], dtype=int)
        self._zmp, self._xi_ini = self._windows(zmp, self.rest)
        self._coef = None

    def _window_end(self, j: int) -> int:
        n1 = self.n_segments - 1
        return n1 if self.preview == "all" else min(j + self.preview, n1)

    def _windows(self, zmp: np.ndarray, rest: np.ndarray):
        """The ZMP points and xi_ini of every window start j, (n+2, n+2, D) each, from the
        segments' ZMP points (n+2, D) and the rest point (D,): D = 2 for coordinates, or the
        number of footprints for the coefficients of the linear map (`jacobian`)."""
        zmp = np.repeat(zmp[None], self.n_segments, axis=0)
        xi_ini = np.zeros_like(zmp)
        for j in range(self.n_segments):
            last, p, x = self._last[j], zmp[j], xi_ini[j]
            x[last] = p[last]
            for i in range(last - 1, max(j, 1) - 1, -1):
                decay = np.exp(-self.omega * self.seg_len[i])
                x[i] = p[i] + (x[i + 1] - p[i]) * decay
            if j == 0:
                decay = np.exp(-self.omega * self.seg_len[0])
                p[0] = (rest - decay * x[1]) / (1.0 - decay)
                x[0] = rest
            # segments after `last` (outside the preview) keep the stop point
            x[last + 1 :] = p[last]
        return zmp, xi_ini

    def segment(self, t) -> np.ndarray:
        """Segment index of each time (vectorised)."""
        i = np.searchsorted(self.seg_start, np.asarray(t, float), side="right") - 1
        return np.clip(i, 0, self.n_segments - 1)

    def _eval(self, ts, t_now, zmp=None, xi_ini=None):
        zmp = self._zmp if zmp is None else zmp
        xi_ini = self._xi_ini if xi_ini is None else xi_ini
        ts = np.atleast_1d(np.asarray(ts, float))
        j = self.segment(ts if t_now is None else np.full(ts.shape, float(t_now)))
        i = np.maximum(self.segment(ts), j)
        last = self._last[j]
        stop = i >= last
        i = np.minimum(i, last)
        p = zmp[j, i]
        dt = np.maximum(ts - self.seg_start[i], 0.0)
        growth = np.where(stop, 0.0, np.exp(self.omega * np.where(stop, 0.0, dt)))
        xi = p + growth[:, None] * (xi_ini[j, i] - p)
        return xi, p

    def jacobian(self, ts, t_now: float | None = None) -> np.ndarray:
        """The reference as a linear map of the footprint centres: J (K, n+2) with
        ``xi(ts, t_now) = J @ walk.centers()`` (the same J for x and y). The backward
        recursion of Sec. 3.5 is linear in the ZMP points, which are footprint centres (the
        final one their midpoint, the rest point too), so J depends on the timing only."""
        if self._coef is None:
            n = self.walk.n_steps
            S = np.zeros((n + 2, n + 2))
            S[np.arange(1, n + 1), np.arange(1, n + 1)] = 1.0
            S[n + 1, [n, n + 1]] = 0.5
            rest = np.zeros(n + 2)
            rest[:2] = 0.5
            self._coef = self._windows(S, rest)
        return self._eval(ts, t_now, *self._coef)[0]

    def xi(self, ts, t_now: float | None = None) -> np.ndarray:
        """Reference CP (n, 2) [m] at times ts [s].

        t_now: the time at which the reference is evaluated (its preview window is the one of
        t_now's segment), as the MPC does over its horizon; by default each time uses its own.
        """
        return self._eval(ts, t_now)[0]

    def zmp(self, ts, t_now: float | None = None) -> np.ndarray:
        """Reference ZMP (n, 2) [m] at times ts [s] (piecewise constant)."""
        return self._eval(ts, t_now)[1]

    def __repr__(self) -> str:
        return (f"CPReference(segments={self.n_segments}, omega={self.omega:.4f}, "
                f"preview={self.preview!r})")
