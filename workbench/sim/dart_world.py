"""DART world for the full-body walk: ground, gravity, 1 ms step, the robot on its soles.

Joints are SERVO actuated (velocity servo: the command is the joint velocity
``dq_ref + servo_gain * (q_ref - q)``, within the URDF effort limits), which tracks smooth 1 kHz
targets rigidly. Optional compliant ankles make the ankle joints passive springs around their
targets (DART integrates joint springs implicitly, so stiff springs stay stable at 1 ms).

The robot is placed so that the lowest corner of the sole collision boxes touches z = 0: computed
from the shapes, not guessed. Only the sole bodies collide with the ground unless
``contact.collide_all_links`` is set (other links touching the ground is a fall anyway, detected
from the base height and torso tilt).
"""

from __future__ import annotations

import math
import os
import re
import sys
import tempfile

import dartpy as dart
import numpy as np

from workbench.config.design import KEYS
from workbench.errors import SpecError
from workbench.sim.ik import index_slice
from workbench.sim.robot import RobotSpec, srdf_disabled_pairs

GROUND_NAME = "ground"
GROUND_THICKNESS = 0.1
#: defaults of a world built without a design: the design keys' defaults
DEFAULT_DT, DEFAULT_G = KEYS["sim.dt"][0], KEYS["model.g"][0]
#: ankle damping [N m s/rad] per N m/rad of stiffness when a compliant ankle sets none
ANKLE_DAMPING_RATIO = 0.05
#: thickness [m] of the box DART gets for a sole rectangle declared in the model file
SOLE_BOX_THICKNESS = 0.01
#: how far [m] a declared sole rectangle may lie outside its foot link's geometry
SOLE_GEOMETRY_TOL = 0.01
#: mass [kg] of a link without <inertial> (pinocchio counts it as 0; DART would give it 1 kg)
NO_INERTIAL_MASS = 1e-6
#: DART's warning on a body of zero mass (TALOS's camera frames: massless links on fixed joints)
ZERO_MASS = re.compile(r"zero mass .*? set to BodyNode \[([^\]]+)\]")


def _parse_quietly(loader, urdf: str):
    """`loader.parseSkeleton(urdf)` without DART's zero-mass warnings for links welded to their
    parent (frames such as TALOS's ``rgbd_*_frame``: they carry no dynamics, DART's warning is
    for moving bodies). DART writes to the C++ stderr, so file descriptor 2 is captured during
    the parse; every other line is written back to stderr unchanged."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile(mode="w+b") as cap:
        os.dup2(cap.fileno(), 2)
        try:
            skel = loader.parseSkeleton(urdf)
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        cap.seek(0)
        text = cap.read().decode(errors="replace")
    keep = [ln for ln in text.splitlines(keepends=True) if not _welded_massless(skel, ln)]
    if keep:
        sys.stderr.write("".join(keep))
        sys.stderr.flush()
    return skel


def _welded_massless(skel, line: str) -> bool:
    """Whether `line` is DART's zero-mass warning on a body whose parent joint is fixed."""
    m = ZERO_MASS.search(line)
    if m is None or skel is None:
        return False
    bn = skel.getBodyNode(m.group(1))
    return bn is not None and bn.getParentJoint().getType() == "WeldJoint"


def _massless_without_inertial(skel, urdf) -> None:
    """Links of the URDF without <inertial> get `NO_INERTIAL_MASS` (DART's default is 1 kg;
    pinocchio, which the controller's model is, counts them as massless)."""
    import xml.etree.ElementTree as ET
    for link in ET.parse(urdf).getroot().iter("link"):
        if link.find("inertial") is None:
            bn = skel.getBodyNode(link.get("name"))
            if bn is not None:
                bn.setMass(NO_INERTIAL_MASS)


