"""The types the MPC's modules hand each other: a step's `Solution`, a tick's `Plan`, and the
`StepSolver` and `Controller` protocols.

They live here, below every other module of `workbench.mpc`, so that the solvers, the fallback
chain and the controllers import them from one place and never each other in a circle
(`tests/test_layers.py` fails on an import cycle between modules). The old homes re-export
them: `workbench.mpc.solvers` (`Solution`, `StepSolver`), `workbench.mpc.controller`
(`Plan`, `Controller`), and `workbench.mpc` all four.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..model.reference import CPReference
from .status import Status


@dataclass(frozen=True)
class Solution:
    """Result of one MPC step: P (M, 2) planned ZMPs [m], status, QPs solved, wall time [s],
    the QP plugin's own status text."""

    P: np.ndarray
    status: Status
    n_qp: int
    solve_time: float
    plugin_status: str = ""

    @property
    def p(self) -> np.ndarray:
        return self.P[0]

    @property
    def ok(self) -> bool:
        return self.status == Status.OK


class StepSolver(Protocol):
    """The protocol every step backend implements: ``solve`` takes the tick's parameters
    (`workbench.mpc.problem.QPProblem.numeric`), ``reset`` forgets any warm start."""

    def solve(self, xi, p_prev, xi_ref, con_a, con_lb, con_ub) -> Solution: ...

    def reset(self) -> None: ...


@dataclass(frozen=True)
class Plan:
    """One controller tick: the ZMP to apply and the whole plan."""

    t: float               # solve time [s]
    p: np.ndarray          # (2,) desired ZMP [m]
    P: np.ndarray          # (M, 2) planned ZMPs [m]
    t_control: np.ndarray  # (M,) start time of each control sample [s]
    status: Status
    solve_time: float      # [s]
    n_qp: int


class Controller(Protocol):
    """What the simulations drive: a CP reference and a step from the measured CP."""

    reference: CPReference

    def step(self, t: float, xi, p_prev) -> Plan: ...
