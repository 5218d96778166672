"""The CP-MPC of a design on a walk, tick by tick: one `Controller` protocol for every backend.

Per tick the controller evaluates the CP reference over the schedule's prediction samples and
the support constraints at the start of its control samples (`HorizonInputs`: numpy only, no
CasADi), hands them to a step solver (`workbench.mpc.solvers`) and returns a `Plan`.
"""

from __future__ import annotations

import numpy as np

from ..model.reference import CPReference
from .fallback import make_step_solver
from .types import Controller, Plan, StepSolver

__all__ = ["Controller", "HorizonInputs", "MPCController", "Plan", "RecordingController",
           "make_controller"]


class HorizonInputs:
    """The QP parameters of a tick from the walk, the CP reference and the schedule.

    Args:
        design: a `workbench.config.Design` (schedule, omega, ``mpc.preview``, ``mpc.ds_polygon``).
        walk: its walk (default ``design.make_walk()``).
    """

    def __init__(self, design, walk=None):
        self.walk = walk if walk is not None else design.make_walk()
        self.schedule = design.schedule
        self.mode = design.mpc.ds_polygon
        self.reference = CPReference(self.walk, design.omega, design.mpc.preview)
        self.t_control = self.schedule.control_starts()   # relative to the solve time [s]
        self.t_pred = self.schedule.prediction_times()    # ends of the prediction samples [s]

    def __call__(self, t: float, xi, p_prev) -> tuple:
        """(xi, p_prev, xi_ref (Np, 2), con_a (M R, 2), con_lb, con_ub (M R,)) at time t [s]."""
        xi_ref = self.reference.xi(t + self.t_pred, t_now=t)
        c = self.walk.constraints(t + self.t_control, self.mode)
        return (np.asarray(xi, float), np.asarray(p_prev, float), xi_ref,
                c.a.reshape(-1, 2), c.lb.ravel(), c.ub.ravel())


class MPCController:
    """The CP-MPC of a design on a walk: CP reference, support constraints, step solver.

    Args:
        design: a `workbench.config.Design`.
        walk: its walk (default ``design.make_walk()``).
        plugin: QP plugin of the Python step (default the design's ``mpc.solver``; the design's
            ``mpc.solver_options`` apply only to its own plugin).
        solver: a ready `StepSolver` (e.g. a compiled C step) instead of the Python one.
    """

    def __init__(self, design, walk=None, plugin: str | None = None,
                 solver: StepSolver | None = None):
        self.design = design
        self.inputs = HorizonInputs(design, walk)
        self.walk, self.schedule = self.inputs.walk, self.inputs.schedule
        self.reference = self.inputs.reference
        self.solver = solver if solver is not None else make_step_solver(design, plugin)

    def qp_inputs(self, t: float, xi, p_prev) -> tuple:
        """The step solver's parameters at time t [s] (see `HorizonInputs`)."""
        return self.inputs(t, xi, p_prev)

    def step(self, t: float, xi, p_prev) -> Plan:
        """Solve at time t [s] from the measured CP xi (2,) and the last applied ZMP p_prev."""
        sol = self.solver.solve(*self.inputs(t, xi, p_prev))
        return Plan(float(t), sol.p.copy(), sol.P, t + self.inputs.t_control, sol.status,
                    sol.solve_time, sol.n_qp)


def make_controller(design, walk=None, plugin: str | None = None):
    """The Python MPC of a design: `MPCController`, or the adapting one of
    `workbench.mpc.adapt_controller` when ``mpc.adapt`` is not "none"."""
    if design.mpc.adapt != "none":
        from .adapt_controller import AdaptiveController

        return AdaptiveController(design, walk, plugin)
    return MPCController(design, walk, plugin)


class RecordingController:
    """A controller that records the step solver's parameters of every tick it solves.

    ``ticks`` is a list of (tag, t, parameters) with the parameters of `HorizonInputs`.
    """

    def __init__(self, ctrl: MPCController, tag: str = "", ticks: list | None = None):
        self.ctrl, self.tag = ctrl, tag
        self.ticks = ticks if ticks is not None else []
        self.reference = ctrl.reference

    def step(self, t: float, xi, p_prev) -> Plan:
        self.ticks.append((self.tag, float(t), self.ctrl.qp_inputs(t, xi, p_prev)))
        return self.ctrl.step(t, xi, p_prev)