def _geometry_bounds(bn):
    """Axis-aligned bounds (lo, hi) (3,) in the link frame of a body's collision shapes (else
    its visual shapes), from each shape's bounding box; (None, None) without shapes."""
    for want in ("collision", "visual"):
        pts = []
        for sn in bn.getShapeNodes():
            if not (sn.hasCollisionAspect() if want == "collision" else sn.hasVisualAspect()):
                continue
            shape = sn.getShape()
            bb = shape.getBoundingBox()
            lo, hi = np.asarray(bb.getMin()), np.asarray(bb.getMax())
            c = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                          for z in (lo[2], hi[2])])
            if isinstance(shape, dart.dynamics.MeshShape) and _collada_y_up(shape.getMeshPath()):
                c = np.c_[c[:, 0], -c[:, 2], c[:, 1]]     # the file's Y up is the link's z
            T = sn.getRelativeTransform()
            pts.append(c @ T.rotation().T + T.translation())
        if pts:
            p = np.vstack(pts)
            return p.min(axis=0), p.max(axis=0)
    return None, None


def _collada_y_up(path: str) -> bool:
    """Whether a mesh file is COLLADA with <up_axis>Y_UP (DART reads its vertices as they are,
    so its bounds need the rotation Y up -> Z up)."""
    if not str(path).lower().endswith(".dae"):
        return False
    try:
        with open(path, errors="replace") as f:
            head = f.read(4096)
    except OSError:
        return False
    return "<up_axis>Y_UP" in head


def _box_shapes(bn):
    """The shape nodes of a body with a box collision shape."""
    for sn in bn.getShapeNodes():
        if sn.hasCollisionAspect() and isinstance(sn.getShape(), dart.dynamics.BoxShape):
            yield sn


def _corners(size):
    s = np.asarray(size) / 2.0
    return np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)]) * s


