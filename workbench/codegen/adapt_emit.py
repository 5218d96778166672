"""The sources of a package of a design that adapts its footprints (``mpc.adapt = "location"``).

Everything comes from the design's `workbench.mpc.adapt.LocationQP` and the two conic solvers
of its `LocationSolver` (the options the Python step uses): CasADi generates the QP data of a
tick (``cpmpc_adapt_qp_data``: H, g, A, bounds; H is a tick parameter here), its soft variant
(``cpmpc_adapt_soft_data``) and the solver calls (``cpmpc_adapt_qp``, ``cpmpc_adapt_qp_soft``,
which take H per call). The step itself is the template ``templates/adapt/cpmpc_adapt.c``, a
separate small step beside the fixed designs' ``cpmpc.c`` (which stays as it is): the chain of
`LocationSolver.solve` in C. The Makefile and CMake file are the fixed designs' templates with
this package's sources.

A design with ``mpc.adapt = "location_timing"`` (``mpc.nlp_solver = "gauss_newton"``) gets the
same package plus its timing step: CasADi generates the Gauss-Newton QP data of
`workbench.mpc.adapt_timing.TimingNLP` (``cpmpc_timing_gn_data``: H, g, A, bounds at a
linearisation point) and its QP solver call (``cpmpc_timing_gn``), and the template
``templates/adapt/cpmpc_timing.c`` runs the location step, then the Gauss-Newton iterations
(`TimingNLP.gauss_newton`) in C (the first QP from the location QP of the tick, its touchdown
column by hand from the schedule's ``cpmpc_pred_sqrt_q`` and ``cpmpc_pred_control``);
``cpmpc.h`` declares ``cpmpc_timing_step`` (``templates/adapt/cpmpc_timing.h.in``).
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np

from ..config import Design
from ..mpc.adapt import AdaptInputs, LocationQP, LocationSolver
from ..mpc.adapt_timing import GN_PROX
from ..mpc.status import FEAS_TOL, Status, c_status_defines, c_tolerance_defines
from .build import daqp_arena_bytes, step_sources
from .checks import GENERATOR
from .emit import (
    SPARSITY_DECLARATION,
    TEMPLATES,
    c_array,
    copy_daqp,
    ctx_bound,
    data_file,
    generate_c,
    solver_section,
)

ADAPT_TEMPLATES = TEMPLATES / "adapt"
#: templates of ``templates/adapt`` copied as they are
ADAPT_TEMPLATE_FILES = ("cpmpc_adapt.c", "cpmpc_test.c", "cpmpc_bench.c", "vectors.h",
                        "cpmpc_warm.h")
#: the timing step's template (location_timing packages)
TIMING_TEMPLATE = "cpmpc_timing.c"
#: the timing part of cpmpc.h (rendered into its ``@TIMING_API@``)
TIMING_HEADER = ADAPT_TEMPLATES / "cpmpc_timing.h.in"
#: templates of ``templates/`` shared with the fixed designs' packages, copied as they are
SHARED_FILES = ("heapcheck.c", "cpmpc_arena.h", "cpmpc_check.h", "cpmpc_ctx_test.c")
#: package file -> its template (in ``templates/`` or ``templates/adapt``)
ADAPT_RENDERED = {"cpmpc.h": "adapt/cpmpc.h", "Makefile": "Makefile.in",
                  "CMakeLists.txt": "CMakeLists.txt.in", "README.md": "adapt/README.md.in"}


def location_solver(design: Design, solver: str) -> LocationSolver:
    """The Python step of the design with this plugin (its options only for the design's own
    plugin, as `AdaptiveController` passes them)."""
    m = design.mpc
    return LocationSolver(LocationQP.for_design(design), solver,
                          m.solver_options if solver == m.solver else {})


def timing_nlp(design: Design, problem: LocationQP | None = None, solver: str | None = None):
    """The `TimingNLP` of a location_timing design (its Gauss-Newton QP and its solver: the
    plugin ``solver``, default the design's ``mpc.solver``, with the design's options only for
    its own plugin, as `location_solver`)."""
    from ..mpc.adapt_timing import TimingNLP

    if solver is not None and solver != design.mpc.solver:
        design = design.with_updates(**{"mpc.solver": solver, "mpc.solver_options": {}})
    problem = problem or LocationQP.for_design(design)
    return TimingNLP(design, problem, AdaptInputs(design, design.make_walk()))


def n_location_params(pb: LocationQP) -> int:
    """Doubles of the location parameters (`PARAM_NAMES`, flattened)."""
    return sum(int(s.numel()) for s in pb.param_syms)


def timing_defines(tn) -> list[str]:
    """The Gauss-Newton numbers of cpmpc_config.h (sizes of its QP, its options)."""
    H, A = tn.gn_data.sparsity_out(0), tn.gn_data.sparsity_out(2)
    return ["extern const casadi_int cpmpc_gn_h_colind[], cpmpc_gn_h_row[];",
            f"#define CPMPC_GN_NA {A.size1()}", f"#define CPMPC_GN_H_NNZ {H.nnz()}",
            f"#define CPMPC_GN_A_NNZ {A.nnz()}",
            f"#define CPMPC_GN_MAX_ITER {int(tn.gn['max_iter'])}",
            f"#define CPMPC_GN_STEP_MAX {float(tn.gn['step_max'])!r}",
            f"#define CPMPC_GN_TOL {float(tn.gn['tol'])!r}",
            f"#define CPMPC_GN_PROX {float(GN_PROX)!r}",
            f"#define CPMPC_GN_TIME_WEIGHT {float(tn.weight)!r}",
            "extern const double cpmpc_pred_sqrt_q[];", "extern const int cpmpc_pred_control[];"]


def sizes(pb: LocationQP) -> tuple[int, int]:
    """(variables, rows) of the main QP."""
    return pb.n_z, pb.n_zmp + pb.n_kin + pb.n_term


def gn_rows(tn) -> int:
    """Rows of the Gauss-Newton QP of a `TimingNLP`."""
    return int(tn.gn_data.sparsity_out(2).size1())


def arena_bytes(pb: LocationQP, tn=None) -> int:
    """``CPMPC_DAQP_ARENA``: the persistent workspace of the warm main QP (no simple bounds, the
    box as 2K rows) under the per-call soft QP; with a `TimingNLP`, the persistent workspace of
    the Gauss-Newton QP too."""
    nz, na = sizes(pb)
    ns, nsa = nz + pb.n_zmp, pb.n_zmp + pb.n_kin
    arena = daqp_arena_bytes(nz, nz + na + 2 * pb.K) + daqp_arena_bytes(ns, ns + nsa)
    if tn is not None:
        arena += daqp_arena_bytes(nz + 1, nz + 1 + gn_rows(tn) + 2 * pb.K + 1)
    return arena


def warm_scalars(n: int, na: int, nr: int, nb: int, bl: int) -> int:
    """The scalars of a ``warm_qp`` of cpmpc_warm.h (WARM_N, WARM_NA, WARM_NR, WARM_NB,
    WARM_BL): H, A, the bounds, f, R^-1 of a block, and its int arrays."""
    nw = na + nb
    return n * n + nw * n + 2 * nw + n + max(bl * (bl + 1) // 2, 1) + 4 * nw + n + nr + 8


def adapt_ctx_bytes(pb: LocationQP, tn=None) -> int:
    """``CPMPC_CTX_ADAPT_BYTES``: `ctx_bound` of cpmpc_adapt.c's context (the arena, the main
    QP's warm_qp, the last solution, the counters)."""
    nz, na = sizes(pb)
    return ctx_bound(warm_scalars(nz, na, pb.n_rows, 2 * pb.K, pb.M + pb.K) + nz + 16, 1,
                     arena_bytes(pb, tn))


