"""The sources of a package: CasADi-generated C, design constants, rendered templates.

Everything comes from the step of an `MPCController`: its `QPProblem` (QP data, soft rows, H,
sparsities) and its `ConicQP` (the two QP solvers of the plugin, with the options the Python
step uses). The status codes and tolerances come from `workbench.mpc.status`.
"""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path

import casadi as ca
import numpy as np

from ..mpc import MPCController, QPProblem, Status
from ..mpc.status import FEAS_TOL, c_status_defines, c_tolerance_defines
from .build import DAQP_DIR, DAQP_NAMES, DAQP_UNIT, daqp_arena_bytes, step_sources
from .checks import GENERATOR, BuildError

TEMPLATES = Path(__file__).parent / "templates"
#: templates copied as they are
TEMPLATE_FILES = ("cpmpc.c", "cpmpc_arena.h", "cpmpc_check.h", "cpmpc_ref.c", "cpmpc_test.c",
                  "cpmpc_bench.c", "cpmpc_ctx_test.c", "vectors.h", "heapcheck.c")
#: package file -> its template with ``@NAME@`` placeholders and ``@IF_<SOLVER>@`` blocks
RENDERED = {"cpmpc.h": "cpmpc.h", "Makefile": "Makefile.in", "CMakeLists.txt": "CMakeLists.txt.in",
            "README.md": "README.md.in"}
GEN_SOURCE = "cpmpc_gen.c"


# --- CasADi ----------------------------------------------------------------------------------
def unconstrained_function(problem: QPProblem) -> ca.Function:
    """``cpmpc_lfb``: P* = -H^-1 g of the QP without constraints (the benchmark's lower bound)."""
    syms = problem.param_syms
    xi, p_prev, xi_ref = syms[:3]
    g = problem.qp_data(*syms)[0]
    Hinv = np.linalg.inv(problem.H_np)
    gl = ca.substitute(g, ca.vertcat(ca.vec(syms[3]), syms[4], syms[5]),
                       ca.DM.zeros(syms[3].numel() + 2 * problem.n_rows))
    return ca.Function("cpmpc_lfb", [xi, p_prev, xi_ref], [-ca.mtimes(ca.DM(Hinv), gl)],
                       ["xi", "p_prev", "xi_ref"], ["P"])


def gradient_function(problem: QPProblem) -> ca.Function:
    """``cpmpc_qp_g``: the tick's gradient g of the QP data (it depends on xi, p_prev, xi_ref
    only); the rest of the QP data is the sparse affine map of `rest_map`."""
    syms = problem.param_syms
    return ca.Function("cpmpc_qp_g", syms[:3], [problem.qp_data(*syms)[0]],
                       ["xi", "p_prev", "xi_ref"], ["g"])


def casadi_functions(step) -> list[ca.Function]:
    """The functions of ``cpmpc_gen.c`` from a Python step (`FallbackSolver`): the gradient of
    the QP data, soft constraint matrix, unconstrained feedback, main and soft QP solvers."""
    problem = step.problem
    return [gradient_function(problem), problem.soft_a_function(),
            unconstrained_function(problem), step.qp.main, step.qp.soft]


def rest_map(problem: QPProblem) -> dict[str, np.ndarray]:
    """The QP data after g (A's nonzeros, lba, uba) as out = c + J flat over the numerical
    nonzeros of J (`QPProblem.affine_map`, the map the Python path evaluates), in CSR form with
    each column as (input, offset) of the step's arguments (xi, p_prev, xi_ref, con_a, con_lb,
    con_ub): mostly copies of con_a and the bounds, plus the terminal rows' bounds."""
    J, c = problem.affine_map()
    ng = 2 * problem.M
    J, c = J[ng:], c[ng:]
    lens = [2, 2, 2 * problem.Np, 2 * problem.n_rows, problem.n_rows, problem.n_rows]
    start = np.concatenate([[0], np.cumsum(lens)])
    rows, cols = np.nonzero(J)  # row-major order
    arg = np.searchsorted(start, cols, side="right") - 1
    return {"rowptr": np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=len(c)))]),
            "arg": arg, "off": cols - start[arg], "val": J[rows, cols], "c": c}


