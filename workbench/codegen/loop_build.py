"""The cached builds of the compiled MPC step that the simulation loops use (`loop`).

Three kinds of cache entries (`cache.BuildCache`):

* **sized builds** (``libcpmpc_loop.so``, the daqp plugin): the step sources with every size
  (control samples M, prediction samples Np, rows per sample R, terminal rows) and the sparsity
  of A as run-time data, within compile-time maxima (`sized_shape`: M up to 64, Np up to 256,
  the design's R, terminal rows included), plus ``cpmpc_loop.c`` (a whole tick in C) and
  ``cpmpc_rt.c`` (the QP data from run-time numbers), compiled into one shared library; no
  test vectors, no ``make test``. Keyed by those maxima, the longest walk its C reference
  holds, the compiler and the source of the code generator itself. So one build serves every
  daqp design up to the maxima: all 40 schedules of `schedule_sweep` (box double support)
  share one; a hull double support (R = 8) is a second;
* **shape builds** (the other plugins, whose QP solvers are CasADi-generated C of fixed
  sizes): the same for one QP *shape* (M, Np, R, terminal rows, the sparsity of H, A and the
  soft A, the plugin and its options), the CasADi version in the key too;
* **design numbers** (``numbers.npz``): what a design adds at run time: its sizes and the
  sparsity of A, H, the affine map of the tick's QP data, the schedule's times, omega, the
  slack weight. Keyed by the design's QP (schedule rows with their weights, omega, rows per
  sample, terminal option, slack weight, plugin, options).

Designs that differ only in their walk, pushes or simulation settings share their numbers
too. The robot package (`package.generate_package`) compiles the numbers in and stays
the one that verifies C against Python on its vectors; the loop path is held to the Python path
by the tests (whole walks within 1e-9 m).
"""

from __future__ import annotations

import functools
import hashlib
import json
import shutil
import subprocess
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from ..config import Design
from ..model.walk import Walk
from ..mpc import MPCController, QPProblem
from ..mpc.status import c_tolerance_defines
from .build import DAQP_NAMES, DAQP_UNIT, build_shared, compile_daqp, compile_objects, link_shared
from .cache import BuildCache, stable_key
from .checks import GENERATOR, MARKER, BuildError, compiler
from .emit import (
    TEMPLATES,
    config_header,
    copy_daqp,
    data_file,
    generate_c,
    render,
    shape_placeholders,
    step_arena_bytes,
    write_templates,
)

LIBRARY = "libcpmpc_loop.so"
DAQP_OBJECT = "daqp.o"
NUMBERS = "numbers.npz"
#: the loop's own sources (templates) compiled with the step's
LOOP_SOURCES = ("cpmpc_loop.c", "cpmpc_rt.c")
RT_HEADER = "cpmpc_rt.h"
#: longest walk the C reference of a loop build holds (steps): the package's
#: CPMPC_REF_MAX_SEGMENTS = max(256, n_steps + 2); longer walks get a build of their own
REF_STEPS = 254
FORMAT = 4
#: the smallest maxima of a sized build (`sized_shape`)
SIZED_M, SIZED_NP = 64, 256
#: a sized build's ``cpmpc_gen.h``: CasADi's scalar types only (no generated code), and the
#: work-vector sizes of its step (the QP data's 6 inputs and 4 outputs, from cpmpc_rt.c)
GEN_HEADER = "cpmpc_gen.h"
NO_GEN_HEADER = """/* cpmpc_gen.h of a daqp loop build: no CasADi-generated code */
#ifndef casadi_real
#define casadi_real double
#endif
#ifndef casadi_int
#define casadi_int long long int
#endif
"""
NO_GEN_SIZES = (6, 4, 1, 1)
_CODE = [Path(__file__).parent, Path(__file__).parents[1] / "mpc"]


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """SHA-256 of the code generator's own source, templates and DAQP sources."""
    h = hashlib.sha256()
    for root in _CODE:
        for p in sorted(root.rglob("*")):
            if p.is_file() and p.suffix in (".py", ".c", ".h", ".in"):
                h.update(p.relative_to(root).as_posix().encode())
                h.update(p.read_bytes())
    return h.hexdigest()


