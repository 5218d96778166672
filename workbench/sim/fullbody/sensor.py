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
        p0 = np.array(p0, float)
        self._hist = deque([p0.copy()] * (round(delay / dt) + 1), maxlen=round(delay / dt) + 1)
        self._period_n = max(1, round(period / dt))
        self._noise = noise
        self._rng = np.random.default_rng(seed)
        self._alpha = 1.0 - math.exp(-2 * math.pi * filter_hz * dt) if filter_hz > 0 else 1.0
        self._held = p0.copy()
        self._tick = 0
        self.value = p0.copy()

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
        self._hist.append(zmp if np.all(np.isfinite(zmp)) else self._hist[-1])
        if self._tick % self._period_n == 0:
            self._held = self._hist[0] + (self._rng.normal(0.0, self._noise, 2)
                                          if self._noise > 0 else 0.0)
        self._tick += 1
        self.value = self.value + self._alpha * (self._held - self.value)
        return self.value
