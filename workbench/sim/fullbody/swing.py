"""Sole targets of the whole-body IK, tick by tick: stance soles on their footprints, the swing
sole on a smooth arc from lift-off to touchdown at the planned times."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from workbench.model.walk import Footprint, Phase, Walk
from workbench.sim.ik import yaw_rotation

#: fraction of single support at each end during which the swing sole only moves up or down
SWING_VERTICAL = 0.1
#: SE3 targets kept (the constant stance targets repeat; swing targets do not)
POSE_CACHE = 64


def swing_target(t: float, t0: float, t1: float, a: Footprint, b: Footprint, clearance: float,
                 sole_z: float) -> tuple:
    """Swing-sole (x, y, z, yaw) at t [s]: lift-off at t0 from a, touchdown at t1 on b; the
    height is sole_z + clearance at mid-swing (quartic arc), the horizontal motion a quintic
    smoothstep between the vertical ends (`SWING_VERTICAL`)."""
    s = min(max((t - t0) / (t1 - t0), 0.0), 1.0)
    sh = min(max((s - SWING_VERTICAL) / (1.0 - 2 * SWING_VERTICAL), 0.0), 1.0)
    h = sh * sh * sh * (10.0 + sh * (-15.0 + 6.0 * sh))       # quintic smoothstep
    z = sole_z + clearance * 16.0 * s * s * (1.0 - s) * (1.0 - s)
    return (a.x + h * (b.x - a.x), a.y + h * (b.y - a.y), z, a.yaw + h * (b.yaw - a.yaw))


class SwingPlanner:
    """The walk's phases and the sole targets (left, right SE3, torso rotation) of a tick.

    Args:
        walk: the walk; clearance: swing height [m]; sole_z: sole frame height on the ground [m].
    """

    def __init__(self, walk: Walk, clearance: float, sole_z: float):
        self.walk, self.clearance, self.sole_z = walk, clearance, sole_z
        self._phases: dict[int, Phase] = {}
        self._poses: dict = {}
        self._rot: dict = {}
        self._ds: dict = {}

    def phase(self, t: float) -> tuple[int, Phase]:
        """(index, phase) of the walk at t [s] (index >= 0; cached by index)."""
        i = max(int(self.walk.phase_index(t)), 0)
        if i not in self._phases:
            self._phases[i] = self.walk.phase(t)
        return i, self._phases[i]

    def phase_of(self, i: int, t: float) -> Phase:
        """The phase of index i (>= 0) that contains t [s] (cached by index)."""
        ph = self._phases.get(i)
        if ph is None:
            ph = self._phases[i] = self.walk.phase(t)
        return ph

    def targets(self, t: float, ph: Phase) -> tuple:
        """(left sole SE3, right sole SE3, torso rotation (3, 3)) at t [s] in phase ph: the
        torso faces the mean yaw of the soles (constant in double support: cached by phase)."""
        z = self.sole_z
        if ph.kind != "ss":
            out = self._ds.get(ph.index)
            if out is None:
                tgt = {f.side: (f.x, f.y, z, f.yaw) for f in ph.feet}
                left, right = tgt["left"], tgt["right"]
                out = self._ds[ph.index] = (self._pose(left), self._pose(right),
                                            self._yaw(0.5 * (left[3] + right[3])))
            return out
        st = ph.feet[0]
        k = ph.index // 2
        a, b = self.walk.footprints[k - 1], self.walk.footprints[k + 1]
        sw = swing_target(t, ph.t_start, ph.t_end, a, b, self.clearance, z)
        tgt = {st.side: (st.x, st.y, z, st.yaw), a.side: sw}
        left, right = tgt["left"], tgt["right"]
        return self._pose(left), self._pose(right), self._yaw(0.5 * (left[3] + right[3]))

    def _pose(self, tgt: tuple):
        """SE3 of a sole target (x, y, z, yaw) (= `foot_pose`), cached for the (constant)
        stance targets; the rotation is cached by yaw."""
        M = self._poses.get(tgt)
        if M is None:
            M = pin.SE3(self._yaw(tgt[3]), np.array([tgt[0], tgt[1], tgt[2]]))
            if len(self._poses) < POSE_CACHE:
                self._poses[tgt] = M
        return M

    def _yaw(self, yaw: float) -> np.ndarray:
        R = self._rot.get(yaw)
        if R is None:
            R = yaw_rotation(yaw)
            if len(self._rot) < POSE_CACHE:
                self._rot[yaw] = R
        return R