@functools.lru_cache(maxsize=8)
def _compiler_version(cc: str) -> str:
    try:
        out = subprocess.run(cc.split() + ["--version"], capture_output=True, text=True,
                             timeout=30, check=False).stdout
    except OSError as e:
        raise BuildError(f"C compiler {cc!r}: {e}") from None
    return f"{cc}: {(out.splitlines() or ['?'])[0]}"


def ref_steps(walk: Walk) -> int:
    """Steps the C reference of the shape build of this walk must hold."""
    return max(REF_STEPS, walk.n_steps)


def design_key(design: Design, walk: Walk | None = None) -> dict:
    """What a design's run-time numbers depend on."""
    m = design.mpc
    walk = walk or design.make_walk()
    return {"generator": GENERATOR, "format": FORMAT, "what": "numbers",
            "rows": design.schedule.to_dict()["rows"], "omega": repr(design.omega),
            "rows_per_sample": m.rows_per_sample, "terminal": m.terminal,
            "slack_weight": repr(float(m.slack_weight)), "plugin": m.solver,
            "options": m.solver_options, "ref_steps": ref_steps(walk), "code": code_fingerprint()}


def _sparsity(sp: ca.Sparsity) -> str:
    text = json.dumps([sp.size1(), sp.size2(), list(sp.colind()), list(sp.row())])
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _pow2_at_least(n: int, lo: int) -> int:
    return max(lo, 1 << max(0, int(n) - 1).bit_length())


def sized_maxima(m: int, n_pred: int) -> tuple[int, int]:
    """The (M, Np) maxima of the sized build of a QP of m control and n_pred prediction
    samples: powers of two of at least `SIZED_M` and `SIZED_NP`."""
    return _pow2_at_least(m, SIZED_M), _pow2_at_least(n_pred, SIZED_NP)


def sized_shape(problem: QPProblem, options: dict, walk: Walk) -> dict:
    """The maxima of the sized build that runs a daqp design's QP (`sized_maxima`, the
    design's R, two terminal rows)."""
    M, Np = sized_maxima(problem.M, problem.Np)
    return {"kind": "sized", "M": M, "Np": Np, "R": problem.R, "n_term": 2, "plugin": "daqp",
            "options": options, "ref_steps": ref_steps(walk)}


def sized_limits(shape: dict) -> dict[str, int]:
    """The buffer sizes of a sized build (the ``CPMPC_*_MAX`` of its cpmpc_config.h): A has 2
    nonzeros per ZMP row and at most NV per terminal row, the soft QP's A three times the ZMP
    rows' (`QPProblem`: [A_z I; A_z -I])."""
    m, r, nt = shape["M"], shape["R"], shape["n_term"]
    nr, nv = m * r, 2 * m
    return {"M": m, "NP": shape["Np"], "R": r, "NR": nr, "NTERM": nt, "NV": nv, "NA": nr + nt,
            "A_NNZ": 2 * nr + nt * nv, "AS_NNZ": 6 * nr}


def _shape(problem: QPProblem, design: Design, walk: Walk) -> dict:
    """The compiler-independent part of the key of the build that runs a design's QP."""
    m = design.mpc
    if m.solver == "daqp":
        return sized_shape(problem, m.solver_options, walk)
    return {"kind": "shape", "M": problem.M, "Np": problem.Np, "R": problem.R,
            "n_term": problem.n_term,
            "H": _sparsity(problem.H.sparsity()), "A": _sparsity(problem.A_sparsity),
            "A_soft": _sparsity(problem.A_soft_sparsity), "plugin": m.solver,
            "options": m.solver_options, "ref_steps": ref_steps(walk)}


