"""Input checks of code generation, done before any work: plugin, output directory, compiler.

Also what marks a directory as a generated package (`MARKER`, `GENERATOR`) and `BuildError`,
the one-line error of a missing tool or a failing build.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import casadi as ca

from ..config import Design
from ..errors import SpecError, WorkbenchError
from ..mpc import CODEGEN_PLUGINS, PLUGINS

#: the metadata file of a package (what it is, for refusing foreign directories)
MARKER = "cpmpc_package.json"
#: the ``generator`` of a package's metadata
GENERATOR = "workbench.codegen"
#: the code-generating plugin when neither the design nor the caller names one
FALLBACK_SOLVER = "daqp"


class BuildError(WorkbenchError, RuntimeError):
    """The C compiler is missing or the package does not build / pass its test (one line);
    the command line exits with status 2."""

    exit_status = 2


def _plugin_list() -> str:
    return ", ".join(CODEGEN_PLUGINS)


def check_solver(solver: str, source: str = "<codegen>", key: str = "solver") -> str:
    """Refuse up front a plugin CasADi cannot generate C for."""
    if solver not in CODEGEN_PLUGINS:
        known = "" if solver in PLUGINS else " (not a QP plugin of workbench.mpc)"
        raise SpecError(source, key, "a QP plugin CasADi can generate C code for: "
                        + _plugin_list() + known, solver)
    if not ca.has_conic(solver):
        raise SpecError(source, key, f"a plugin this casadi build loads ({solver} is missing)",
                        solver)
    return solver


def default_solver(design: Design, fallback: str | None = FALLBACK_SOLVER) -> str:
    """The plugin to generate C for: ``codegen.solver`` of the design, else the design's own
    ``mpc.solver`` if it generates C, else `fallback` (SpecError if that is None)."""
    solver = design.codegen.get("solver") or (
        design.mpc.solver if design.mpc.solver in CODEGEN_PLUGINS else fallback)
    if solver is None:
        raise SpecError(design.source, "codegen.solver", "a plugin CasADi can generate C for ("
                        + _plugin_list() + f"); mpc.solver is {design.mpc.solver!r}")
    return solver


def check_solver_options(design: Design, solver: str) -> None:
    """Refuse ``mpc.solver_options`` the generated step cannot take (daqp: none). The options
    reach the generated solver as they reach the Python step: only for the design's own
    plugin (`workbench.mpc.solvers`)."""
    if solver == "daqp" and design.mpc.solver == solver and design.mpc.solver_options:
        raise SpecError(design.source, "mpc.solver_options", "no options for daqp code "
                        "generation (the C step uses DAQP's defaults, as the Python one)",
                        dict(design.mpc.solver_options))


def is_package(path: Path) -> bool:
    """Whether `path` holds a package written by this generator."""
    m = Path(path) / MARKER
    try:
        return json.loads(m.read_text()).get("generator") == GENERATOR
    except (OSError, ValueError, AttributeError):
        return False


def check_out_dir(out_dir: Path, force: bool, source: str = "<codegen>") -> None:
    """Refuse a file, a path under a file, a non-empty directory that is not a package of this
    generator (its `MARKER`) with or without `force`, and a previous package without `force`
    (with it, only the files the package's manifest names are replaced)."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise SpecError(source, "out", "a directory path (it is a file)", str(out_dir))
    above = next((p for p in out_dir.parents if p.exists()), None)
    if above is not None and not above.is_dir():
        raise SpecError(source, "out", f"a path under a directory ({above} is a file)",
                        str(out_dir))
    try:
        names = sorted(p.name for p in out_dir.iterdir()) if out_dir.is_dir() else []
    except OSError as err:
        raise SpecError(source, "out", "a readable directory", f"{out_dir}: "
                        f"{err.strerror}") from None
    if not names:
        return
    if not is_package(out_dir):
        shown = ", ".join(names[:3]) + (", ..." if len(names) > 3 else "")
        raise SpecError(source, "out", "a new or empty directory, or a previous package of "
                        f"this tool ({MARKER}): --force replaces only the files of such a "
                        "package; this tool did not create this one and writes nothing into "
                        f"it (it holds {shown})", str(out_dir))
    if not force:
        raise SpecError(source, "out", "a new or empty directory: it holds a package of this "
                        "tool; --force replaces the files the tool wrote there and keeps the "
                        "files you added", str(out_dir))


#: the plugins whose C code the adapting (location, location_timing) step is generated for
ADAPT_SOLVERS = ("daqp",)
#: the adapting modes whose step is generated (with "none")
ADAPT_MODES = ("location", "location_timing")
#: the NLP solver of location_timing whose iterations the C step runs
TIMING_NLP_SOLVER = "gauss_newton"


def check_adapt(adapt: str, source: str = "<codegen>", nlp_solver: str = TIMING_NLP_SOLVER
                ) -> None:
    """Refuse up front a design whose step cannot be generated: ``location_timing`` with an
    ``mpc.nlp_solver`` other than gauss_newton (IPOPT and sqpmethod stay Python reference
    solvers; the Gauss-Newton QPs are generated, and so are ``location`` and ``none``)."""
    if adapt == "location_timing" and nlp_solver != TIMING_NLP_SOLVER:
        raise SpecError(source, "mpc.nlp_solver", "gauss_newton for C code generation of "
                        "mpc.adapt = location_timing (ipopt and sqpmethod are Python reference "
                        "solvers; their C step is not generated)", nlp_solver)


def check_adapt_solver(adapt: str, solver: str, source: str = "<codegen>",
                       key: str = "solver") -> None:
    """Refuse a plugin the adapting step is not generated for (daqp only)."""
    if adapt in ADAPT_MODES and solver not in ADAPT_SOLVERS:
        raise SpecError(source, key, f"daqp for a design with mpc.adapt = {adapt} (its C step "
                        f"is generated for {', '.join(ADAPT_SOLVERS)} only)", solver)


def check_inputs(design: Design, out_dir, solver: str | None, force: bool,
                 need_compiler: bool) -> tuple[str, Path]:
    """Every check of `generate_package`, in order, before any work: the plugin (default
    `FALLBACK_SOLVER`), the output directory, the design's options, the compiler.

    Returns (solver, out_dir resolved).
    """
    check_adapt(design.mpc.adapt, design.source, design.mpc.nlp_solver)
    solver = check_solver(solver or FALLBACK_SOLVER, design.source, "solver")
    check_adapt_solver(design.mpc.adapt, solver, design.source)
    out_dir = Path(out_dir).resolve()
    check_out_dir(out_dir, force, design.source)
    check_solver_options(design, solver)
    if need_compiler:
        compiler()
    return solver, out_dir


def compiler() -> str:
    """The C compiler command (``$CC`` or ``cc``); BuildError if it is not there."""
    cc = os.environ.get("CC", "cc")
    if shutil.which(cc.split()[0]) is None:
        raise BuildError(f"C compiler {cc!r} not found (install gcc or set CC)")
    return cc