#: the first lines of ``cpmpc_gen.c``: CasADi's functions all take (arg, res, iw, w, mem) and
#: many use only some, which -Wextra would report in every package (the sources we write do
#: compile with -Wall -Wextra -Werror -std=c99, and so does the rest of this file)
GEN_PREAMBLE = """/* workbench: CasADi's functions leave some of their parameters unused */
#if defined(__GNUC__)
#pragma GCC diagnostic ignored "-Wunused-parameter"
#endif
"""


def generate_c(functions: list[ca.Function], d: Path, solver: str) -> np.ndarray:
    """Write ``cpmpc_gen.c/.h`` into d; the largest (sz_arg, sz_res, sz_iw, sz_w)."""
    cwd = os.getcwd()
    os.chdir(d)  # CasADi writes into the working directory
    try:
        cg = ca.CodeGenerator(GEN_SOURCE, {"with_header": True})
        for f in functions:
            cg.add(f)
        cg.generate()
    finally:
        os.chdir(cwd)
    text = (d / GEN_SOURCE).read_text()
    if "#error" in text:  # never let the compiler be the one to notice
        raise BuildError(f"CasADi could not generate C for plugin {solver!r}")
    (d / GEN_SOURCE).write_text(GEN_PREAMBLE + text.replace(
        "#include <daqp/api.h>", f'#include "{DAQP_NAMES}"\n#include <daqp/api.h>', 1))
    return np.max([[f.sz_arg(), f.sz_res(), f.sz_iw(), f.sz_w()] for f in functions], axis=0)


# --- design constants ------------------------------------------------------------------------
def c_array(ctype: str, name: str, values, fmt="{!r}") -> str:
    """A C array definition, six values a line (doubles exact: repr)."""
    vals = [fmt.format(float(v)) if ctype == "double" else str(int(v)) for v in values]
    body = ",\n  ".join(", ".join(vals[i:i + 6]) for i in range(0, len(vals), 6)) or "0"
    return f"const {ctype} {name}[{max(len(vals), 1)}] = {{\n  {body}}};\n"


#: the declaration, in ``cpmpc_config.h``, of the sparsity arrays `data_file` defines
SPARSITY_DECLARATION = ("extern const casadi_int cpmpc_a_colind[], cpmpc_a_row[], "
                        "cpmpc_as_colind[], cpmpc_as_row[];")


def data_file(comment: str, A: ca.Sparsity, A_soft: ca.Sparsity, *more: str) -> str:
    """``cpmpc_data.c`` of every build (package, adapting package, shared loop build): a
    comment line, the includes, the column-compressed sparsity patterns of the constraint
    matrix and of the soft one (``cpmpc_a_colind``, ``cpmpc_a_row``, ``cpmpc_as_colind``,
    ``cpmpc_as_row``, declared by `SPARSITY_DECLARATION`), then ``more`` (C definitions)."""
    return "\n".join([f"/* cpmpc_data.c - {comment} */",
                      '#include "cpmpc.h"', '#include "cpmpc_config.h"', "",
                      c_array("casadi_int", "cpmpc_a_colind", A.colind()),
                      c_array("casadi_int", "cpmpc_a_row", A.row()),
                      c_array("casadi_int", "cpmpc_as_colind", A_soft.colind()),
                      c_array("casadi_int", "cpmpc_as_row", A_soft.row()), *more, ""])


def sizes(problem: QPProblem) -> tuple[int, int]:
    """(variables, rows) of the main QP."""
    return 2 * problem.M, problem.n_rows + problem.n_term


