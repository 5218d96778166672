"""What a run watches every tick: falls (`FallMonitor`) and the support (`SupportMetrics`: ZMP
margin to the soles in contact, foot slip)."""

from __future__ import annotations

import math

import numpy as np

from workbench.model.polygons import convex_hull, distance_outside, halfplanes
from workbench.model.walk import Phase
from workbench.sim.dart_world import DartWorld

#: a joint blows up at this many times the COM blow-up speed [rad/s per m/s]
JOINT_BLOWUP_FACTOR = 5.0
#: the support feet have lost contact while they bear less than this fraction of the weight
LOW_CONTACT_FRACTION = 0.05
#: foot slip is sampled this often [s] (and at every phase change)
SLIP_PERIOD = 0.01
#: the support polygon is rebuilt when a sole corner moved by more than this [m]
POLYGON_TOL = 1e-4
SIDES = ("left", "right")


def _tilt(R) -> float:
    """Angle [rad] between a rotation's z axis and the vertical."""
    return math.acos(max(-1.0, min(1.0, R[2, 2])))


class FallMonitor:
    """Decides, tick by tick, whether the robot fell: NaN state, blow-up, COM drop, torso or base
    tilt, support feet without load for too long.

    Args:
        opts: the run's options (``fall_com_drop``, ``fall_tilt_deg``, ``fall_contact_ms``,
            ``blowup_speed``).
        z_com: standing COM height [m]; weight: the robot's weight [N]; dt: tick [s].
    """

    def __init__(self, opts: dict, z_com: float, weight: float, dt: float,
                 up_from_start: bool = False):
        self.z_min = z_com - opts["fall_com_drop"]
        self.tilt_max = math.radians(opts["fall_tilt_deg"])
        self.contact_ticks = round(opts["fall_contact_ms"] * 1e-3 / dt)
        self.v_max = float(opts["blowup_speed"])
        self.f_min = LOW_CONTACT_FRACTION * weight
        self._low = 0
        self._bodies = None
        #: tilt measured from the bodies' attitude at the first check (a robot whose torso or
        #: base frame is not level standing: ``ik.torso_upright = "posture"``, ``posture.base_rpy``)
        self.up_from_start = up_from_start
        self._up = None

    def check(self, world: DartWorld, com, com_v, per_foot: dict, ph: Phase) -> str:
        """The fall reason of this tick ("" while standing): "nan", "blowup", "com_height",
        "torso_tilt" or "lost_contact". com, com_v: DART's COM (3,) [m, m/s]; per_foot:
        normal force of each foot [N]; ph: the walk's phase (its feet are the support)."""
        sides = {f.side for f in ph.feet}
        return self.check_fast(world, com, com_v, per_foot["left"], per_foot["right"],
                               "left" in sides, "right" in sides)

    def check_fast(self, world: DartWorld, com, com_v, f_left: float, f_right: float,
                   left_support: bool, right_support: bool, pos=None, vel=None) -> str:
        """`check` with the feet's normal forces [N] and which of them the phase stands on;
        pos, vel: DART's positions and velocities now, if the caller has read them."""
        skel = world.skel
        if pos is None:
            pos, vel = skel.getPositions(), skel.getVelocities()
        # on Python floats (a sum that is finite: all are; then |v| needs no NaN care)
        vl = vel.tolist()
        if not math.isfinite(sum(pos.tolist()) + sum(vl)) and not (
                np.all(np.isfinite(pos)) and np.all(np.isfinite(vel))):
            return "nan"
        vx, vy, vz = com_v
        if (max(map(abs, vl[6:])) > self.v_max * JOINT_BLOWUP_FACTOR
                or math.sqrt(vx * vx + vy * vy + vz * vz) > self.v_max):
            return "blowup"
        if com[2] < self.z_min:
            return "com_height"
        if self._bodies is None:
            self._bodies = (world.torso, skel.getRootBodyNode())
            if self.up_from_start:      # each body's up (world z) in its own frame, now
                self._up = [bn.getTransform().rotation()[2].copy() for bn in self._bodies]
        if self._up is not None:         # the angle between each body's up now and at start
            for bn, u in zip(self._bodies, self._up):
                c = float(bn.getTransform().rotation()[2] @ u)
                if math.acos(max(-1.0, min(1.0, c))) > self.tilt_max:
                    return "torso_tilt"
        else:
            for bn in self._bodies:                     # the torso, then the base
                # getTransform() is the world transform (a cheaper binding than
                # getWorldTransform); the z axis' vertical component from the 4 x 4 matrix
                if _tilt(bn.getTransform().matrix()) > self.tilt_max:
                    return "torso_tilt"
        f_sup = 0.0
        if left_support:
            f_sup += f_left
        if right_support:
            f_sup += f_right
        self._low = self._low + 1 if f_sup < self.f_min else 0
        return "lost_contact" if self._low > self.contact_ticks else ""


