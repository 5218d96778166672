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


#: a re-target closer than this [s] to the end of the horizontal motion is absorbed by the
#: touchdown instead (the correction then decays over the rest of the single support)
RETARGET_MIN = 0.03
#: a target move above this [m, s] counts as a re-target in `n_retargets` (smaller ones, e.g.
#: a solver's round-off inside a zero-width deviation box, are followed but not counted)
RETARGET_TOL = 1e-6


def swing_rates(t: float, t0: float, t1: float, a: Footprint, b: Footprint, clearance: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """Velocity and acceleration (4,) of `swing_target` at t [s] (x, y, z, yaw per s, s^2):
    the analytic derivatives of its smoothstep and quartic arc."""
    T = t1 - t0
    s = (t - t0) / T
    vel, acc = np.zeros(4), np.zeros(4)
    if not 0.0 < s < 1.0:
        return vel, acc
    r = 1.0 / (T * (1.0 - 2 * SWING_VERTICAL))
    sh = (s - SWING_VERTICAL) / (1.0 - 2 * SWING_VERTICAL)
    d = np.array([b.x - a.x, b.y - a.y, 0.0, b.yaw - a.yaw])
    if 0.0 < sh < 1.0:
        h1 = 30.0 * sh * sh * (1.0 - sh) * (1.0 - sh)
        h2 = 60.0 * sh * (1.0 - sh) * (1.0 - 2.0 * sh)
        vel, acc = d * (h1 * r), d * (h2 * r * r)
    c16 = 16.0 * clearance
    vel[2] = c16 * (2.0 * s - 6.0 * s * s + 4.0 * s ** 3) / T
    acc[2] = c16 * (2.0 - 12.0 * s + 12.0 * s * s) / (T * T)
    return vel, acc


class Correction:
    """An offset (4,) (x, y, z, yaw) that starts at a position, velocity and acceleration at te
    and decays to zero with zero rate by te + D (a quintic per axis; D (4,) [s] per axis, an
    axis with D <= 0 carries no offset)."""

    def __init__(self, te: float, D: np.ndarray, c0: np.ndarray, v0: np.ndarray,
                 a0: np.ndarray):
        live = D > 0.0
        self.te, self.D = te, np.where(live, D, 1.0)
        p0, p1, p2 = (np.where(live, x, 0.0) for x in (c0, v0 * self.D, 0.5 * a0 * self.D ** 2))
        self.k = np.array([p0, p1, p2, -10.0 * p0 - 6.0 * p1 - 3.0 * p2,
                           15.0 * p0 + 8.0 * p1 + 3.0 * p2, -6.0 * p0 - 3.0 * p1 - p2])

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(offset, rate, acceleration) (4,) at t [s] (zero after the end)."""
        tau = (t - self.te) / self.D
        on = (tau >= 0.0) & (tau < 1.0)
        tau = np.where(on, tau, 0.0)
        k = self.k
        c = k[0] + tau * (k[1] + tau * (k[2] + tau * (k[3] + tau * (k[4] + tau * k[5]))))
        v = k[1] + tau * (2 * k[2] + tau * (3 * k[3] + tau * (4 * k[4] + tau * 5 * k[5])))
        a = 2 * k[2] + tau * (6 * k[3] + tau * (12 * k[4] + tau * 20 * k[5]))
        return (np.where(on, c, 0.0), np.where(on, v / self.D, 0.0),
                np.where(on, a / self.D ** 2, 0.0))


class AdaptiveSwingPlanner(SwingPlanner):
    """`SwingPlanner` for an adapting MPC: the walk is the executed one (`follow` after each
    solve), the swing sole aims at the footprint and touchdown time the latest plan gives.

    While nothing changes the swing is `swing_target` (lift-off at its time from where the foot
    stood, touchdown on the planned footprint at the planned time). When the target footprint
    or the touchdown time of the swing moves at t, the new `swing_target` is taken from t on
    plus a `Correction` that starts at the difference (position, velocity, acceleration) between
    the old commanded sole and the new arc and decays to zero by the end of the horizontal
    motion (x, y, yaw) or by touchdown (z). The commanded sole is thus continuous in position,
    velocity and acceleration (a re-target within `RETARGET_MIN` of the end of the horizontal
    motion decays by touchdown; one at or after touchdown is not followed)."""

    def __init__(self, walk: Walk, clearance: float, sole_z: float):
        super().__init__(walk, clearance, sole_z)
        self._swing: tuple | None = None  # (step, target footprint, touchdown time)
        self._corr: Correction | None = None
        self.n_retargets = 0

    def follow(self, walk: Walk) -> None:
        """The walk as the controller executes it now."""
        if walk is not self.walk:
            self.walk = walk
            self._phases.clear()

    def phase_index(self, t: float) -> int:
        """The executed walk's phase index at t [s] (>= 0)."""
        return max(int(self.walk.phase_index(t)), 0)

    def _commanded(self, t: float, k: int, b: Footprint, t1: float):
        """The commanded swing sole (4,), its rate and acceleration at t on the arc of step k
        towards b landing at t1, with the running correction."""
        fp, z = self.walk.footprints, self.sole_z
        a, t0 = fp[k - 1], self.walk.step_start(k) + self.walk.t_ds
        pos = np.array(swing_target(t, t0, t1, a, b, self.clearance, z))
        vel, acc = swing_rates(t, t0, t1, a, b, self.clearance)
        if self._corr is not None:
            c, cv, ca = self._corr.state(t)
            pos, vel, acc = pos + c, vel + cv, acc + ca
        return pos, vel, acc

    def swing_of(self, t: float, k: int) -> tuple:
        """Swing sole (x, y, z, yaw) of step k at t [s] (re-planned if its target moved)."""
        w = self.walk
        b, t1 = w.footprints[k + 1], w.step_end(k)
        cur = self._swing
        if cur is None or cur[0] != k:          # a new swing: it starts at rest on its foot
            self._swing, self._corr = (k, b, t1), None
        elif cur[1] != b or cur[2] != t1:       # re-target: continue from the commanded state
            pos, vel, acc = self._commanded(t, k, cur[1], cur[2])
            self._swing = (k, b, t1)
            self._corr = None
            npos, nvel, nacc = self._commanded(t, k, b, t1)
            t0 = w.step_start(k) + w.t_ds
            th = t1 - SWING_VERTICAL * (t1 - t0) - t
            dh = th if th >= RETARGET_MIN else t1 - t
            D = np.array([dh, dh, t1 - t, dh])
            self._corr = Correction(t, D, pos - npos, vel - nvel, acc - nacc)
            if max(abs(b.x - cur[1].x), abs(b.y - cur[1].y), abs(t1 - cur[2])) > RETARGET_TOL:
                self.n_retargets += 1
        pos, _, _ = self._commanded(t, k, b, t1)
        return tuple(float(x) for x in pos)

    def targets(self, t: float, ph: Phase) -> tuple:
        """As `SwingPlanner.targets`, the swing sole from `swing_of` (footprints and touchdown
        of the executed walk)."""
        if ph.kind != "ss":
            return super().targets(t, ph)
        k = ph.index // 2
        st = self.walk.footprints[k]
        z = self.sole_z
        sw = self.swing_of(t, k)
        tgt = {st.side: (st.x, st.y, z, st.yaw), self.walk.footprints[k - 1].side: sw}
        left, right = tgt["left"], tgt["right"]
        return self._pose(left), self._pose(right), self._yaw(0.5 * (left[3] + right[3]))


#: an adapting design's swing sole has landed (`TouchdownDetector`) when its normal force
#: exceeds this fraction of the robot's weight ...
TOUCHDOWN_FORCE = 0.2
#: ... in the second half of its single support (the first half is lift-off)
TOUCHDOWN_AFTER = 0.5


class TouchdownDetector:
    """The early touchdowns of an adapting design's swing feet, from DART's contact forces.

    A robot pushed sideways rolls onto its swing foot before the walk says it lands, and even
    an unpushed sole meets the ground some milliseconds before its arc ends (up to ~20 ms on
    TALOS: the arc's last millimetre is slow); a fixed design keeps its plan (the IK presses
    the sole towards its arc), an adapting one re-plans from where and when the foot really
    landed (`AdaptiveController.land`): the support of its MPC is then the one the robot
    stands on.

    Args:
        weight: the robot's weight [N]."""

    def __init__(self, weight: float):
        self.threshold = TOUCHDOWN_FORCE * float(weight)

    def landed(self, t: float, walk: Walk, ph: Phase, f_left: float, f_right: float
               ) -> int | None:
        """The footprint whose swing sole carries weight at t [s] in the single support ph
        of the executed walk (past `TOUCHDOWN_AFTER` of it), or None."""
        if ph.kind != "ss" or t < ph.t_start + TOUCHDOWN_AFTER * (ph.t_end - ph.t_start):
            return None
        f = ph.index // 2 + 1
        force = f_left if walk.footprints[f].side == "left" else f_right
        return f if force > self.threshold else None