def step_arena_bytes(m: int, nr: int, n_term: int) -> int:
    """The DAQP arena of a step of m control samples, nr ZMP rows and n_term terminal rows: the
    persistent workspaces of the warm main QP (also the terminal fallback's), of its x and y
    halves (at most all rows each), of the soft QP and of its halves (a daqp step sets up no QP
    per solve)."""
    nv, na = 2 * m, nr + n_term
    return (daqp_arena_bytes(nv, nv + na) + 2 * daqp_arena_bytes(m, m + na)
            + daqp_arena_bytes(nv + nr, nv + nr + 2 * nr)
            + 2 * daqp_arena_bytes(m + nr, m + 3 * nr))


#: the compile-time maxima of the step's buffers (cpmpc.c): a package's are its sizes; a sized
#: loop build (`loop_build`) defines them as numbers and its sizes as the run-time design's
MAX_DEFINES = ["#define CPMPC_M_MAX CPMPC_M", "#define CPMPC_NP_MAX CPMPC_NP",
               "#define CPMPC_R_MAX CPMPC_R", "#define CPMPC_NR_MAX CPMPC_NR",
               "#define CPMPC_NTERM_MAX CPMPC_NTERM", "#define CPMPC_NV_MAX CPMPC_NV",
               "#define CPMPC_NA_MAX CPMPC_NA", "#define CPMPC_A_NNZ_MAX CPMPC_A_NNZ",
               "#define CPMPC_AS_NNZ_MAX CPMPC_AS_NNZ"]


def config_header(ctrl: MPCController, solver: str, sz) -> str:
    """``cpmpc_config.h``: sizes, weights, tolerances and work-vector sizes of the design."""
    pb = ctrl.solver.problem
    nv, na = sizes(pb)
    soft_arena = step_arena_bytes(pb.M, pb.n_rows, pb.n_term)
    lines = [
        f"/* cpmpc_config.h - design-specific constants (generated by {GENERATOR}) */",
        "#ifndef CPMPC_CONFIG_H", "#define CPMPC_CONFIG_H", '#include "cpmpc_gen.h"',
        f"#define CPMPC_NV {nv}", f"#define CPMPC_NA {na}",
        f"#define CPMPC_A_NNZ {pb.A_sparsity.nnz()}",
        f"#define CPMPC_AS_NNZ {pb.A_soft_sparsity.nnz()}",
        f"#define CPMPC_SZ_ARG {int(sz[0])}", f"#define CPMPC_SZ_RES {int(sz[1])}",
        f"#define CPMPC_SZ_IW {max(int(sz[2]), 1)}", f"#define CPMPC_SZ_W {max(int(sz[3]), 1)}",
        f"#define CPMPC_SLACK_WEIGHT {float(pb.slack_weight)!r}",
        *c_tolerance_defines(),
        f"#define CPMPC_OMEGA {float(ctrl.design.omega)!r}",
        f"#define CPMPC_REF_MAX_SEGMENTS {max(256, ctrl.walk.n_steps + 2)}",
        f"#define CPMPC_SOLVER_{solver.upper()} 1",
        f"#define CPMPC_DAQP_ARENA {soft_arena}",
        *MAX_DEFINES,
        SPARSITY_DECLARATION,
        "extern const double cpmpc_h_dense[], cpmpc_h_nz[], cpmpc_hs_nz[];",
        "extern const int cpmpc_qd_rowptr[], cpmpc_qd_off[];",
        "extern const unsigned char cpmpc_qd_arg[];",
        "extern const double cpmpc_qd_val[], cpmpc_qd_c[];",
        "#endif", ""]
    return "\n".join(lines)


def _walk_data(ctrl: MPCController) -> list[str]:
    """The design's walk as ``cpmpc_design_walk`` (footprint centres and timing)."""
    walk = ctrl.walk
    preview = ctrl.reference.preview
    feet = np.array([f.center for f in walk.footprints]).ravel()
    return ["/* the design's walk: footprint centres f_0 .. f_{n+1} [m] */",
            "static " + c_array("double", "walk_feet", feet),
            ("const cpmpc_walk cpmpc_design_walk = {"
             f"{walk.n_steps}, walk_feet, {float(walk.t_init)!r}, "
             f"{float(walk.t_ds)!r}, {float(walk.t_ss)!r}, "
             f"{0 if preview == 'all' else int(preview)}}};")]


