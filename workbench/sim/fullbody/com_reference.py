"""The COM reference (x_d, v_d) of the whole-body IK, one `update` a tick (see the package
docstring for why it is built this way)."""

from __future__ import annotations

import math

import numpy as np

from workbench.model.dynamics import lipm_discrete_xv


class _LIPMState:
    """The reference state (x_d, v_d) [m, m/s] and its exact LIPM step under p_d; per axis in
    floats (``_x``, ``_v``: the per-tick arithmetic without small arrays)."""

    def __init__(self, x0, dt: float, omega: float):
        self._x = (float(x0[0]), float(x0[1]))
        self._v = (0.0, 0.0)
        self.dt = dt
        (a_xx, a_xv), (a_vx, a_vv) = lipm_discrete_xv(omega, dt)[0]
        self._A = (float(a_xx), float(a_xv), float(a_vx), float(a_vv))

    @property
    def x(self) -> np.ndarray:
        """x_d (2,) [m]."""
        return np.array(self._x)

    @property
    def v(self) -> np.ndarray:
        """v_d (2,) [m/s]."""
        return np.array(self._v)

    def _lipm_step(self, pdx: float, pdy: float) -> None:
        """(x_d, v_d) <- exact step of x'' = omega^2 (x - p_d) over one tick (eq. 3)."""
        a_xx, a_xv, a_vx, a_vv = self._A
        (x, y), (vx, vy) = self._x, self._v
        ex, ey = x - pdx, y - pdy
        self._x = (pdx + a_xx * ex + a_xv * vx, pdy + a_xx * ey + a_xv * vy)
        self._v = (a_vx * ex + a_vv * vx, a_vx * ey + a_vv * vy)

    def update(self, p, p_d, c_model=None) -> np.ndarray:
        """One tick on (2,) arrays (see `update_xy`); returns the COM reference (2,) [m]."""
        c = (None, None) if c_model is None else c_model
        return np.array(self.update_xy(float(p[0]), float(p[1]), float(p_d[0]),
                                       float(p_d[1]), c[0], c[1]))


class COMReference(_LIPMState):
    """``com_ref = "lipm"``: the LIPM state driven by the MPC's ZMP, synced to the measured COM
    state and corrected by eq. (24).

    Args:
        x0: (2,) initial COM [m].
        dt: tick [s]; omega: the controller's LIPM frequency [1/s].
        gain: K = k_f m omega^2 of eq. (24).
        law: "velocity" (v_d' += K (p - p_d), rigid-robot form) or "position" (x_d' += ...).
        sync_tau, vsync_tau: time constants [s] pulling x_d, v_d to the measured COM state
            (0 = none).
    """

    def __init__(self, x0, dt: float, omega: float, gain: float, law: str = "velocity",
                 sync_tau: float = 0.0, vsync_tau: float = 0.0):
        super().__init__(x0, dt, omega)
        self.gain, self.on_velocity = gain, law == "velocity"
        self._bx = dt / sync_tau if sync_tau > 0 else 0.0
        self._bv = dt / vsync_tau if vsync_tau > 0 else 0.0
        self._c_prev = None

    def update_xy(self, px, py, pdx, pdy, cx, cy) -> tuple[float, float]:
        """One tick from the measured ZMP p, the desired ZMP p_d and the COM c [m] the
        controller's model computes for the measured configuration; returns x_d [m]."""
        if self._c_prev is None:
            self._c_prev = (cx, cy)
        (x, y), (vx, vy), (ux, uy) = self._x, self._v, self._c_prev
        bx, bv, dt = self._bx, self._bv, self.dt
        # the reference state follows the measured COM state ...
        x, y = x + bx * (cx - x), y + bx * (cy - y)
        vx, vy = vx + bv * ((cx - ux) / dt - vx), vy + bv * ((cy - uy) / dt - vy)
        self._c_prev = (cx, cy)
        # ... the ZMP controller (eq. 24) corrects it from the measured ZMP ...
        k = dt * self.gain
        if self.on_velocity:
            vx, vy = vx + k * (px - pdx), vy + k * (py - pdy)
        else:
            x, y = x + k * (px - pdx), y + k * (py - pdy)
        self._x, self._v = (x, y), (vx, vy)
        # ... and the LIPM (eq. 3) with the desired ZMP moves it one tick (exact)
        self._lipm_step(pdx, pdy)
        return self._x


class FeedforwardReference(_LIPMState):
    """``com_ref = "feedforward"``: the open-loop LIPM state plus a bounded, leaking eq. (24)
    offset dx' = K (p - p_d) - dx / leak_tau.

    Args:
        x0, dt, omega, gain: as `COMReference`.
        leak_tau: time constant [s] of the offset's leak (0 = none).
        offset_max: bound on |dx| [m].
    """

    def __init__(self, x0, dt: float, omega: float, gain: float, leak_tau: float = 0.0,
                 offset_max: float = math.inf):
        super().__init__(x0, dt, omega)
        self.gain, self.offset_max = gain, offset_max
        self._leak = 1.0 / leak_tau if leak_tau > 0 else 0.0
        self._dx = (0.0, 0.0)

    @property
    def dx(self) -> np.ndarray:
        """The eq. (24) offset (2,) [m]."""
        return np.array(self._dx)

    def update_xy(self, px, py, pdx, pdy, cx=None, cy=None) -> tuple[float, float]:
        """One tick (the measured COM is not used); returns x_d + dx [m]."""
        self._lipm_step(pdx, pdy)
        (dx, dy), dt, g, lk = self._dx, self.dt, self.gain, self._leak
        dx, dy = dx + dt * (g * (px - pdx) - lk * dx), dy + dt * (g * (py - pdy) - lk * dy)
        nd = math.hypot(dx, dy)
        if nd > self.offset_max:
            s = self.offset_max / nd
            dx, dy = dx * s, dy * s
        self._dx = (dx, dy)
        x, y = self._x
        return x + dx, y + dy


def make_com_reference(opts: dict, x0, dt: float, omega: float, mass: float):
    """The COM reference of a run's options (``com_ref``, ``zmp_gain``, ``zmp_law``,
    ``com_sync_tau``, ``com_vsync_tau``, ``zmp_leak``, ``zmp_offset_max``) for the controller's
    omega [1/s] and mass [kg]."""
    gain = opts["zmp_gain"] * mass * omega ** 2
    if opts["com_ref"] == "lipm":
        return COMReference(x0, dt, omega, gain, opts["zmp_law"], opts["com_sync_tau"],
                            opts["com_vsync_tau"])
    return FeedforwardReference(x0, dt, omega, gain, opts["zmp_leak"], opts["zmp_offset_max"])
