"""The ZMP shift of the commanded motion's angular momentum, and the COM reference's correction
that keeps the ZMP it implies on the stance sole (the option ``zmp_momentum = "clip"``).

A rigid robot that moves as its IK commands has its ZMP at

    p = c - c''/omega^2 + d,    d = (-dL_y, dL_x) / (m g)

with dL the rate of its centroidal angular momentum (the swing leg, the torso; the LIPM and
the MPC take d = 0). The COM reference realises p_d as c - c''/omega^2, so the true ZMP is p_d
+ d. On the unpushed TALOS walk d is ~19 mm rms along x, ~4 mm across (measured against the
contact ZMP: d explains its difference to c - c''/omega^2 with a slope of 1.0); it does not
matter while p_d + d stays on the sole. After a push the MPC holds p_d at the sole's edge and a
fast re-targeted swing makes d 0.1-0.2 m: p_d + d leaves the sole, the stance foot tips over
its edge and the COM no longer follows the reference. ``"clip"`` then drives the reference with
the p_d that puts p_d + d on the edge instead (`sole_excess`), so the commanded motion stays
one the sole can carry; inside the sole it changes nothing.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin


class MomentumZMP:
    """d of the commanded motion, a tick at a time: the centroidal angular momentum rate of the
    IK's joint references of consecutive ticks (velocity and acceleration by finite
    differences over dt; pinocchio's centroidal dynamics on the kinematic model).

    Args:
        model: the pinocchio model the IK's configurations belong to (free flyer first).
        dt: the tick [s]; g: gravity [m/s^2]."""

    def __init__(self, model: pin.Model, dt: float, g: float):
        self.model, self.data = model, model.createData()
        self.dt, self.g = float(dt), float(g)
        self._v: np.ndarray | None = None
        self.shift = (0.0, 0.0)     #: d [m] of the last update (0 until two updates)

    def update(self, q_from: np.ndarray, q_to: np.ndarray) -> tuple[float, float]:
        """d [m] at q_to, reached from q_from over one tick (the tick before reached q_from)."""
        m, d = self.model, self.data
        v = pin.difference(m, q_from, q_to) / self.dt
        if self._v is not None:
            a = (v - self._v) / self.dt
            pin.computeCentroidalMomentumTimeVariation(m, d, q_to, v, a)
            dl = d.dhg.angular
            mg = float(d.mass[0]) * self.g
            sx, sy = -float(dl[1]) / mg, float(dl[0]) / mg
            # (a non-finite configuration, e.g. an IK that failed while falling: no shift)
            self.shift = (sx, sy) if math.isfinite(sx) and math.isfinite(sy) else (0.0, 0.0)
        self._v = v
        return self.shift


def sole_excess(px: float, py: float, x: float, y: float, yaw: float, half_length: float,
                half_width: float) -> tuple[float, float]:
    """How far (px, py) [m] lies outside the rectangle of half sizes half_length x half_width [m]
    centred at (x, y) with heading yaw [rad]: the vector from its nearest point of the
    rectangle to it, (0, 0) inside; along each of the rectangle's axes at most its half size
    there (a shift of the reference's ZMP by more than half a sole is no longer one the sole
    carries: an impact, a fall)."""
    c, s = math.cos(yaw), math.sin(yaw)
    tx, ty = px - x, py - y
    lx, ly = c * tx + s * ty, -s * tx + c * ty
    ex = lx - min(max(lx, -half_length), half_length)
    ey = ly - min(max(ly, -half_width), half_width)
    ex = min(max(ex, -half_length), half_length)
    ey = min(max(ey, -half_width), half_width)
    return c * ex - s * ey, s * ex + c * ey
