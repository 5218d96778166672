"""Step solvers: what turns a tick's QP parameters into a verified ZMP plan.

A step solver implements `StepSolver`: ``solve(xi, p_prev, xi_ref, con_a, con_lb, con_ub) ->
Solution`` (parameters as `workbench.mpc.problem.QPProblem.numeric`) and ``reset()`` (both
types defined in `workbench.mpc.types`, re-exported here). The implementations:

* the Python step: `workbench.mpc.fallback.FallbackSolver`, a CasADi conic plugin
  (`casadi_conic`) inside the fallback chain, made for a design by
  `workbench.mpc.fallback.make_step_solver`;
* the compiled C step of a generated package (`workbench.codegen.library.CompiledStep`)
  implements the same protocol and is passed to the controller as ``solver=``.

Which MPC the simulation loops run (the Python controller or the compiled loop controller,
``mpc.backend``) is chosen in one place: `workbench.codegen.loop.choose`.
"""

from __future__ import annotations

from ..types import Solution, StepSolver

__all__ = ["Solution", "StepSolver"]
