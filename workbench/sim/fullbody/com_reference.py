"""The COM reference (x_d, v_d) of the whole-body IK, one `update` a tick (see the package
docstring for why it is built this way)."""

from __future__ import annotations

import math

import numpy as np

from workbench.model.dynamics import lipm_discrete_xv


class _LIPMState:
    """The reference state (x_d, v_d) (2,) [m, m/s] and its exact LIPM step under p_d."""

    def __init__(self, x0, dt: float, omega: float):
        self.x = np.array(x0, float)
        self.v = np.zeros(2)
        self.dt = dt
        self._A = lipm_discrete_xv(omega, dt)[0]

    def _lipm_step(self, p_d) -> None:
        """(x_d, v_d) <- exact step of x'' = omega^2 (x - p_d) over one tick (eq. 3)."""
        (a_xx, a_xv), (a_vx, a_vv) = self._A
        e = self.x - p_d
        self.x, self.v = p_d + a_xx * e + a_xv * self.v, a_vx * e + a_vv * self.v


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

    def update(self, p, p_d, c_model) -> np.ndarray:
        """One tick from the measured ZMP p, the desired ZMP p_d and the COM c_model (2,) the
        controller's model computes for the measured configuration; returns x_d (2,) [m]."""
        if self._c_prev is None:
            self._c_prev = c_model
        # the reference state follows the measured COM state ...
        self.x = self.x + self._bx * (c_model - self.x)
        self.v = self.v + self._bv * ((c_model - self._c_prev) / self.dt - self.v)
        self._c_prev = c_model
        # ... the ZMP controller (eq. 24) corrects it from the measured ZMP ...
        if self.on_velocity:
            self.v = self.v + self.dt * self.gain * (p - p_d)
        else:
            self.x = self.x + self.dt * self.gain * (p - p_d)
        # ... and the LIPM (eq. 3) with the desired ZMP moves it one tick (exact)
        self._lipm_step(p_d)
        return self.x.copy()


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
        self.dx = np.zeros(2)

    def update(self, p, p_d, c_model=None) -> np.ndarray:
        """One tick (the measured COM is not used); returns x_d + dx (2,) [m]."""
        self._lipm_step(p_d)
        dx = self.dx + self.dt * (self.gain * (p - p_d) - self._leak * self.dx)
        nd = math.hypot(dx[0], dx[1])
        if nd > self.offset_max:
            dx *= self.offset_max / nd
        self.dx = dx
        return self.x + dx


def make_com_reference(opts: dict, x0, dt: float, omega: float, mass: float):
    """The COM reference of a run's options (``com_ref``, ``zmp_gain``, ``zmp_law``,
    ``com_sync_tau``, ``com_vsync_tau``, ``zmp_leak``, ``zmp_offset_max``) for the controller's
    omega [1/s] and mass [kg]."""
    gain = opts["zmp_gain"] * mass * omega ** 2
    if opts["com_ref"] == "lipm":
        return COMReference(x0, dt, omega, gain, opts["zmp_law"], opts["com_sync_tau"],
                            opts["com_vsync_tau"])
    return FeedforwardReference(x0, dt, omega, gain, opts["zmp_leak"], opts["zmp_offset_max"])
