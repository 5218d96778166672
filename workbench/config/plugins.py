"""The QP plugins: the one table of the CasADi conic plugins a design may name.

Each `QPPlugin` holds what the workbench knows of a plugin: its name (the vocabulary of
``mpc.solver``, checked here in `workbench.config`), the options this project sets when it loads
it (quiet, and tight enough to agree within 1e-6 m on these QPs, cond(H) ~ 1e6; merged under a
design's ``mpc.solver_options`` by `workbench.mpc.solvers.casadi_conic.plugin_options`), and
whether CasADi's C code generation works with it (the ``codegen`` stage and the compiled loops).
Every list of plugins in the package is read from `PLUGINS`: `QP_PLUGINS` (the names, in
order), `CODEGEN_PLUGINS`, `workbench.mpc.PLUGINS` (the options by name), `workbench list
plugins`, `benchmarks/bench_plugins.py`. Plain data: nothing here loads a solver.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class QPPlugin:
    """One CasADi conic plugin.

    Args:
        name: the plugin's CasADi name (``casadi.conic(..., name, ...)``).
        options: the options this project sets, under the design's own.
        generates_c: whether CasADi generates C code for it (see DESIGN.md).
    """

    name: str
    options: dict = field(default_factory=dict)
    generates_c: bool = False


#: name -> plugin, in the order every listing shows them
PLUGINS: dict[str, QPPlugin] = {p.name: p for p in (
    QPPlugin("daqp", {}, generates_c=True),
    QPPlugin("qpoases", {"printLevel": "none"}),
    QPPlugin("qrqp", {"print_iter": False, "print_header": False, "print_info": False,
                      "max_iter": 2000}, generates_c=True),
    # OSQP (ADMM) needs unscaled, very tight termination to agree with the active-set plugins
    QPPlugin("osqp", {"osqp": {"verbose": False, "eps_abs": 1e-12, "eps_rel": 1e-12,
                               "scaling": 0, "check_termination": 5, "max_iter": 400000,
                               "polishing": False, "eps_prim_inf": 1e-9,
                               "eps_dual_inf": 1e-9}}),
    QPPlugin("proxqp", {"proxqp": {"eps_abs": 1e-11, "verbose": False}}),
)}
#: the plugin names a design may give ``mpc.solver``
QP_PLUGINS: tuple[str, ...] = tuple(PLUGINS)
#: the plugins whose CasADi C code generation works
CODEGEN_PLUGINS: tuple[str, ...] = tuple(n for n, p in PLUGINS.items() if p.generates_c)
