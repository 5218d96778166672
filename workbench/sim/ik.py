"""Whole-body kinematics (pinocchio): COM, both soles in 6D, torso orientation.

`KinematicModel` is the free-flyer pinocchio model of the robot's URDF with the names of the model
file checked against it. `WholeBodyIK` solves, by a few warm-started damped Gauss-Newton
iterations with pinocchio's analytic Jacobians, for the configuration that puts the COM, both
soles and the torso orientation where asked; only the free flyer and the model file's
``ik.joints`` move, all other joints stay at the posture.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
from numpy.linalg import _umath_linalg

from workbench.errors import SpecError
from workbench.sim.robot import RobotSpec

LOCAL = pin.LOCAL
#: the LAPACK solve (gesv) behind `numpy.linalg.solve` of a vector right-hand side, without its
#: per-call argument checks (~5 us): the same routine, so the same numbers. The IK's normal
#: matrix is damped positive definite, never singular.
_solve1 = _umath_linalg.solve1


class KinematicModel:
    """pinocchio model + data of a `RobotSpec`, names validated."""

    def __init__(self, spec: RobotSpec):
        self.spec = spec
        src = spec.source
        try:
            self.model = pin.buildModelFromUrdf(str(spec.urdf), pin.JointModelFreeFlyer())
        except Exception as e:  # noqa: BLE001 (pinocchio raises bare exceptions on bad URDF)
            raise SpecError(src, "robot.urdf", "a URDF pinocchio can parse",
                            f"{spec.urdf}: {e}") from None
        m = self.model
        self.joint_names = [m.names[i] for i in range(2, m.njoints)]  # skip universe, root
        for key, frame in (("feet.left_sole_frame", spec.left_sole),
                           ("feet.right_sole_frame", spec.right_sole),
                           ("ik.torso_frame", spec.torso_frame),
                           ("feet.left_body", spec.left_foot_body),
                           ("feet.right_body", spec.right_foot_body)):
            if not m.existFrame(frame):
                raise SpecError(src, key, f"a frame/link of {spec.urdf.name}", frame)
        for j in spec.ik_joints:
            if not m.existJointName(j):
                raise SpecError(src, "ik.joints", f"joint names of {spec.urdf.name}", j)
        for j in spec.ankle_joints:
            if not m.existJointName(j):
                raise SpecError(src, "actuation.ankle_joints",
                                f"joint names of {spec.urdf.name}", j)
        for j in spec.posture:
            if not m.existJointName(j):
                key = "posture.joints" if j in spec.raw.get("posture", {}).get("joints", {}) \
                    else "posture.group_state"
                raise SpecError(src, key, f"joint names of {spec.urdf.name}", j)
        q = pin.neutral(m)
        for j, v in spec.posture.items():
            jt = m.joints[m.getJointId(j)]
            if jt.nq != 1:
                raise SpecError(src, "posture", "1-dof joints only", j)
            lo, hi = m.lowerPositionLimit[jt.idx_q], m.upperPositionLimit[jt.idx_q]
            if not lo - 1e-6 <= v <= hi + 1e-6:
                key = f"posture.joints.{j}" if j in spec.raw.get("posture", {}).get(
                    "joints", {}) else "posture.group_state"
                raise SpecError(src, key, f"{j} within its limits [{lo:.4g}, {hi:.4g}] rad", v)
            q[jt.idx_q] = v
        if any(spec.base_rpy):
            quat = pin.Quaternion(pin.rpy.rpyToMatrix(*spec.base_rpy))
            q[3:7] = [quat.x, quat.y, quat.z, quat.w]
        self.q_posture = q
        # the frames the IK puts on the footprints and keeps upright: the model file's, or
        # frames added at the sole centre (feet.sole_offset, turned by feet.sole_rpy) and with
        # the torso's posture orientation (ik.torso_upright = "posture")
        self.sole_frames = {}
        turn = pin.rpy.rpyToMatrix(*spec.sole_rpy) if any(spec.sole_rpy) else np.eye(3)
        for side, fr in (("left", spec.left_sole), ("right", spec.right_sole)):
            off = spec.sole_offset_of(side)    # in the turned sole frame (feet.sole_rpy)
            if any(off) or any(spec.sole_rpy):
                fr = self._add_frame(fr, f"{fr}__sole_centre",
                                     pin.SE3(turn, turn @ np.array(off)))
            self.sole_frames[side] = fr
        self.torso_ik_frame = spec.torso_frame
        if spec.torso_upright == "posture":
            d = m.createData()
            pin.framesForwardKinematics(m, d, q)
            R = d.oMf[m.getFrameId(spec.torso_frame)].rotation
            self.torso_ik_frame = self._add_frame(spec.torso_frame,
                                                  f"{spec.torso_frame}__upright",
                                                  pin.SE3(R.T.copy(), np.zeros(3)))
        self.data = m.createData()
        self.fid_left = m.getFrameId(self.sole_frames["left"])
        self.fid_right = m.getFrameId(self.sole_frames["right"])
        self.fid_torso = m.getFrameId(self.torso_ik_frame)
        # velocity indices the IK may move: free flyer + ik joints
        iv = list(range(6)) + [m.joints[m.getJointId(j)].idx_v for j in spec.ik_joints]
        self.ik_v = np.array(iv)
        self.mass = float(sum(inert.mass for inert in m.inertias))

    def _add_frame(self, of: str, name: str, rel: pin.SE3) -> str:
        """Add an operational frame `name` at frame `of` * rel; returns its name."""
        m = self.model
        fid = m.getFrameId(of)
        f = m.frames[fid]
        m.addFrame(pin.Frame(name, f.parentJoint, fid, f.placement * rel, pin.FrameType.OP_FRAME))
        return name

    def idx_q(self, joint: str) -> int:
        return self.model.joints[self.model.getJointId(joint)].idx_q

    def fk(self, q):
        """Sole placements (left, right), torso rotation and COM (3,) at q."""
        m, d = self.model, self.data
        pin.forwardKinematics(m, d, q)
        pin.updateFramePlacements(m, d)
        com = pin.centerOfMass(m, d, q, False)
        return (d.oMf[self.fid_left].copy(), d.oMf[self.fid_right].copy(),
                d.oMf[self.fid_torso].rotation.copy(), com.copy())


class _Reduced:
    """The free flyer and the IK joints of a model as a pinocchio model of their own: the other
    joints locked at a configuration (their bodies merged into their parents, so COM and frames
    are those of the full model at that configuration), with the q / v index maps back."""

    def __init__(self, km: KinematicModel, q_lock: np.ndarray):
        m = km.model
        keep = set(km.spec.ik_joints)
        lock = [j for j in range(2, m.njoints) if m.names[j] not in keep]
        self.model = mr = pin.buildReducedModel(m, lock, q_lock)
        self.data = mr.createData()
        names = [mr.names[j] for j in range(2, mr.njoints)]
        self.q_idx = np.r_[np.arange(7), [m.joints[m.getJointId(n)].idx_q for n in names]]
        self.v_idx = np.r_[np.arange(6), [m.joints[m.getJointId(n)].idx_v for n in names]]
        locked = np.ones(m.nq, bool)
        locked[self.q_idx] = False
        self.locked_q = np.flatnonzero(locked)
        self.q_lock = q_lock[self.locked_q].copy()
        self.fid_left = mr.getFrameId(km.sole_frames["left"])
        self.fid_right = mr.getFrameId(km.sole_frames["right"])
        self.fid_torso = mr.getFrameId(km.torso_ik_frame)
        # the index sets as slices where they are ranges (TALOS: q[:19] moves, q[19:] locked)
        self.q_sel, self.lock_sel = index_slice(self.q_idx), index_slice(self.locked_q)
        self.q_lock_bytes = self.q_lock.tobytes()

    def at_locks(self, q0) -> bool:
        """Whether q0's locked joints are at the locks (bitwise equal first, then by value)."""
        q = q0[self.lock_sel]
        return q.tobytes() == self.q_lock_bytes or bool((q == self.q_lock).all())