def _rest_data(pb: QPProblem) -> list[str]:
    rm = rest_map(pb)
    return [c_array("int", "cpmpc_qd_rowptr", rm["rowptr"]),
            c_array("unsigned char", "cpmpc_qd_arg", rm["arg"]),
            c_array("int", "cpmpc_qd_off", rm["off"]),
            c_array("double", "cpmpc_qd_val", rm["val"]),
            c_array("double", "cpmpc_qd_c", rm["c"])]


def data_source(ctrl: MPCController) -> str:
    """``cpmpc_data.c``: sparsity patterns, H, the schedule's times and the design's walk."""
    pb = ctrl.solver.problem
    sched = ctrl.schedule
    return data_file(
        f"constant data of the design (generated by {GENERATOR})",
        pb.A_sparsity, pb.A_soft_sparsity,
        "/* H, dense column-major (symmetric) */",
        c_array("double", "cpmpc_h_dense", np.array(pb.H).T.ravel()),
        c_array("double", "cpmpc_h_nz", np.array(pb.H.nonzeros())),
        c_array("double", "cpmpc_hs_nz", np.array(pb.H_soft.nonzeros())),
        c_array("double", "cpmpc_control_starts", sched.control_starts()),
        c_array("double", "cpmpc_pred_times", sched.prediction_times()),
        "/* the QP data after g: out = c + J flat, J's nonzeros row by row (emit.rest_map) */",
        *_rest_data(pb), *_walk_data(ctrl))


# --- templates -------------------------------------------------------------------------------
def placeholders(ctrl: MPCController, solver: str) -> dict[str, str]:
    """``@NAME@`` -> text of the rendered templates."""
    pb = ctrl.solver.problem
    return shape_placeholders(ctrl.design.name, solver, pb.M, pb.Np, pb.R, pb.n_term)


#: what a bound of a context allows for each DAQP workspace's structs (DAQPWorkspace,
#: DAQPProblem, DAQPSettings: 384 bytes on x86_64 and aarch64) [bytes]
DAQP_STRUCTS_BYTES = 1024


