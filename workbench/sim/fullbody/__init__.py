"""Full-body validation of a design in DART: the humanoid of a robot model file walks the walk.

Controller stack, closed in the simulation (Sec. 3.6 and 4.2 of the paper)::

    footprints -> CP reference (Sec. 3.5) -> CP-MPC (eq. 20, re-solved every solve_period) -> p_d
    DART contact forces -> measured ZMP p (sensor: delay, noise, sample and hold, low-pass)
    COM reference (x_d, v_d), every tick (``sim.dt``, 1 ms):
        sync    x_d += dt/tau_x (x_m - x_d),  v_d += dt/tau_v (v_m - v_d)   (measured COM state)
        eq.(24) v_d += dt k_f m omega^2 (p - p_d)              (zmp_law "velocity", default)
            or  x_d += dt k_f m omega^2 (p - p_d)              (zmp_law "position", literal)
        LIPM    (x_d, v_d) <- exact step of x'' = omega^2 (x - p_d)        (eq. 3 with p = p_d)
    whole-body IK (pinocchio): COM (x_d, z_com), both soles 6D (swing trajectory with clearance,
        touchdown at the planned time), torso upright         -> joint targets
    SERVO joints track the targets every tick (DART, step sim.dt)

The CP fed back to the MPC is DART's COM position and velocity, xi = c + c' / omega (eq. 6).

Why the COM reference is built this way (the robot is position controlled and its servos are
stiff, so the whole robot moves as the IK says unless it tips over a sole edge):

* The reference is the LIPM *state* driven by the MPC's ZMP: a rigid robot realises
  p = x_d - x_d''/omega^2, so the desired ZMP p_d is produced by the COM acceleration of the
  reference itself. The state is pulled towards the measured COM state (x_m: the COM the
  controller's kinematic model gives for DART's configuration, v_m its rate) with
  com_sync_tau / com_vsync_tau (50 ms). Without a push x_m = x_d and the sync does nothing.
  After a push the robot tips about a sole edge and its COM leaves the reference; a reference
  that ignores this (open loop, ``com_ref = "feedforward"``) keeps commanding the unpushed motion:
  the foot stays tilted, the MPC saturates p_d at the foot edge and the walk falls (9 N s at 2 s:
  falls at 3.65 s). Synced, the reference adopts the pushed state within ~50 ms, so the MPC's
  p_d acts on the real CP.
* Eq. (24) is a position-based force regulator for a robot whose contact force responds to the
  position error through a compliance. Here the force responds to the reference *acceleration*
  (F = m x_d''), one tick later: eq. (24) on the position then feeds the measured ZMP back
  through K omega_f / omega^2 (omega_f: the ZMP filter's bandwidth), unstable above
  k_f ~ 2e-4 with a 10 Hz filter (measured: k_f = 1e-3 gives 140 mm ZMP tracking error). Applied
  to the reference velocity (the rigid-robot form), the loop is p - p_d <- -(k_f m) (p - p_d),
  stable for any sensor delay when k_f m < 1, and it divides slow ZMP errors (swing-leg
  dynamics the LIPM ignores) by 1 + k_f m: default k_f = 5e-3 (k_f m = 0.45).

What a real robot adds, each configurable (``design.dart`` keys ``dart.<name>``, overridden by
``scenario.extra`` keys of the same name; see `OPTIONS`): pushes (force on the torso over a
duration), MPC model mismatch (COM height scale, payload mass the controller does not know), ZMP
sensor noise, delay and low-pass filter, compliant ankles.

A run never raises for the robot's behaviour: falls, NaNs and blow-ups end it with
``fell = True`` and a ``fall_reason``. Bad model input raises `SpecError`.

The parts, one job each: `options` (the options and their checks), `preparation` (robot model,
design for the robot, initial configuration, reachability), `sensor.ZMPSensor`,
`com_reference` (`COMReference`, `FeedforwardReference`), `swing.SwingPlanner` (sole targets),
`monitor` (`FallMonitor`, `SupportMetrics`: ZMP margin, foot slip), `metrics` (trace and
metrics) and `run` (the loop: per tick it works on floats, reads DART's state once and
appends one row of Python floats per record, written into the trace arrays after the loop; the
ZMP margin and the replay's soles and support polygons are computed after it from the recorded
sole transforms; numpy's BLAS runs on one thread meanwhile; every part is timed, see
`run.TIMED`). The push boundary (many runs) is study logic:
`workbench.study.push_boundary`.
"""

from .options import OPTIONS, default_options, resolve_options
from .preparation import Setup, design_for_robot, load_robot, prepare, robot_model_path
from .run import SETTINGS_FILE, make_world, run_fullbody

__all__ = ["OPTIONS", "SETTINGS_FILE", "Setup", "default_options", "design_for_robot", "load_robot",
           "make_world", "prepare", "resolve_options", "robot_model_path", "run_fullbody"]