def timing_ctx_bytes(pb: LocationQP, tn) -> int:
    """`ctx_bound` of cpmpc_timing.c's part of a context (the Gauss-Newton QP's warm_qp and
    the pattern of its dense A, the counters)."""
    nxt, ng = pb.n_z + 1, gn_rows(tn)
    return ctx_bound(warm_scalars(nxt, ng, pb.n_rows, 2 * pb.K + 1, 0) + nxt + 1 + ng * nxt
                     + 8, 1, 0)


def config_header(design: Design, step: LocationSolver, solver: str, sz, tn=None) -> str:
    """``cpmpc_config.h``: sizes, nonzeros, tolerances and work-vector sizes of the design
    (``tn``: the `TimingNLP` of a location_timing design, its Gauss-Newton numbers)."""
    pb = step.problem
    nz, na = sizes(pb)
    arena = arena_bytes(pb, tn)
    lines = [
        f"/* cpmpc_config.h - design-specific constants (generated by {GENERATOR}) */",
        "#ifndef CPMPC_CONFIG_H", "#define CPMPC_CONFIG_H", '#include "cpmpc_gen.h"',
        f"#define CPMPC_NZ {nz}", f"#define CPMPC_NA {na}",
        f"#define CPMPC_H_NNZ {pb.H_sparsity.nnz()}",
        f"#define CPMPC_A_NNZ {pb.A_sparsity.nnz()}",
        f"#define CPMPC_HS_NNZ {pb.Hs_sparsity.nnz()}",
        f"#define CPMPC_AS_NNZ {pb.As_sparsity.nnz()}",
        f"#define CPMPC_SZ_ARG {int(sz[0])}", f"#define CPMPC_SZ_RES {int(sz[1])}",
        f"#define CPMPC_SZ_IW {max(int(sz[2]), 1)}", f"#define CPMPC_SZ_W {max(int(sz[3]), 1)}",
        *c_tolerance_defines(),
        f"#define CPMPC_OMEGA {float(design.omega)!r}",
        f"#define CPMPC_SOLVER_{solver.upper()} 1",
        f"#define CPMPC_DAQP_ARENA {arena}",
        *(timing_defines(tn) if tn is not None else []),
        SPARSITY_DECLARATION,
        "extern const casadi_int cpmpc_h_colind[], cpmpc_h_row[];",
        "#endif", ""]
    return "\n".join(lines)


