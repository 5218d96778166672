"""What a replay of a full-body run draws, recorded during the run at a display rate.

`ReplayRecorder` samples every `REPLAY_PERIOD` (50 Hz): the base pose and every joint position by
joint name (the robot as DART moves it), the sole boxes of both feet and which are in contact,
and the support polygon as it is (the convex hull of the soles in contact). The pushes are
recorded as they are applied: start and end time, force and the application point (the torso
origin at the push's first tick). The CP, desired and measured ZMP are in the run's trace at
1 kHz already; the replay samples them. Display data, so float32.
"""

from __future__ import annotations

import numpy as np

from workbench.model.polygons import convex_hull
from workbench.model.walk import Walk

#: sampling period of the replay data [s] (50 Hz: smooth to the eye, small in the trace)
REPLAY_PERIOD = 0.02
#: vertices of the support polygon kept per sample (NaN-padded; two rectangles give at most 8)
MAX_POLYGON = 8


class ReplayRecorder:
    """Samples of one run for its replay; `trace` gives the ``replay_*`` and ``push_*`` keys."""

    def __init__(self, world, dt: float, period: float = REPLAY_PERIOD):
        self.world, self.dt = world, dt
        self.every = max(1, round(period / dt))
        self.names = list(world.km.model.names[2:])          # pinocchio order, root skipped
        self.q_idx = np.array([world.km.model.joints[i].idx_q
                               for i in range(2, world.km.model.njoints)])
        # per sample: time, base pose, joint positions, sole box transforms (left, right),
        # contact (left, right)
        self.t, self.base, self.q, self.soles, self.contact = [], [], [], [], []
        self.pushes: list = []          # [t_start, t_end, fx, fy, fz, px, py, pz]

    def sample(self, i: int, in_contact: tuple) -> None:
        """Record tick i (every `every` ticks; call after measuring the contacts): the DART
        state read now, what is drawn from it computed in `trace` (after the run)."""
        w = self.world
        q = w.configuration()
        self.t.append(i * self.dt)
        self.base.append(q[:7])
        self.q.append(q[self.q_idx])
        self.soles.append(w.sole_transforms())
        self.contact.append(in_contact)

    def _soles_and_support(self) -> tuple[np.ndarray, np.ndarray]:
        """The sole corners (k, 2, 4, 2) of the samples and their support polygons (k, 8, 2)
        (the hull of the soles in contact, NaN-padded)."""
        k, w = len(self.t), self.world
        T = np.array(self.soles, float).reshape(k, 2, 4, 4)
        soles = np.stack([w.footprints_of("left", T[:, 0]), w.footprints_of("right", T[:, 1])],
                         axis=1)
        poly = np.full((k, MAX_POLYGON, 2), np.nan)
        for j, in_contact in enumerate(self.contact):
            pts = [soles[j, s] for s in (0, 1) if in_contact[s]]
            if pts:
                hull = convex_hull(np.concatenate(pts))[:MAX_POLYGON]
                poly[j, :len(hull)] = hull
        return soles, poly

    def push(self, i: int, force) -> None:
        """A push force applied at tick i (a run of ticks with the same force is one push)."""
        t = i * self.dt
        last = self.pushes[-1] if self.pushes else None
        if last is not None and abs(t - self.dt - last[1]) < 1e-9 \
                and np.allclose(last[2:5], force):
            last[1] = t
            return
        p = np.asarray(self.world.torso.getWorldTransform().translation(), float)
        self.pushes.append([t, t, *map(float, force), *p])

    def trace(self, walk: Walk) -> dict:
        """``replay_t`` (k,), ``replay_base`` (k, 7: x, y, z, qx, qy, qz, qw), ``replay_q`` (k, nj)
        with ``replay_joint_names`` (nj,), ``replay_soles`` (k, 2, 4, 2) (left, right sole
        corners), ``replay_contact`` (k, 2), ``replay_support`` (k, 8, 2) (NaN-padded),
        ``replay_plan`` (f, 3) the walk's footprints (x, y, yaw) and ``replay_foot`` (length,
        width); ``push_t`` (p, 2) start and end [s], ``push_force`` (p, 3) [N], ``push_point``
        (p, 3) [m]."""
        f32 = np.float32
        k, nj = len(self.t), len(self.names)
        pushes = np.array(self.pushes, float).reshape(-1, 8)
        soles, poly = self._soles_and_support()
        return {
            "replay_t": np.array(self.t, f32),
            "replay_base": np.array(self.base, f32).reshape(k, 7),
            "replay_q": np.array(self.q, f32).reshape(k, nj),
            "replay_joint_names": np.array(self.names, dtype=str),
            "replay_soles": soles.astype(f32),
            "replay_contact": np.array(self.contact, bool).reshape(k, 2),
            "replay_support": poly.astype(f32),
            "replay_plan": np.array([(f.x, f.y, f.yaw) for f in walk.footprints], f32),
            "replay_foot": np.array([walk.foot_length, walk.foot_width], f32),
            "push_t": pushes[:, :2], "push_force": pushes[:, 2:5], "push_point": pushes[:, 5:8],
        }
