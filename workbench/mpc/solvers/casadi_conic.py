"""Backend: one QP of a `QPProblem` solved by a CasADi conic plugin (daqp, qpOASES, ...).

Each plugin gets the options that make it quiet and accurate enough to agree within 1e-6 m on
these QPs (cond(H) ~ 1e6); a design's ``mpc.solver_options`` are merged into them, nested tables
merged key by key. Every solve reads the plugin's status and checks the solution (finite, every
row within `FEAS_TOL`): a plugin returns finite garbage with a failure status on an infeasible
QP, so an unchecked solution is never returned.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ...config.plugins import PLUGINS
from ..problem import QPProblem
from ..status import holds

#: plugin -> the options this project sets (merged under the user's), from the one table
#: `workbench.config.plugins.PLUGINS`
OPTIONS: dict[str, dict] = {name: p.options for name, p in PLUGINS.items()}


def available() -> list[str]:
    """Plugins this CasADi build can load."""
    return [p for p in OPTIONS if ca.has_conic(p)]


def plugin_options(plugin: str, options: dict | None = None) -> dict:
    """This project's options of the plugin with `options` merged in (nested tables per key)."""
    if plugin not in OPTIONS:
        raise ValueError(f"unknown QP plugin {plugin!r}, expected one of {sorted(OPTIONS)}")
    opts = {"error_on_fail": False, **OPTIONS[plugin]}
    for k, v in (options or {}).items():
        opts[k] = {**opts[k], **v} if isinstance(v, dict) and isinstance(opts.get(k), dict) else v
    return opts


def make_conic(name: str, plugin: str, H: ca.DM, A_sp: ca.Sparsity, options: dict | None):
    """A CasADi conic solver of the plugin with this project's options merged with `options`."""
    return ca.conic(name, plugin, {"h": H.sparsity(), "a": A_sp}, plugin_options(plugin, options))


@dataclass(frozen=True)
class QPResult:
    """x (the solution) or None if the QP failed, and the plugin's own status text."""

    x: np.ndarray | None
    plugin_status: str


def _error(e: RuntimeError) -> QPResult:
    return QPResult(None, f"error: {str(e).splitlines()[-1][:120]}")


class ConicQP:
    """The main and the soft QP of a problem, each a CasADi conic solver of one plugin."""

    def __init__(self, problem: QPProblem, plugin: str = "daqp", options: dict | None = None):
        self.problem, self.plugin, self.options = problem, plugin, dict(options or {})
        self.main = make_conic("cpmpc_qp", plugin, problem.H, problem.A_sparsity, options)
        self.soft = make_conic("cpmpc_qp_soft", plugin, problem.H_soft,
                               problem.A_soft_sparsity, options)

    def solve(self, g, A, lba, uba, x0=None, check=None) -> QPResult:
        """The main QP with these bounds; ``check`` = (lo, hi) of the rows to verify (default
        all of lba, uba)."""
        kw = {"h": self.problem.H, "g": g, "a": self.problem.A_dm(A), "lba": lba, "uba": uba}
        if x0 is not None:
            kw["x0"] = x0
        try:
            sol = self.main(**kw)
        except RuntimeError as e:  # ill-posed input (e.g. lb > ub): a failed solve
            return _error(e)
        stats = self.main.stats()
        st = str(stats.get("return_status", ""))
        x = np.array(sol["x"]).ravel()
        if not stats.get("success", False) or not np.all(np.isfinite(x)):
            return QPResult(None, st)
        Ax = A @ x
        lo, hi = (lba, uba) if check is None else check
        n = len(lo)
        if not holds(Ax[:n], lo, hi):  # a NaN row (NaN in con_a) holds nowhere
            return QPResult(None, st + " (constraint check failed)")
        return QPResult(x, st)

    def solve_soft(self, g, A, lb, ub) -> QPResult:
        """The soft QP (ZMP rows with slack, no terminal equality); returns the 2M ZMPs."""
        try:
            sol = self.soft(**self.problem.soft(A, g, lb, ub))
        except RuntimeError as e:
            return _error(e)
        stats = self.soft.stats()
        x = np.array(sol["x"]).ravel()
        st = str(stats.get("return_status", ""))
        if not stats.get("success", False) or not np.all(np.isfinite(x)):
            return QPResult(None, st)
        return QPResult(x[: 2 * self.problem.M], st)