class SupportMetrics:
    """Foot slip (stance sole vs where its support phase began) and the ZMP margin (signed
    distance, positive inside, of the measured ZMP to the edge of the support polygon of the
    feet in contact now: the hull of their sole boxes' ground projections at this tick's
    poses).

    The slip is sampled in the loop (`feet`); the margin is computed after the loop from the
    recorded ZMP, contact and sole box transforms of every tick (`margins`)."""

    def __init__(self, dt: float):
        self.slip_every = max(1, round(SLIP_PERIOD / dt))
        self.slip_max = 0.0
        self.margin_min = math.inf
        self._feet: dict = {}
        self._anchors: dict = {}
        self._phase = -1
        self._tick = 0

    def feet(self, world: DartWorld, phase_index: int, ph: Phase) -> dict | None:
        """World (x, y, z, yaw) of each sole when sampled this tick (every `SLIP_PERIOD` and
        at each phase change; None otherwise); updates the slip of the support soles."""
        out = None
        if phase_index != self._phase or self._tick % self.slip_every == 0:
            self._feet = out = world.foot_poses()
            if phase_index != self._phase:
                self._anchors = {f.side: self._feet[f.side][:2].copy() for f in ph.feet}
                self._phase = phase_index
            for side, a in self._anchors.items():
                self.slip_max = max(self.slip_max, float(np.hypot(*(self._feet[side][:2] - a))))
        self._tick += 1
        return out

    def margins(self, world: DartWorld, zmp: np.ndarray, contact: np.ndarray,
                T: np.ndarray) -> np.ndarray:
        """ZMP margin [m] of every tick (NaN without contact) from the measured ZMP (n, 2), the
        feet in contact (n, 2) bool (left, right) and the sole box transforms (n, 2, 4, 4)
        (read where the foot is in contact); sets `margin_min`.

        The polygon of a tick is the hull of the soles in contact, rebuilt when that set changes
        or a sole corner moved by more than `POLYGON_TOL` since the last rebuild."""
        n = len(zmp)
        out = np.full(n, np.nan)
        ok = contact.any(axis=1) & np.isfinite(zmp[:, 0])
        idx = np.flatnonzero(ok)
        if not len(idx):
            return out
        pts = {s: world.footprints_of(s, T[idx, k]) for k, s in enumerate(SIDES)}
        code = contact[idx] @ np.array([1, 2])           # 1 left, 2 right, 3 both
        allpts = np.concatenate([pts["left"], pts["right"]], axis=1)     # (m, 8, 2)
        mg = np.empty(len(idx))
        j = 0
        while j < len(idx):
            key = code[j]
            sel = np.r_[0:4] if key == 1 else np.r_[4:8] if key == 2 else np.r_[0:8]
            ref = allpts[j, sel]
            # the next rebuild: the contact set changes or a corner moves beyond the tolerance
            k = j + 1
            while k < len(idx):
                e = min(len(idx), k + 256)
                moved = (code[k:e] != key) | (np.abs(allpts[k:e][:, sel] - ref).max(axis=(1, 2))
                                               > POLYGON_TOL)
                if moved.any():
                    k += int(np.argmax(moved))
                    break
                k = e
            hull = convex_hull(ref)
            nrm, b = halfplanes(hull)
            z = zmp[idx[j:k]]
            m = np.min(b[None, :] - z @ nrm.T, axis=1)
            neg = m < 0.0
            if neg.any():
                m[neg] = -distance_outside(z[neg], hull)
            mg[j:k] = m
            j = k
        out[idx] = mg
        self.margin_min = float(mg.min())
        return out
