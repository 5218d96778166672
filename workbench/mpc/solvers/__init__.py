"""Step solvers: what turns a tick's QP parameters into a verified ZMP plan.

A step solver implements `StepSolver`: ``solve(xi, p_prev, xi_ref, con_a, con_lb, con_ub) ->
Solution`` (parameters as `workbench.mpc.problem.QPProblem.numeric`) and ``reset()``. Backends
register a factory under a name in `BACKENDS`, so the controller never branches on one:

* ``"python"``: `workbench.mpc.fallback.FallbackSolver`, a CasADi conic plugin
  (`casadi_conic`) inside the fallback chain;
* the compiled C step of a generated package (`workbench.codegen.library.CompiledStep`)
  implements the same protocol and is passed to the controller as ``solver=``.

A factory takes (design, plugin) and returns a step solver; ``plugin`` None means the design's.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..status import Status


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
    """The protocol every step backend implements."""

    def solve(self, xi, p_prev, xi_ref, con_a, con_lb, con_ub) -> Solution: ...

    def reset(self) -> None: ...


def _python(design, plugin: str | None = None):
    from ..fallback import FallbackSolver
    from ..problem import QPProblem
    from .casadi_conic import ConicQP

    m = design.mpc
    plugin = plugin or m.solver
    # the design's options are for its own plugin: never forward them to another one
    options = m.solver_options if plugin == m.solver else {}
    problem = QPProblem.for_design(design)
    return FallbackSolver(problem, ConicQP(problem, plugin, options))


#: backend name -> factory(design, plugin) -> StepSolver
BACKENDS: dict[str, Callable] = {"python": _python}


def register_backend(name: str, factory: Callable) -> None:
    """Add a step backend under `name` (a factory (design, plugin) -> StepSolver)."""
    BACKENDS[name] = factory


def make_step_solver(design, backend: str = "python", plugin: str | None = None):
    """The step solver of a design from the backend registered under `backend`."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown MPC backend {backend!r}, expected one of {sorted(BACKENDS)}")
    return BACKENDS[backend](design, plugin)