def _rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rz(yaw) Ry(pitch) Rx(roll) (pinocchio's rpy convention) [rad]."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                              math.cos(yaw), math.sin(yaw))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


class DartWorld:
    """The simulated robot. ``q`` in and out are pinocchio configurations (free flyer first).

    Args:
        spec, km: the robot model and its kinematic model.
        dt: time step [s]; g: gravity [m/s^2] (defaults: the design keys ``sim.dt``, ``model.g``).
        collide_all_links: all links collide with the ground (default: the soles only).
        self_collision: self-collision with the SRDF's disabled pairs (None: the model's).
        ankle_stiffness, ankle_damping: compliant ankles [N m/rad, N m s/rad] (None: servo).
        payload_kg, payload_body: mass added to a body (default the torso) in DART only [kg].
    """

    def __init__(self, spec: RobotSpec, km, dt=DEFAULT_DT, g=DEFAULT_G, collide_all_links=False,
                 self_collision=None, ankle_stiffness=None, ankle_damping=None, payload_kg=0.0,
                 payload_body=None):
        self.spec, self.km, self.dt = spec, km, dt
        #: the sole frame's turn in the foot link (feet.sole_rpy), None when there is none
        self._sole_turn = _rpy_matrix(*spec.sole_rpy) if any(spec.sole_rpy) else None
        loader = dart.utils.DartLoader()
        for name, d in spec.packages.items():
            loader.addPackageDirectory(name, str(d))
        skel = _parse_quietly(loader, str(spec.urdf))
        if skel is None:
            raise SpecError(spec.source, "robot.urdf", "a URDF dartpy can load", str(spec.urdf))
        self.skel = skel
        _massless_without_inertial(skel, spec.urdf)
        self.ndof = skel.getNumDofs()
        dart_names = self._map_joints()
        self._find_bodies(collide_all_links)
        self.payload_kg, self._payload_bn = float(payload_kg or 0.0), None
        self._mass_model = float(skel.getMass())
        if payload_kg:
            bn = skel.getBodyNode(payload_body or spec.torso_frame)
            bn.setMass(bn.getMass() + float(payload_kg))
            self._payload_bn = bn
        self._setup_actuation(dart_names, ankle_stiffness, ankle_damping)
        self.world = self._make_world(g)
        sc = spec.self_collision if self_collision is None else self_collision
        if sc:
            self._enable_self_collision()

    def _map_joints(self) -> dict:
        """Name mapping pinocchio <-> DART of the 1-dof joints; returns DART's dof name ->
        index."""
        skel, m, src = self.skel, self.km.model, self.spec.source
        pin_idx, dart_idx, names = [], [], []
        dart_names = {skel.getDof(i).getName(): i for i in range(6, self.ndof)}
        for j in self.km.joint_names:
            jt = m.joints[m.getJointId(j)]
            if jt.nq != 1:
                continue
            if j not in dart_names:
                raise SpecError(src, "robot.urdf", f"joint {j} in both pinocchio and DART models",
                                j)
            pin_idx.append(jt.idx_q)
            dart_idx.append(dart_names[j])
            names.append(j)
        if len(names) != self.ndof - 6:
            extra = sorted(set(dart_names) - set(names))
            raise SpecError(src, "robot.urdf", "the same 1-dof joints in pinocchio and DART", extra)
        self.map_names = names
        self.pin_q_idx = np.array(pin_idx)                  # pinocchio q index of mapped joint k
        self.pin_v_idx = np.array([m.joints[m.getJointId(j)].idx_v for j in names])
        self.dart_idx = np.array(dart_idx)                  # DART dof index of mapped joint k
        return dart_names

    def _find_bodies(self, collide_all_links: bool) -> None:
        """The feet (with a box collision shape: the sole), the torso (push point); without
        collide_all_links, only the feet keep their collision shapes."""
        skel, spec, src = self.skel, self.spec, self.spec.source
        self.foot_bodies = {}
        for side, key, name in (("left", "feet.left_body", spec.left_foot_body),
                                ("right", "feet.right_body", spec.right_foot_body)):
            bn = skel.getBodyNode(name)
            if bn is None:
                raise SpecError(src, key, "a link of the URDF", name)
            if spec.sole_shape == "rectangle":
                self._add_sole_box(side, bn)
            if not list(_box_shapes(bn)):
                raise SpecError(src, key, "a link with a box collision shape (the sole)", name)
            self.foot_bodies[side] = bn
        self.sole_shapes = {}
        for side, bn in self.foot_bodies.items():
            for sn in bn.getShapeNodes():
                if sn.hasCollisionAspect():
                    self.sole_shapes[sn.getName()] = side
        self.collide_all = bool(collide_all_links)
        self._contact_side = {}                 # (id, id) of collision objects -> foot side
        if not collide_all_links:
            for i in range(skel.getNumBodyNodes()):
                bn = skel.getBodyNode(i)
                if bn.getName() in (spec.left_foot_body, spec.right_foot_body):
                    continue
                for sn in bn.getShapeNodes():
                    if sn.hasCollisionAspect():
                        sn.removeCollisionAspect()
        self.torso = skel.getBodyNode(spec.torso_frame)
        if self.torso is None:
            raise SpecError(src, "ik.torso_frame", "a link of the URDF (push point)",
                            spec.torso_frame)

    def _add_sole_box(self, side: str, bn) -> None:
        """The sole rectangle of the model file as a thin box collision shape of the foot link
        (its bottom face the rectangle), in place of the link's own collision shapes; the
        rectangle must lie on the link's collision (else visual) geometry."""
        spec, m = self.spec, self.km.model
        fb = m.frames[m.getFrameId(bn.getName())]
        fs = m.frames[m.getFrameId(self.km.sole_frames[side])]
        rel = fb.placement.inverse() * fs.placement           # sole centre in the link frame
        L, W = spec.foot_length, spec.foot_width
        corners = np.array([[a * L / 2, b * W / 2, 0.0] for a in (-1, 1) for b in (-1, 1)])
        pts = corners @ rel.rotation.T + rel.translation
        lo, hi = _geometry_bounds(bn)
        if lo is not None:
            out = np.maximum(lo - SOLE_GEOMETRY_TOL - pts, pts - hi - SOLE_GEOMETRY_TOL).max()
            if out > 0:
                raise SpecError(spec.source, "feet.sole_offset",
                                f"a sole rectangle ({L} x {W} m) on the geometry of {bn.getName()}"
                                f" (within {SOLE_GEOMETRY_TOL * 1e3:g} mm)",
                                f"{out * 1e3:.0f} mm outside it")
        for sn in bn.getShapeNodes():
            if sn.hasCollisionAspect():
                sn.removeCollisionAspect()
        sn = bn.createShapeNode(dart.dynamics.BoxShape([L, W, SOLE_BOX_THICKNESS]))
        sn.setName(f"{bn.getName()}_sole")
        T = dart.math.Isometry3()
        T.set_rotation(rel.rotation)
        T.set_translation(rel.translation - rel.rotation[:, 2] * SOLE_BOX_THICKNESS / 2)
        sn.setRelativeTransform(T)
        sn.createCollisionAspect()
        sn.createDynamicsAspect()

    def _setup_actuation(self, dart_names: dict, ankle_stiffness, ankle_damping) -> None:
        """SERVO joints; compliant ankles as passive springs; joints outside ik.joints held by
        implicit springs at the posture when the model sets actuation.hold_stiffness."""
        skel, spec = self.skel, self.spec
        for j in range(skel.getNumJoints()):
            jt = skel.getJoint(j)
            if jt.getNumDofs() > 0 and j > 0:
                jt.setActuatorType(dart.dynamics.ActuatorType.SERVO)
        self.servo_gain = spec.servo_gain
        self.ankle_dofs = np.array([dart_names[a] for a in spec.ankle_joints], dtype=int)
        self.compliant = bool(ankle_stiffness) and len(self.ankle_dofs) > 0
        if self.compliant:
            for i in self.ankle_dofs:
                dof = skel.getDof(int(i))
                jt = skel.getJoint(dof.getName())
                jt.setActuatorType(dart.dynamics.ActuatorType.PASSIVE)
                dof.setSpringStiffness(float(ankle_stiffness))
                dof.setDampingCoefficient(float(ankle_damping if ankle_damping is not None
                                                else ANKLE_DAMPING_RATIO * ankle_stiffness))
        self._servo_mask = np.ones(self.ndof, bool)
        self._servo_mask[:6] = False
        # joints the IK never moves: implicit joint springs at the posture (cheaper than servos)
        self.held = []
        if spec.hold_stiffness > 0:
            ikset = set(spec.ik_joints) | set(spec.ankle_joints)
            for j, i in dart_names.items():
                if j in ikset:
                    continue
                dof = skel.getDof(i)
                skel.getJoint(j).setActuatorType(dart.dynamics.ActuatorType.PASSIVE)
                dof.setSpringStiffness(spec.hold_stiffness)
                dof.setDampingCoefficient(spec.hold_damping)
                dof.setRestPosition(float(spec.posture.get(j, 0.0)))
                self._servo_mask[i] = False
                self.held.append(i)
        if self.compliant:
            self._servo_mask[self.ankle_dofs] = False

    def _make_world(self, g: float):
        """Gravity, time step, a 20 m x 20 m ground box with its top at z = 0, friction, the
        model's collision detector, the ground and the robot."""
        spec = self.spec
        world = dart.simulation.World()
        world.setGravity([0.0, 0.0, -g])
        world.setTimeStep(self.dt)
        ground = dart.dynamics.Skeleton(GROUND_NAME)
        gj, gb = ground.createWeldJointAndBodyNodePair()
        gb.setName(GROUND_NAME)
        sn = gb.createShapeNode(dart.dynamics.BoxShape([20.0, 20.0, GROUND_THICKNESS]))
        sn.setName(GROUND_NAME)
        sn.createCollisionAspect()
        sn.createDynamicsAspect().setFrictionCoeff(spec.friction)
        tf = dart.math.Isometry3()
        tf.set_translation([0.0, 0.0, -GROUND_THICKNESS / 2])
        gj.setTransformFromParentBodyNode(tf)
        for bn in self.foot_bodies.values():
            for s in bn.getShapeNodes():
                if s.hasDynamicsAspect():
                    s.getDynamicsAspect().setFrictionCoeff(spec.friction)
        det = {"dart": "DARTCollisionDetector", "ode": "OdeCollisionDetector",
               "bullet": "BulletCollisionDetector"}.get(spec.detector)
        if det is not None:
            world.getConstraintSolver().setCollisionDetector(getattr(dart.collision, det)())
        world.addSkeleton(ground)
        world.addSkeleton(self.skel)
        return world

    def _enable_self_collision(self):
        skel = self.skel
        skel.enableSelfCollisionCheck()
        skel.disableAdjacentBodyCheck()
        opt = self.world.getConstraintSolver().getCollisionOption()
        filt = dart.collision.BodyNodeCollisionFilter()
        if self.spec.srdf is not None:
            for a, b in srdf_disabled_pairs(self.spec.srdf):
                ba, bb = skel.getBodyNode(a), skel.getBodyNode(b)
                if ba is not None and bb is not None:
                    filt.addBodyNodePairToBlackList(ba, bb)
        opt.collisionFilter = filt

    # --- state ------------------------------------------------------------------------------
    def set_configuration(self, q_pin, v_pin=None):
        """Set the DART state from a pinocchio configuration (and velocity, LOCAL base twist)."""
        skel = self.skel
        pos = np.zeros(self.ndof)
        quat = q_pin[3:7]  # x, y, z, w
        R = _quat_to_R(quat)
        T = dart.math.Isometry3()
        T.set_rotation(R)
        T.set_translation(q_pin[0:3])
        pos[:6] = dart.dynamics.FreeJoint.convertToPositions(T)
        pos[self.dart_idx] = q_pin[self.pin_q_idx]
        skel.setPositions(pos)
        vel = np.zeros(self.ndof)
        if v_pin is not None:
            # pinocchio free-flyer v = (linear, angular) in the base frame; DART = (angular, linear)
            vel[:3] = v_pin[3:6]
            vel[3:6] = v_pin[0:3]
            vel[self.dart_idx] = v_pin[self.pin_v_idx]
        skel.setVelocities(vel)

    def configuration(self) -> np.ndarray:
        """The DART state as a pinocchio configuration."""
        skel = self.skel
        q = np.zeros(self.km.model.nq)
        T = skel.getRootBodyNode().getTransform()      # = getWorldTransform, ~5 us cheaper
        q[0:3] = T.translation()
        q[3:7] = _R_to_quat(T.rotation())
        q[self.pin_q_idx] = skel.getPositions()[self.dart_idx]
        return q

    def sole_lowest_z(self) -> float:
        """Lowest world z of the sole collision shapes' corners [m]."""
        return min(float(_world_corners(sn)[:, 2].min())
                   for bn in self.foot_bodies.values() for sn in _box_shapes(bn))

    def sole_corner_z(self) -> dict:
        """Per foot: the four bottom-corner heights [m] of its sole box."""
        return {side: np.sort(_world_corners(sn)[:, 2])[:4]
                for side, bn in self.foot_bodies.items() for sn in _box_shapes(bn)}

    def place_on_ground(self):
        """Shift the base vertically so the lowest sole corner is at z = 0; returns the shift."""
        dz = -self.sole_lowest_z()
        pos = self.skel.getPositions()
        pos[5] += dz  # FreeJoint translation z (world frame)
        self.skel.setPositions(pos)
        return dz

    def com(self):
        return np.asarray(self.skel.getCOM()), np.asarray(self.skel.getCOMLinearVelocity())

    def model_com(self, com=None) -> np.ndarray:
        """Horizontal COM (2,) of the robot *without* the payload at DART's configuration: what
        the controller's kinematic model (which does not know the payload) computes from the
        measured configuration. Exact: the payload sits at its body's centre of mass."""
        c = np.asarray(self.skel.getCOM() if com is None else com)[:2]
        if self._payload_bn is None:
            return c
        m = self._mass_model
        pb = np.asarray(self._payload_bn.getCOM())[:2]
        return ((m + self.payload_kg) * c - self.payload_kg * pb) / m

    def contact_state(self):
        """From DART's last contacts: ZMP (2,) on z=0 [m], total normal force [N], per-foot force.

        The ZMP is the point of the ground where the contact forces' moment has no horizontal
        component: p = sum(c_i f_zi) / sum(f_zi) for contact points c_i on the ground plane (the
        tangential forces at z=0 add no horizontal moment). Each contact is given to the foot
        whose sole shape it touches (by the collision shape's name, not by distance: a swing foot
        passing the stance foot is nearer to some of its corners)."""
        zx, zy, fz_tot, f_left, f_right = self.contact_zmp()
        return np.array([zx, zy]), fz_tot, {"left": f_left, "right": f_right}

    def contact_zmp(self) -> tuple[float, float, float, float, float]:
        """`contact_state` as floats (ZMP x, y [m] (NaN without load), total, left and right
        normal force [N]): the per-tick form, without arrays or dicts."""
        nan = math.nan
        contacts = self.world.getLastCollisionResult().getContacts()
        fz_tot = mx = my = 0.0
        f_left = f_right = 0.0
        if not contacts:
            return nan, nan, 0.0, 0.0, 0.0
        sides = self._contact_side
        for c in contacts:
            # the normal force on the robot is |f_z| whichever object DART lists first
            o1, o2 = c.collisionObject1, c.collisionObject2
            key = (id(o1), id(o2))
            hit = sides.get(key)
            if hit is None:     # names are slow to read: once per pair of collision objects
                s1, s2 = o1.getShapeFrame().getName(), o2.getShapeFrame().getName()
                side = self.sole_shapes.get(s2 if s1 == GROUND_NAME else s1)
                hit = sides[key] = ({"left": 1, "right": 2}.get(side, 0),
                                    o1, o2)      # (the objects are kept: their ids stay valid)
            side = hit[0]
            if not side:                         # another link (collide_all_links) or self
                continue
            # Python floats (item, tolist): the same doubles as numpy's scalars, cheaper sums
            fz = abs(c.force.item(2))
            px, py, _ = c.point.tolist()
            fz_tot += fz
            mx += px * fz
            my += py * fz
            if side == 1:
                f_left += fz
            else:
                f_right += fz
        if fz_tot <= 1e-6:
            return nan, nan, 0.0, f_left, f_right
        return mx / fz_tot, my / fz_tot, fz_tot, f_left, f_right

    def sole_footprints(self) -> dict:
        """Per foot: the (4, 2) ground projection of its sole box's bottom face corners [m]."""
        out = {}
        for side, sn in self._sole_boxes().items():
            T = sn.getWorldTransform()
            out[side] = (self._box_corners[side] @ T.rotation().T + T.translation())[:, :2]
        return out

    def sole_transforms(self) -> tuple:
        """The world transforms (4, 4) of the sole boxes (left, right): what `sole_footprints`
        reads, for recording every tick (`footprints_of`)."""
        b = self._sole_boxes()
        return b["left"].getWorldTransform().matrix(), b["right"].getWorldTransform().matrix()

    def footprints_of(self, side: str, T: np.ndarray) -> np.ndarray:
        """`sole_footprints` of one side from its sole box transforms T (n, 4, 4): (n, 4, 2)."""
        self._sole_boxes()
        c = self._box_corners[side]
        return (np.einsum("kj,nij->nki", c, T[:, :3, :3]) + T[:, None, :3, 3])[..., :2]

    def sole_boxes(self) -> tuple:
        """The sole box shape nodes (left, right): their ``getWorldTransform().matrix()`` is
        what `sole_transforms` reads (the loop reads only the feet in contact)."""
        b = self._sole_boxes()
        return b["left"], b["right"]

    def _sole_boxes(self):
        if not hasattr(self, "_boxes"):
            self._boxes, self._box_corners = {}, {}
            for side, bn in self.foot_bodies.items():
                sn = next(_box_shapes(bn))
                self._boxes[side] = sn
                c = _corners(sn.getShape().getSize())
                self._box_corners[side] = c[c[:, 2] < 0]      # bottom face (the sole)
        return self._boxes

    def foot_poses(self):
        """World (x, y, z, yaw) of each sole frame (DART)."""
        out = {}
        for side, bn in self.foot_bodies.items():
            T = bn.getTransform()                  # = getWorldTransform, ~5 us cheaper
            off = self._sole_offset(side)
            p = T.rotation() @ off + T.translation()
            R = T.rotation() if self._sole_turn is None else T.rotation() @ self._sole_turn
            out[side] = np.array([p[0], p[1], p[2], np.arctan2(R[1, 0], R[0, 0])])
        return out

    def _sole_offset(self, side):
        if not hasattr(self, "_sole_off"):
            m = self.km.model
            self._sole_off = {}
            for s, fr in (("left", self.km.sole_frames["left"]),
                          ("right", self.km.sole_frames["right"])):
                f = m.frames[m.getFrameId(fr)]
                body_frame_name = self.foot_bodies[s].getName()
                # sole frame placement relative to its parent joint; express vs the foot body
                fb = m.frames[m.getFrameId(body_frame_name)]
                self._sole_off[s] = (fb.placement.inverse() * f.placement).translation.copy()
        return self._sole_off[side]

    # --- commands ---------------------------------------------------------------------------
    def command(self, q_ref, dq_ref):
        """Servo velocity commands towards pinocchio (q_ref, dq_ref of the mapped joints):
        ``dq_ref + servo_gain * (q_ref - q)`` on the servo joints, 0 elsewhere."""
        self._command_init()
        di = self._cmd_dart
        cmd = np.zeros(self.ndof)
        cmd[di] = dq_ref[self._cmd_k] + self.servo_gain * (q_ref[self._cmd_pin]
                                                            - self.skel.getPositions()[di])
        self._set_commands(cmd, q_ref)

    def command_step(self, q_ref, q_prev, dt: float, positions=None):
        """`command` with dq_ref = (q_ref - q_prev) / dt of the mapped joints (the loop's form:
        the same numbers, computed on the servo joints only, into one buffer); positions: DART's
        positions now if the caller has read them."""
        self._command_init()
        cp, di, cmd = self._cmd_pin_sel, self._cmd_dart_sel, self._cmd_buf
        q = q_ref[cp]
        pos = self.skel.getPositions() if positions is None else positions
        cmd[di] = (q - q_prev[cp]) / dt + self.servo_gain * (q - pos[di])
        self._set_commands(cmd, q_ref)

    def _command_init(self):
        if not hasattr(self, "_cmd_k"):
            servo = self._servo_mask[self.dart_idx]
            self._cmd_k = np.flatnonzero(servo)                    # mapped joints with a servo
            self._cmd_dart, self._cmd_pin = self.dart_idx[servo], self.pin_q_idx[servo]
            ankle = {int(i): k for k, i in enumerate(self.dart_idx)}
            self._ankle_pin = [int(self.pin_q_idx[ankle[int(i)]]) for i in self.ankle_dofs]
            self._cmd_buf = np.zeros(self.ndof)   # zero outside the servo joints, always
            # the same index sets as slices where they are ranges (views, not gathers)
            self._cmd_pin_sel, self._cmd_dart_sel = index_slice(self._cmd_pin), \
                index_slice(self._cmd_dart)

    def _set_commands(self, cmd, q_ref):
        self.skel.setCommands(cmd)
        if self.compliant:
            skel = self.skel
            for i, k in zip(self.ankle_dofs, self._ankle_pin):
                skel.getDof(int(i)).setRestPosition(float(q_ref[k]))

    def push(self, force_world):
        """External force [N] on the torso body origin for the next step."""
        self.torso.addExtForce(np.asarray(force_world, float), np.zeros(3), False, True)

    def step(self):
        self.world.step()


def _world_corners(sn) -> np.ndarray:
    """World corners (8, 3) [m] of a box shape node."""
    T = sn.getWorldTransform()
    return _corners(sn.getShape().getSize()) @ T.rotation().T + T.translation()


def _quat_to_R(q):
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def _R_to_quat(R):
    import pinocchio as pin
    qq = pin.Quaternion(np.asarray(R))
    qq.normalize()
    return np.array([qq.x, qq.y, qq.z, qq.w])
