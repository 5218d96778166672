"""One table of the QP plugins (`workbench.config.plugins`), read by every list of them; the
Python step of a design made by one factory (`workbench.mpc.fallback.make_step_solver`), the
loops' backend chosen in one place (`workbench.codegen.loop.choose`): no second registry."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from workbench import mpc
from workbench.config import Design
from workbench.config import plugins as table
from workbench.config.design import QP_PLUGINS

ROOT = Path(__file__).resolve().parents[1]


def test_the_table_holds_the_plugins_as_before():
    # behaviour kept: the names and their order (mpc.solver, `workbench list plugins`), the C
    # generators, the options each plugin is loaded with
    assert QP_PLUGINS == ("daqp", "qpoases", "qrqp", "osqp", "proxqp")
    assert table.CODEGEN_PLUGINS == ("daqp", "qrqp")
    from workbench.mpc.solvers.casadi_conic import plugin_options

    assert plugin_options("daqp") == {"error_on_fail": False}
    assert plugin_options("qpoases") == {"error_on_fail": False, "printLevel": "none"}
    assert plugin_options("qrqp")["max_iter"] == 2000
    osqp = plugin_options("osqp", {"osqp": {"max_iter": 5}})
    assert osqp["osqp"]["max_iter"] == 5 and osqp["osqp"]["eps_abs"] == 1e-12
    assert table.PLUGINS["osqp"].options["osqp"]["max_iter"] == 400000  # the table untouched
    assert plugin_options("proxqp")["proxqp"] == {"eps_abs": 1e-11, "verbose": False}


def test_every_list_of_plugins_is_read_from_the_table():
    from workbench.cli.catalog import plugin_rows
    from workbench.codegen import checks

    assert tuple(mpc.PLUGINS) == QP_PLUGINS == tuple(table.PLUGINS)
    assert all(mpc.PLUGINS[n] is p.options for n, p in table.PLUGINS.items())
    assert mpc.CODEGEN_PLUGINS is checks.CODEGEN_PLUGINS is table.CODEGEN_PLUGINS
    rows = plugin_rows()
    assert [r["name"] for r in rows] == list(QP_PLUGINS)
    assert [r["name"] for r in rows if r["generates_c"]] == list(table.CODEGEN_PLUGINS)
    assert set(mpc.available_plugins()) <= set(QP_PLUGINS)


def test_no_other_module_spells_the_list_of_plugins():
    names = set(QP_PLUGINS)
    found = []
    for path in sorted([*(ROOT / "workbench").rglob("*.py"), *(ROOT / "benchmarks").glob("*.py")]):
        if path == Path(table.__file__).resolve() or "templates" in path.parts:
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            items = node.keys if isinstance(node, ast.Dict) else getattr(node, "elts", None)
            if not isinstance(node, (ast.List, ast.Tuple, ast.Set, ast.Dict)) or not items:
                continue
            spelled = {e.value for e in items if isinstance(e, ast.Constant)} & names
            if len(spelled) >= 2:
                found.append(f"{path.relative_to(ROOT)}:{node.lineno} {sorted(spelled)}")
    assert not found, f"plugin lists outside workbench/config/plugins.py: {found}"


def test_the_python_step_of_a_design_is_the_one_factory_and_no_dead_registry_is_left():
    from workbench.mpc import solvers

    assert not hasattr(solvers, "BACKENDS") and not hasattr(solvers, "register_backend")
    d = Design.from_dict({"mpc.solver": "qrqp", "mpc.solver_options": {"max_iter": 50}},
                         source="test")
    own = mpc.make_step_solver(d)
    assert isinstance(own, mpc.FallbackSolver) and own.name == "python/qrqp"
    assert own.qp.options["max_iter"] == 50
    other = mpc.make_step_solver(d, "daqp")  # the design's options are for its own plugin only
    assert other.name == "python/daqp" and "max_iter" not in other.qp.options
    ctrl = mpc.MPCController(d)
    assert ctrl.solver.name == "python/qrqp" and ctrl.solver.qp.options["max_iter"] == 50


@pytest.mark.parametrize("keys", [{"mpc.backend": "python"},
                                  {"mpc.backend": "auto", "mpc.adapt": "location"}])
def test_the_loops_backend_is_chosen_by_codegen_loop_choose(keys):
    from workbench.codegen import loop

    assert loop.choose(Design.from_dict(keys, source="test")).backend == "python"