def data_source(design: Design, pb: LocationQP, tn=None) -> str:
    """``cpmpc_data.c``: the sparsity patterns of A (main and soft) and of H (the warm daqp
    step densifies the tick's H), and the schedule's times."""
    sched = design.schedule
    return data_file(f"constant data of the design (generated by {GENERATOR})",
                     pb.A_sparsity, pb.As_sparsity,
                     c_array("casadi_int", "cpmpc_h_colind", pb.H_sparsity.colind()),
                     c_array("casadi_int", "cpmpc_h_row", pb.H_sparsity.row()),
                     *gn_sparsity(tn),
                     c_array("double", "cpmpc_control_starts", sched.control_starts()),
                     c_array("double", "cpmpc_pred_times", sched.prediction_times()))


def gn_sparsity(tn) -> list[str]:
    """The Gauss-Newton H's sparsity pattern (location_timing: its warm daqp workspace
    densifies the tick's H), none without a `TimingNLP`."""
    if tn is None:
        return []
    H = tn.gn_data.sparsity_out(0)
    sched = tn.problem.schedule
    return [c_array("casadi_int", "cpmpc_gn_h_colind", H.colind()),
            c_array("casadi_int", "cpmpc_gn_h_row", H.row()),
            c_array("double", "cpmpc_pred_sqrt_q", np.sqrt(sched.q)),
            c_array("int", "cpmpc_pred_control", sched.control_of_pred)]


