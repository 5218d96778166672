"""The measured ZMP as the controller sees it."""

from __future__ import annotations

import math
from collections import deque

import numpy as np


class ZMPSensor:
    """ZMP sensor model, one `update` a tick: delay, sample and hold, noise, first-order
    low-pass.

    Args:
        p0: (2,) initial ZMP [m] (the history, the held sample and the filter start there).
        dt: tick [s].
        delay: sensor delay [s] (rounded to ticks).
        period: sampling period [s] (rounded to ticks, at least one).
        noise: std of the white noise added to each sample, per axis [m].
        filter_hz: cut-off of the low-pass [Hz] (0 = none).
        seed: seed of the noise.
    """

    def __init__(self, p0, dt: float, delay: float = 0.0, period: float = 0.0,
                 noise: float = 0.0, filter_hz: float = 0.0, seed: int = 0):
        p0 = (float(p0[0]), float(p0[1]))
        self._hist = deque([p0] * (round(delay / dt) + 1), maxlen=round(delay / dt) + 1)
        self._period_n = max(1, round(period / dt))
        self._noise = noise
        self._rng = np.random.default_rng(seed)
        self._alpha = 1.0 - math.exp(-2 * math.pi * filter_hz * dt) if filter_hz > 0 else 1.0
        self._held = p0
        self._tick = 0
        self._v = p0

    @classmethod
    def from_options(cls, opts: dict, p0, dt: float) -> ZMPSensor:
        """The sensor of a run's options (``zmp_delay_ms``, ``zmp_period_ms``, ``zmp_noise_mm``,
        ``zmp_filter_hz``, ``seed``)."""
        return cls(p0, dt, delay=opts["zmp_delay_ms"] * 1e-3, period=opts["zmp_period_ms"] * 1e-3,
                   noise=opts["zmp_noise_mm"] * 1e-3, filter_hz=opts["zmp_filter_hz"],
                   seed=int(opts["seed"]))

    def update(self, zmp) -> np.ndarray:
        """Feed this tick's true ZMP (2,) [m] (NaN without contact: the last finite one is
        kept); returns the filtered measurement (2,) [m]."""
        self.update_xy(float(zmp[0]), float(zmp[1]))
        return self.value

    def update_xy(self, x: float, y: float) -> tuple[float, float]:
        """`update` on floats (the per-tick form); returns the measurement (x, y) [m]."""
        hist = self._hist
        hist.append((x, y) if math.isfinite(x) and math.isfinite(y) else hist[-1])
        if self._tick % self._period_n == 0:
            hx, hy = hist[0]
            if self._noise > 0:
                n = self._rng.normal(0.0, self._noise, 2)
                hx, hy = float(hx + n[0]), float(hy + n[1])
            self._held = (hx, hy)
        self._tick += 1
        hx, hy = self._held
        vx, vy = self._v
        a = self._alpha
        self._v = v = (vx + a * (hx - vx), vy + a * (hy - vy))
        return v

    @property
    def value(self) -> np.ndarray:
        """The last measurement (2,) [m]."""
        return np.array(self._v)