def shape_key(shape: dict) -> dict:
    """Everything a sized or shape build's C depends on."""
    return {"generator": GENERATOR, "format": FORMAT, "what": f"{shape['kind']} build", **shape,
            "casadi": ca.__version__, "compiler": _compiler_version(compiler()),
            "code": code_fingerprint()}


def _csr(J: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rows, cols = np.nonzero(J)  # row-major order
    rowptr = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=J.shape[0]))])
    return rowptr.astype(np.int32), cols.astype(np.int32), J[rows, cols]


def numbers_of(problem: QPProblem) -> dict[str, np.ndarray]:
    """The run-time numbers of a design (the fields of ``cpmpc_rt_design``)."""
    J, c = problem.affine_map()
    rowptr, col, val = _csr(J)
    sched = problem.schedule
    A = problem.A_sparsity
    return {"sizes": np.array([problem.M, problem.Np, problem.R, problem.n_term, A.nnz(),
                               problem.A_soft_sparsity.nnz()]),
            "a_colind": np.array(A.colind(), dtype=np.int64),
            "a_row": np.array(A.row(), dtype=np.int64),
            "h_dense": np.array(problem.H).T.ravel(), "h_nz": np.array(problem.H.nonzeros()),
            "hs_nz": np.array(problem.H_soft.nonzeros()), "hinv": np.linalg.inv(problem.H_np),
            "control_starts": sched.control_starts(), "pred_times": sched.prediction_times(),
            "omega": np.array(problem.omega), "slack_weight": np.array(problem.slack_weight),
            "j_rowptr": rowptr, "j_col": col, "j_val": val, "j_c": c, "n_flat": np.array(
                J.shape[1])}


def _runtime_config(text: str) -> str:
    """The package's ``cpmpc_config.h`` with its numbers replaced by the run-time ones."""
    drop = ("#define CPMPC_SLACK_WEIGHT ", "#define CPMPC_OMEGA ", "extern const double cpmpc_h_")
    lines = [ln for ln in text.splitlines() if not ln.startswith(drop)]
    end = max(i for i, ln in enumerate(lines) if ln.startswith("#endif"))
    return "\n".join(lines[:end] + [f'#include "{RT_HEADER}"'] + lines[end:]) + "\n"


def _shape_data(problem: QPProblem) -> str:
    """``cpmpc_data.c`` of a shape build: only the sparsity patterns (the rest is run time)."""
    return data_file(f"sparsity of a shared loop build ({GENERATOR})",
                     problem.A_sparsity, problem.A_soft_sparsity)


def sized_config(shape: dict) -> str:
    """``cpmpc_config.h`` of a sized build: the maxima as numbers, the sizes from the run-time
    design (cpmpc_rt.h, CPMPC_RT_SIZES), the tolerances and the DAQP arena of the maxima."""
    lim = sized_limits(shape)
    lines = [f"/* cpmpc_config.h - a sized daqp loop build ({GENERATOR}): buffers for up to "
             "these sizes */", "#ifndef CPMPC_CONFIG_H", "#define CPMPC_CONFIG_H",
             '#include "cpmpc_gen.h"', "#define CPMPC_RT_SIZES 1",
             *(f"#define CPMPC_{k}_MAX {v}" for k, v in lim.items()),
             *(f"#define CPMPC_SZ_{k} {v}" for k, v in zip(("ARG", "RES", "IW", "W"),
                                                           NO_GEN_SIZES)),
             *c_tolerance_defines(),
             f"#define CPMPC_REF_MAX_SEGMENTS {shape['ref_steps'] + 2}",
             "#define CPMPC_SOLVER_DAQP 1",
             f"#define CPMPC_DAQP_ARENA {step_arena_bytes(lim['M'], lim['NR'], lim['NTERM'])}",
             f'#include "{RT_HEADER}"', "#endif", ""]
    return "\n".join(lines)