def index_slice(idx: np.ndarray):
    """idx (1-D integer indices) as a slice if it is a contiguous ascending range, else idx:
    indexing with it gives the same numbers, as a view instead of a gather."""
    n = len(idx)
    if n and np.array_equal(idx, np.arange(idx[0], idx[0] + n)):
        return slice(int(idx[0]), int(idx[0]) + n)
    return idx


class WholeBodyIK:
    """Damped Gauss-Newton IK on COM (3), left sole (6), right sole (6), torso orientation (3).

    `solve` works on the reduced model of the free flyer and the IK joints (`_Reduced`, built
    at the first configuration whose other joints are all at the posture: then it is the same
    problem, with 18 instead of 38 velocities for TALOS and no column selection); a
    configuration whose other joints differ is solved on the full model.

    Args:
        km: the kinematic model.
        w_foot, w_com, w_torso: task weights (feet exact, torso softest).
        damping: Levenberg damping added to the normal matrix.
    """

    def __init__(self, km: KinematicModel, w_foot=10.0, w_com=3.0, w_torso=0.3, damping=1e-6):
        self.km = km
        self.w = np.r_[np.full(6, w_foot), np.full(6, w_foot), np.full(3, w_com),
                       np.full(3, w_torso)]
        self.damping = damping
        self._J = np.zeros((18, km.model.nv))
        self._Jc = np.zeros((18, len(km.ik_v)))
        self._e = np.zeros(18)
        self._dv = np.zeros(km.model.nv)
        self._damp = damping * np.eye(len(km.ik_v))
        self._w_col, self._neg_w = self.w[:, None], -self.w
        self._red: _Reduced | None = None

    def residual(self, q, com, left: pin.SE3, right: pin.SE3, torso_R, cols=None):
        """Task error (18,) [m, rad] and its Jacobian (18, nv) (or only the columns `cols`)."""
        km = self.km
        J = self._J if cols is None else self._Jc
        return self._residual(km.model, km.data, (km.fid_left, km.fid_right, km.fid_torso), q,
                              com, left, right, torso_R, J,
                              slice(None) if cols is None else cols)

    def _residual(self, m, d, fids, q, com, left, right, torso_R, J, sel):
        """`residual` on model m (data d, frame ids (left, right, torso)) into J."""
        pin.computeJointJacobians(m, d, q)
        Jcom = pin.jacobianCenterOfMass(m, d, False)    # from the joint Jacobians just computed
        e = self._e
        for k, (fid, target) in enumerate(((fids[0], left), (fids[1], right))):
            err = target.actInv(pin.updateFramePlacement(m, d, fid))     # M_target^-1 M
            e[6 * k:6 * k + 6] = pin.log6(err).vector
            J[6 * k:6 * k + 6] = pin.Jlog6(err) @ pin.getFrameJacobian(m, d, fid, pin.LOCAL)[:, sel]
        e[12:15] = d.com[0] - com
        J[12:15] = Jcom[:, sel]
        er = torso_R.T @ pin.updateFramePlacement(m, d, fids[2]).rotation
        e[15:18] = pin.log3(er)
        J[15:18] = pin.Jlog3(er) @ pin.getFrameJacobian(m, d, fids[2], pin.LOCAL)[3:6, sel]
        return e, J

    def _reduced_for(self, q0) -> _Reduced | None:
        """The reduced model if q0's non-IK joints are at its locks (built at the first q0)."""
        if self._red is None:
            self._red = _Reduced(self.km, np.asarray(q0, float))
        red = self._red
        return red if red.at_locks(q0) else None

    def solve(self, q0, com, left, right, torso_R, iters=2, tol=1e-7, final_check=True):
        """A few Gauss-Newton steps from q0; returns (q, task error norm).

        With final_check False the norm is the one before the last step (one evaluation less)."""
        red = self._reduced_for(q0)
        if red is None:
            return self._solve_full(q0, com, left, right, torso_R, iters, tol, final_check)
        qr = q0[red.q_sel]
        nrm = np.inf
        moved = converged = False
        for _ in range(iters):
            e, Js = self._residual_reduced(red, qr, com, left, right, torso_R)
            nrm = math.sqrt(e @ e)
            if nrm < tol:
                converged = True
                break
            Js *= self._w_col
            H = Js.T @ Js
            H += self._damp
            # -H^-1 J^T W e: the right-hand side negated instead of the solution (exactly the
            # same numbers: rounding is symmetric in the sign)
            qr = pin.integrate(red.model, qr, _solve1(H, Js.T @ (self._neg_w * e),
                                                      signature="dd->d"))
            moved = True
        if not moved:
            return q0, nrm
        if final_check and not converged:
            e, _ = self._residual_reduced(red, qr, com, left, right, torso_R)
            nrm = math.sqrt(e @ e)
        out = q0.copy()
        out[red.q_sel] = qr
        return out, nrm

    def _residual_reduced(self, red: _Reduced, qr, com, left, right, torso_R):
        """`_residual` on the reduced model, the same operations in the same order (so the
        same numbers) without its generic frame loop and column selection: the per-tick form."""
        m, d, J, e = red.model, red.data, self._Jc, self._e
        pin.computeJointJacobians(m, d, qr)
        Jcom = pin.jacobianCenterOfMass(m, d, False)
        err = left.actInv(pin.updateFramePlacement(m, d, red.fid_left))
        e[0:6] = pin.log6(err).vector
        np.matmul(pin.Jlog6(err), pin.getFrameJacobian(m, d, red.fid_left, LOCAL), out=J[0:6])
        err = right.actInv(pin.updateFramePlacement(m, d, red.fid_right))
        e[6:12] = pin.log6(err).vector
        np.matmul(pin.Jlog6(err), pin.getFrameJacobian(m, d, red.fid_right, LOCAL), out=J[6:12])
        np.subtract(d.com[0], com, out=e[12:15])
        J[12:15] = Jcom
        er = torso_R.T @ pin.updateFramePlacement(m, d, red.fid_torso).rotation
        e[15:18] = pin.log3(er)
        np.matmul(pin.Jlog3(er), pin.getFrameJacobian(m, d, red.fid_torso, LOCAL)[3:6],
                  out=J[15:18])
        return e, J

    def _solve_full(self, q0, com, left, right, torso_R, iters, tol, final_check):
        """`solve` on the full model (the IK joints' columns)."""
        km = self.km
        q = q0
        iv = km.ik_v
        w = self.w
        nrm = np.inf
        dv = self._dv
        for _ in range(iters):
            e, Js = self.residual(q, com, left, right, torso_R, cols=iv)
            nrm = float(np.sqrt(e @ e))
            if nrm < tol:
                return q, nrm
            Js *= w[:, None]
            H = Js.T @ Js
            H += self._damp
            dv[iv] = np.linalg.solve(H, Js.T @ (w * e))
            q = pin.integrate(km.model, q, -dv)
        if final_check:
            e, _ = self.residual(q, com, left, right, torso_R, cols=iv)
            nrm = float(np.sqrt(e @ e))
        return q, nrm

    def error(self, q, com, left, right, torso_R) -> np.ndarray:
        e, _ = self.residual(q, com, left, right, torso_R)
        return e.copy()

    def within_limits(self, q, margin=0.0):
        """Names of IK joints at or beyond their position limits (minus margin) at q."""
        m = self.km.model
        out = []
        for j in self.km.spec.ik_joints:
            jt = m.joints[m.getJointId(j)]
            i = jt.idx_q
            if q[i] < m.lowerPositionLimit[i] + margin or q[i] > m.upperPositionLimit[i] - margin:
                out.append(j)
        return out


def foot_pose(x, y, yaw, z) -> pin.SE3:
    """Sole placement with the sole flat at height z."""
    return pin.SE3(yaw_rotation(yaw), np.array([x, y, z]))


def yaw_rotation(yaw) -> np.ndarray:
    """Rotation (3, 3) by yaw [rad] about the vertical."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
