"""The CP-MPC: the QP as data, its step solvers and the controller.

* `problem`: `QPProblem`, the condensed parametric QP of eqs. (12)-(20) and its soft variant,
  built once per design in CasADi;
* `status`: `Status` and the tolerances (also emitted into the generated C);
* `types`: `Solution`, `Plan` and the `StepSolver` and `Controller` protocols (one module
  below the others, so that none imports another in a circle);
* `solvers`: the step-solver protocol; `solvers.casadi_conic` the CasADi conic plugins;
* `fallback`: the fallback chain of the Python step, `make_step_solver`;
* `controller`: `HorizonInputs`, `MPCController`, `make_controller`.

Imports `workbench.model`, `workbench.config` and CasADi, nothing above.
"""

from ..config.plugins import CODEGEN_PLUGINS
from .controller import Controller, HorizonInputs, MPCController, Plan, RecordingController
from .fallback import FallbackSolver, make_step_solver, project_halfspaces
from .problem import QPData, QPProblem
from .solvers import Solution, StepSolver
from .solvers.casadi_conic import OPTIONS as PLUGINS
from .solvers.casadi_conic import available as available_plugins
from .status import FEAS_TOL, Status

__all__ = ["CODEGEN_PLUGINS", "Controller", "FEAS_TOL", "FallbackSolver", "HorizonInputs",
           "MPCController", "PLUGINS", "Plan", "QPData", "QPProblem", "RecordingController",
           "Solution", "Status", "StepSolver", "available_plugins", "make_step_solver",
           "project_halfspaces"]