def _build_sized(shape: dict, tmp: Path, cache: BuildCache) -> dict:
    """Write and compile the sized build of these maxima into ``tmp/LIBRARY`` (no design: the
    step's sources, cpmpc.h of the maxima, DAQP's unit from the cache)."""
    src = tmp / "src"
    src.mkdir()
    for name in ("cpmpc.c", "cpmpc_arena.h", "cpmpc_check.h", "cpmpc_ref.c", *LOOP_SOURCES,
                 RT_HEADER):
        shutil.copy(TEMPLATES / name, src / name)
    sub = shape_placeholders("sized loop build", "daqp", shape["M"], shape["Np"], shape["R"],
                             shape["n_term"])
    (src / "cpmpc.h").write_text(render("cpmpc.h", sub, "daqp"))
    copy_daqp(src)
    (src / GEN_HEADER).write_text(NO_GEN_HEADER)
    (src / "cpmpc_config.h").write_text(sized_config(shape))
    # DAQP's unit (when not cached) and the step's sources compile at once (two compilers)
    with ThreadPoolExecutor(max_workers=1) as pool:
        daqp = pool.submit(_daqp_object, src, cache)
        objects = compile_objects(src, ("cpmpc.c", "cpmpc_ref.c", *LOOP_SOURCES))
        link_shared([*objects, daqp.result()], tmp / LIBRARY)
    shutil.rmtree(src)
    return {"maxima": sized_limits(shape)}


def _daqp_object(src: Path, cache: BuildCache) -> Path:
    """DAQP's unit compiled once per compiler and code (no design in it), from the cache."""
    key = {"generator": GENERATOR, "format": FORMAT, "what": "daqp object",
           "compiler": _compiler_version(compiler()), "code": code_fingerprint()}

    def build(tmp: Path) -> None:
        shutil.copy(src / DAQP_UNIT, tmp / DAQP_UNIT)
        shutil.copy(src / DAQP_NAMES, tmp / DAQP_NAMES)
        shutil.copytree(src / "daqp", tmp / "daqp")
        compile_daqp(tmp, tmp / DAQP_OBJECT)
        (tmp / DAQP_UNIT).unlink()
        (tmp / DAQP_NAMES).unlink()
        shutil.rmtree(tmp / "daqp")
    return cache.get(stable_key(key), build, meta={"key_data": key}).path / DAQP_OBJECT


def _build_shape(design: Design, walk: Walk, tmp: Path) -> dict:
    """Write and compile the shape build of a design's QP into ``tmp/LIBRARY``: the CasADi
    conics of its plugin (not daqp: `_build_sized`) and the soft constraint matrix in
    ``cpmpc_gen.c``, the templates, the sparsity patterns."""
    src = tmp / "src"
    src.mkdir()
    ctrl = MPCController(design, walk)  # the conic solvers as the Python step has them
    step, problem = ctrl.solver, ctrl.solver.problem
    plugin = step.qp.plugin
    write_templates(ctrl, src, plugin)  # templates, headers; REF_MAX_SEGMENTS from walk
    sz = generate_c([problem.soft_a_function(), step.qp.main, step.qp.soft], src, plugin)
    (src / "cpmpc_config.h").write_text(_runtime_config(config_header(ctrl, plugin, sz)))
    (src / "cpmpc_data.c").write_text(_shape_data(problem))
    for name in (*LOOP_SOURCES, RT_HEADER):
        shutil.copy(TEMPLATES / name, src / name)
    (src / MARKER).write_text(json.dumps({"generator": GENERATOR, "solver": plugin}))
    build_shared(src, tmp / LIBRARY, extra_sources=LOOP_SOURCES)
    shutil.rmtree(src)
    return {"example_design": design.name}


@dataclass(frozen=True)
class LoopBuild:
    """A design's loop build: its numbers, the shape library's directory, and the time this
    call spent building [s] (0 when both were cached)."""

    numbers: dict
    library_dir: Path
    build_s: float