def ctx_bound(scalars: int, daqp_workspaces: int, raw_bytes: int) -> int:
    """``CPMPC_CTX_BYTES``: a bound of the size of a step's context (``cpmpc_state``) of this
    many scalars (doubles, ints, sizes: 8 bytes each), DAQP workspaces and raw bytes (the arena),
    with room to spare (1/8 and 4 KiB: a field added to the state needs no change here unless it
    is large), a multiple of 64. The step's source refuses to compile if its state does not
    fit (``cpmpc_ctx_bytes_too_small_see_emit_ctx_bytes``); ``cpmpc_ctx_bytes()`` is the
    exact size."""
    b = 8 * scalars + DAQP_STRUCTS_BYTES * daqp_workspaces + raw_bytes + 256
    return -(-(b + b // 8 + 4096) // 64) * 64


def fixed_ctx_bytes(m: int, r: int, n_term: int, solver: str) -> int:
    """`ctx_bound` of the context of cpmpc.c for m control samples, r rows per sample and
    n_term terminal rows (A's nonzeros at most 2 per ZMP row and NV per terminal row): with
    daqp the arena (`step_arena_bytes`), the main QP's workspaces (whole, x and y halves: a
    wqp each) and the soft QP's (sqp), A's nonzeros and the rows of each axis; otherwise the
    counters only."""
    if solver != "daqp":
        return ctx_bound(4, 0, 0)
    nv, nr = 2 * m, m * r
    na, ns = nr + n_term, nv + nr
    wqp = nv * nv + na * nv + 2 * na + nv + 2 * na + 8
    sqp = (ns * ns + 2 * nr * ns + 2 * (ns + 2 * nr) + ns + nr * (nr + 1) // 2 + 2 * nr
           + 2 * (ns + 2 * nr) + nr + 8)
    rest = 2 * nr + n_term * nv + 2 * na + 2 * nr + 16
    return ctx_bound(3 * wqp + 3 * sqp + rest, 6, step_arena_bytes(m, nr, n_term))


def shape_placeholders(name: str, solver: str, m: int, n_pred: int, r: int, n_term: int
                       ) -> dict[str, str]:
    """``@NAME@`` -> text of the rendered templates, for a step of these sizes."""
    return {"@DESIGN@": name, "@SOLVER@": solver, "@M@": str(m),
            "@CTX_BYTES@": str(fixed_ctx_bytes(m, r, n_term, solver)),
            "@NP@": str(n_pred), "@R@": str(r), "@NR@": str(m * r),
            "@NTERM@": str(n_term), "@STATUS_DEFINES@": "\n".join(c_status_defines()),
            **{f"@CPMPC_{s.name}@": str(int(s)) for s in Status},
            "@FEAS_TOL@": repr(FEAS_TOL), "@SOURCES@": " ".join(step_sources(solver)),
            "@OBJECTS@": " ".join(s.replace(".c", ".o") for s in step_sources(solver))}


def solver_section(text: str, solver: str) -> str:
    """Keep the ``@IF_<SOLVER>@ ... @END@`` blocks of this solver, drop the others."""
    def repl(m):
        return m.group(2) if m.group(1).lower() == solver else ""
    return re.sub(r"@IF_([A-Z]+)@\n?(.*?)@END@\n?", repl, text, flags=re.DOTALL)


def render(template: str, sub: dict[str, str], solver: str) -> str:
    """A template with its placeholders replaced and the other solvers' blocks dropped."""
    text = (TEMPLATES / template).read_text()
    for k, v in sub.items():
        text = text.replace(k, v)
    return solver_section(text, solver)


def copy_daqp(d: Path) -> None:
    """DAQP's C sources, headers and licence into d/daqp (one flat directory: the generated
    code's ``<daqp/api.h>`` resolves with ``-I.``, DAQP's own ``"api.h"`` beside its sources),
    and the unit `DAQP_UNIT` that compiles them with their heap calls on the static arena."""
    (d / "daqp").mkdir()
    for f in sorted(DAQP_DIR.iterdir()):
        if f.suffix in (".c", ".h") or f.name == "LICENSE":
            shutil.copy(f, d / "daqp" / f.name)
    shutil.copy(TEMPLATES / DAQP_UNIT, d / DAQP_UNIT)
    shutil.copy(TEMPLATES / DAQP_NAMES, d / DAQP_NAMES)


def write_sources(ctrl: MPCController, d: Path) -> dict:
    """Write every source of the package of the controller's Python step into d.

    Returns the work-vector sizes and QP sizes (for the package metadata).
    """
    solver = ctrl.solver.qp.plugin
    sz = generate_c(casadi_functions(ctrl.solver), d, solver)
    (d / "cpmpc_config.h").write_text(config_header(ctrl, solver, sz))
    (d / "cpmpc_data.c").write_text(data_source(ctrl))
    write_templates(ctrl, d, solver)
    nv, na = sizes(ctrl.solver.problem)
    return {"sz_arg": int(sz[0]), "sz_res": int(sz[1]), "sz_iw": int(sz[2]),
            "sz_w": int(sz[3]), "n_vars": nv, "n_rows": na}


def write_templates(ctrl: MPCController, d: Path, solver: str) -> None:
    """The package's template sources (copied and rendered) and, for daqp, DAQP's sources."""
    for name in TEMPLATE_FILES:
        shutil.copy(TEMPLATES / name, d / name)
    sub = placeholders(ctrl, solver)
    for name, template in RENDERED.items():
        (d / name).write_text(render(template, sub, solver))
    if solver == "daqp":
        copy_daqp(d)
