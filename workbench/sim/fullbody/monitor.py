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

    def __init__(self, opts: dict, z_com: float, weight: float, dt: float):
        self.z_min = z_com - opts["fall_com_drop"]
        self.tilt_max = math.radians(opts["fall_tilt_deg"])
        self.contact_ticks = round(opts["fall_contact_ms"] * 1e-3 / dt)
        self.v_max = float(opts["blowup_speed"])
        self.f_min = LOW_CONTACT_FRACTION * weight
        self._low = 0

    def check(self, world: DartWorld, com, com_v, per_foot: dict, ph: Phase) -> str:
        """The fall reason of this tick ("" while standing): "nan", "blowup", "com_height",
        "torso_tilt" or "lost_contact". com, com_v: DART's COM (3,) [m, m/s]; per_foot:
        normal force of each foot [N]; ph: the walk's phase (its feet are the support)."""
        pos, vel = world.skel.getPositions(), world.skel.getVelocities()
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(vel))):
            return "nan"
        if (np.abs(vel[6:]).max() > self.v_max * JOINT_BLOWUP_FACTOR
                or np.linalg.norm(com_v) > self.v_max):
            return "blowup"
        if com[2] < self.z_min:
            return "com_height"
        base = world.skel.getRootBodyNode().getWorldTransform().rotation()
        if (_tilt(world.torso.getWorldTransform().rotation()) > self.tilt_max
                or _tilt(base) > self.tilt_max):
            return "torso_tilt"
        f_sup = sum(per_foot[f.side] for f in ph.feet)
        self._low = self._low + 1 if f_sup < self.f_min else 0
        return "lost_contact" if self._low > self.contact_ticks else ""


class SupportMetrics:
    """Foot slip (stance sole vs where its support phase began) and the ZMP margin (signed
    distance, positive inside, of the measured ZMP to the edge of the support polygon of the
    feet in contact now: the hull of their sole boxes' ground projections at this tick's
    poses)."""

    def __init__(self, dt: float):
        self.slip_every = max(1, round(SLIP_PERIOD / dt))
        self.slip_max = 0.0
        self.margin_min = math.inf
        self._feet: dict = {}
        self._anchors: dict = {}
        self._phase = -1
        self._tick = 0
        self._key, self._pts, self._hull, self._rows = None, None, None, None

    def feet(self, world: DartWorld, phase_index: int, ph: Phase) -> dict:
        """World (x, y, z, yaw) of each sole (sampled every `SLIP_PERIOD` and at each phase
        change); updates the slip of the support soles."""
        if phase_index != self._phase or self._tick % self.slip_every == 0:
            self._feet = world.foot_poses()
            if phase_index != self._phase:
                self._anchors = {f.side: self._feet[f.side][:2].copy() for f in ph.feet}
                self._phase = phase_index
            for side, a in self._anchors.items():
                self.slip_max = max(self.slip_max, float(np.hypot(*(self._feet[side][:2] - a))))
        self._tick += 1
        return self._feet

    def margin(self, world: DartWorld, zmp, per_foot: dict) -> float:
        """ZMP margin [m] of this tick (NaN without contact)."""
        key = tuple(s for s in SIDES if per_foot[s] > 0.0)
        if not key or not math.isfinite(zmp[0]):
            return math.nan
        soles = world.sole_footprints()
        pts = np.vstack([soles[s] for s in key])
        if self._key != key or np.abs(pts - self._pts).max() > POLYGON_TOL:
            self._key, self._pts = key, pts
            self._hull = convex_hull(pts)
            self._rows = halfplanes(self._hull)
        mg = float(np.min(self._rows[1] - self._rows[0] @ zmp))
        if mg < 0.0:
            mg = -float(distance_outside(zmp, self._hull)[0])
        self.margin_min = min(self.margin_min, mg)
        return mg