def placeholders(design: Design, pb: LocationQP, solver: str, tn=None) -> dict[str, str]:
    """``@NAME@`` -> text of the rendered templates (``tn``: location_timing's `TimingNLP`)."""
    adapt = "location" if tn is None else "location_timing"
    sources = step_sources(solver, adapt)
    nq = n_location_params(pb)
    timing = "" if tn is None else TIMING_HEADER.read_text().replace(
        "@NQ@", str(nq)).replace("@NTX@", str(tn.n_p - nq))
    return {"@DESIGN@": design.name, "@SOLVER@": solver, "@M@": str(pb.M), "@NP@": str(pb.Np),
            "@R@": str(pb.R), "@NR@": str(pb.n_rows), "@K@": str(pb.K),
            "@NTERM@": str(pb.n_term), "@STATUS_DEFINES@": "\n".join(c_status_defines()),
            "@TIMING_API@": timing, "@ADAPT@": adapt,
            "@CTX_ADAPT_BYTES@": str(adapt_ctx_bytes(pb, tn)),
            "@CTX_BYTES@": str(adapt_ctx_bytes(pb, tn) + (
                0 if tn is None else timing_ctx_bytes(pb, tn))),
            **{f"@CPMPC_{s.name}@": str(int(s)) for s in Status},
            "@FEAS_TOL@": repr(FEAS_TOL), "@SOURCES@": " ".join(sources),
            "@OBJECTS@": " ".join(s.replace(".c", ".o") for s in sources)}


def render_adapt(template: str, sub: dict[str, str], solver: str, timed: bool) -> str:
    """A template with its placeholders replaced, its ``@IF_TIMING@ ... @END@`` blocks kept
    for a location_timing package only, and the other solvers' blocks dropped."""
    text = (TEMPLATES / template).read_text()
    for k, v in sub.items():
        text = text.replace(k, v)
    text = re.sub(r"@IF_TIMING@\n?(.*?)@END@\n?", (lambda m: m.group(1)) if timed else "",
                  text, flags=re.DOTALL)
    return solver_section(text, solver)


def write_adapt_sources(design: Design, solver: str, d: Path) -> dict:
    """Write every source of the package of a location (or location_timing) design into d.

    Returns the work-vector sizes and QP sizes (for the package metadata).
    """
    step = location_solver(design, solver)
    pb = step.problem
    adapt = design.mpc.adapt
    tn = timing_nlp(design, pb, solver) if adapt == "location_timing" else None
    functions = [pb.qp_data, pb.soft_data, step.main, step.soft]
    if tn is not None:
        functions += [tn.gn_data, tn.conic]
    sz = generate_c(functions, d, solver)
    (d / "cpmpc_config.h").write_text(config_header(design, step, solver, sz, tn))
    (d / "cpmpc_data.c").write_text(data_source(design, pb, tn))
    for name in ADAPT_TEMPLATE_FILES + ((TIMING_TEMPLATE,) if tn is not None else ()):
        shutil.copy(ADAPT_TEMPLATES / name, d / name)
    for name in SHARED_FILES:
        shutil.copy(TEMPLATES / name, d / name)
    sub = placeholders(design, pb, solver, tn)
    for name, template in ADAPT_RENDERED.items():
        (d / name).write_text(render_adapt(template, sub, solver, tn is not None))
    if solver == "daqp":
        copy_daqp(d)
    nz, na = sizes(pb)
    timing = {} if tn is None else {
        "nlp_solver": "gauss_newton", "gn_options": dict(tn.gn),
        "n_timing_params": tn.n_p - n_location_params(pb),
        "gn_rows": int(tn.gn_data.sparsity_out(2).size1())}
    return {"sz_arg": int(sz[0]), "sz_res": int(sz[1]), "sz_iw": int(sz[2]),
            "sz_w": int(sz[3]), "n_vars": nz, "n_rows": na, "adapt": adapt,
            "adapt_steps": pb.K, **timing, "sources": list(step_sources(solver, adapt)),
            "sizes": {"M": pb.M, "Np": pb.Np, "NR": pb.n_rows, "K": pb.K,
                      **({} if tn is None else {"NTX": tn.n_p - n_location_params(pb)})}}