def _numbers_entry(design: Design, walk: Walk, cache: BuildCache):
    def build(tmp: Path) -> dict:
        problem = QPProblem.for_design(design)
        np.savez(tmp / NUMBERS, **numbers_of(problem))
        return {"shape": _shape(problem, design, walk)}
    return cache.get(stable_key(design_key(design, walk)), build,
                     meta={"key_data": design_key(design, walk)})


def library_cached(design: Design, walk: Walk | None = None,
                   cache: BuildCache | None = None) -> bool:
    """Whether the shape build of the design's QP is cached (its numbers are made now if
    missing: they cost a QP build, no compilation)."""
    walk, cache = walk or design.make_walk(), cache or BuildCache()
    num = _numbers_entry(design, walk, cache)
    shape = json.loads((num.path / "manifest.json").read_text())["shape"]
    return cache.lookup(stable_key(shape_key(shape))) is not None


def build_loop(design: Design, walk: Walk | None = None, cache: BuildCache | None = None
               ) -> LoopBuild:
    """The design's numbers and its shape build, from the cache or built now."""
    walk, cache = walk or design.make_walk(), cache or BuildCache()
    num = _numbers_entry(design, walk, cache)
    shape = json.loads((num.path / "manifest.json").read_text())["shape"]
    key = shape_key(shape)
    if shape["kind"] == "sized":
        def build(tmp: Path) -> dict:
            return _build_sized(shape, tmp, cache)
    else:
        def build(tmp: Path) -> dict:
            return _build_shape(design, walk, tmp)
    lib = cache.get(stable_key(key), build, meta={"key_data": key})
    with np.load(num.path / NUMBERS) as z:
        numbers = {k: z[k] for k in z.files}
    return LoopBuild(numbers, lib.path, num.build_s + lib.build_s)


# --- the adapting designs' builds (mpc.adapt = "location" / "location_timing") ---------------
#: the shared library of an adapting design's loop build
ADAPT_LIBRARY = "libcpmpc_adapt.so"


def adapt_key(design: Design) -> dict:
    """What an adapting design's compiled step depends on: its ``mpc.*`` keys (but the
    backend), the schedule's rows, omega, the compiler, CasADi and the generator's code."""
    d = design.to_dict()
    mpc = {k: v for k, v in d.items() if k.startswith("mpc.") and k != "mpc.backend"}
    return {"generator": GENERATOR, "format": FORMAT, "what": "adapt build", "mpc": mpc,
            "rows": design.schedule.to_dict()["rows"], "omega": repr(design.omega),
            "casadi": ca.__version__, "compiler": _compiler_version(compiler()),
            "code": code_fingerprint()}


def adapt_cached(design: Design, cache: BuildCache | None = None) -> bool:
    """Whether the adapting design's loop build is cached."""
    return (cache or BuildCache()).lookup(stable_key(adapt_key(design))) is not None


def build_adapt(design: Design, cache: BuildCache | None = None) -> tuple[Path, float]:
    """(directory, build time [s], 0 when cached) of an adapting design's loop build: the
    sources of its package (`adapt_emit.write_adapt_sources`, daqp) compiled into
    `ADAPT_LIBRARY` beside the package's `MARKER` (no test vectors: the package path verifies
    C against Python, the tests hold the loop to the Python loop)."""
    from .adapt_emit import write_adapt_sources

    cache = cache or BuildCache()
    key = adapt_key(design)

    def build(tmp: Path) -> dict:
        src = tmp / "src"
        src.mkdir()
        info = write_adapt_sources(design, "daqp", src)
        meta = json.dumps({"generator": GENERATOR, "solver": "daqp", **info}, default=str)
        (src / MARKER).write_text(meta)
        build_shared(src, tmp / ADAPT_LIBRARY)
        (tmp / MARKER).write_text(meta)
        shutil.rmtree(src)
        return {"design": design.name}
    entry = cache.get(stable_key(key), build, meta={"key_data": key})
    return entry.path, entry.build_s
