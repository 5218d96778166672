"""The generated C package under bad input (issue 11), built with -fsanitize=address,undefined.

A corpus of ticks derived from a real tick of the design: NaN and +-inf in each argument,
lb > ub rows, huge coordinates, all-zero constraint rows, denormals, and mixtures. A C driver
(written here, linked against the package's sources compiled with the sanitizers, any error
fatal) calls `cpmpc_step` on each tick with every buffer malloc'ed at its exact size, so a read or
write past any argument, or past the step's static buffers, aborts the run. Every tick must
return a documented status; a solved status (0, 1, 2) a finite plan whose first point is `p`;
the failed status (3) the documented hold: `p_prev` projected onto the first control sample's
rows (checked against `workbench.mpc.fallback.project_halfspaces`, a NaN bound being no bound, as
in C), finite whenever `p_prev` and those rows are finite.
"""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest

from workbench import codegen
from workbench.config import Design
from workbench.model.reference import CPReference
from workbench.mpc.fallback import project_halfspaces
from workbench.mpc.status import FEAS_TOL

SAN = ["-O1", "-g", "-fno-omit-frame-pointer", "-fsanitize=address,undefined",
       "-fno-sanitize-recover=all"]

pytestmark = pytest.mark.skipif(shutil.which("cc") is None or shutil.which("make") is None,
                                reason="needs a C compiler and make")

DRIVER = r"""
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include "cpmpc.h"

static double* take(FILE* f, int n) {          /* exactly n doubles on the heap */
  double* x = malloc(sizeof(double) * n);
  if (!x || fread(x, sizeof(double), n, f) != (size_t)n) { free(x); return 0; }
  return x;
}

int main(int argc, char** argv) {
  FILE* f = fopen(argv[1], "rb");
  int n = 0;
  if (!f) return 10;
  for (;;) {
    double *xi = take(f, 2), *pp, *ref, *a, *lb, *ub, *p, *P;
    int st, i;
    if (!xi) break;
    pp = take(f, 2); ref = take(f, 2 * CPMPC_NP); a = take(f, 2 * CPMPC_NR);
    lb = take(f, CPMPC_NR); ub = take(f, CPMPC_NR);
    if (!pp || !ref || !a || !lb || !ub) return 11;
    p = malloc(sizeof(double) * 2); P = malloc(sizeof(double) * 2 * CPMPC_M);
    st = cpmpc_step(xi, pp, ref, a, lb, ub, p, P);
    printf("%d %d %.17g %.17g", n, st, p[0], p[1]);
    for (i = 0; i < 2 * CPMPC_M; ++i) printf(" %.17g", P[i]);
    printf("\n");
    free(xi); free(pp); free(ref); free(a); free(lb); free(ub); free(p); free(P);
    ++n;
  }
  fclose(f);
  fprintf(stderr, "%d ticks\n", n);
  return 0;
}
"""


def sanitizer_missing(tmp_path) -> str | None:
    src = tmp_path / "probe.c"
    src.write_text("#include <stdlib.h>\nint main(void){int*x=malloc(4);x[0]=0;"
                   "int r=x[0];free(x);return r;}\n")
    exe = tmp_path / "probe"
    r = subprocess.run(["cc", *SAN, str(src), "-o", str(exe)], capture_output=True, text=True,
                       check=False)
    if r.returncode != 0:
        return "the C compiler lacks the address/undefined sanitizer: " + r.stderr.strip()[:200]
    r = subprocess.run([str(exe)], capture_output=True, text=True, check=False)
    if r.returncode != 0:
        return "the sanitizer runtime does not run here: " + r.stderr.strip()[:200]
    return None


def base_tick(design: Design, t: float):
    """A real tick of the design's walk at time t: CP on its reference, box rows of the walk."""
    walk = design.make_walk()
    sched = design.schedule
    ref = CPReference(walk, design.omega, design.mpc.preview)
    xi_ref = ref.xi(t + sched.prediction_times(), t_now=t)
    con = walk.constraints(t + sched.control_starts(), design.mpc.ds_polygon)
    xi = ref.xi([t], t_now=t)[0]
    p_prev = ref.zmp([t], t_now=t)[0]
    return [xi, p_prev, xi_ref.ravel(), con.a.reshape(-1), con.lb.ravel(), con.ub.ravel()]


def corpus(base, R: int, seed: int = 11) -> list[list[np.ndarray]]:
    """Bad ticks around `base`: every class of the issue in every argument, then mixtures."""
    rng = np.random.default_rng(seed)
    cases = [[x.copy() for x in base]]

    def case(**set_):
        c = [x.copy() for x in base]
        for arg, fn in set_.items():
            fn(c[int(arg[1:])])
        cases.append(c)
        return c

    for arg in range(6):
        for bad in (np.nan, np.inf, -np.inf, 1e300, -1e300, 1e150, 5e-324, -0.0):
            def first(x, bad=bad):
                x[0] = bad

            def every(x, bad=bad):
                x[:] = bad

            def rand(x, bad=bad):
                x[rng.integers(len(x))] = bad
            for fn in (first, every, rand):
                case(**{f"a{arg}": fn})
    nr = len(base[4])
    for rows in ([0], [R - 1], list(range(R)), list(range(nr)), [nr - 1]):
        c = case()                                     # lb > ub rows
        c[4][rows], c[5][rows] = c[5][rows] + 0.01, c[4][rows] - 0.01
        c = case()                                     # all-zero rows, feasible (0 in [lb, ub])
        c[3].reshape(-1, 2)[rows] = 0.0
        c[4][rows], c[5][rows] = -1.0, 1.0
        c = case()                                     # all-zero rows, infeasible
        c[3].reshape(-1, 2)[rows] = 0.0
        c[4][rows], c[5][rows] = 0.5, 1.0
        c = case()                                     # unbounded rows
        c[4][rows], c[5][rows] = -np.inf, np.inf
    for scale in (1e3, 1e8, 1e15, 1e100):              # huge but consistent coordinates
        c = case()
        for k in (0, 1, 2, 4, 5):
            c[k] = c[k] * scale
    for _ in range(60):                                # mixtures of everything
        c = case()
        for _ in range(rng.integers(1, 5)):
            k = rng.integers(6)
            i = rng.integers(len(c[k]))
            c[k][i] = rng.choice([np.nan, np.inf, -np.inf, 1e300, 0.0, -1e-300,
                                  rng.normal() * 10.0 ** rng.integers(-3, 20)])
    return cases


@pytest.fixture(scope="module", params=["daqp", "qrqp"])
def package(request, tmp_path_factory):
    d = Design.from_dict({"name": "D_san", "mpc.schedule": "table1", "mpc.terminal": "hard",
                          "mpc.solver": request.param}, "test_c_sanitize")
    out = tmp_path_factory.mktemp("san") / f"pkg_{request.param}"
    return d, codegen.generate_package(d, out, request.param, n_vectors=50)


def test_step_under_bad_input_with_sanitizers(package, tmp_path):
    reason = sanitizer_missing(tmp_path)
    if reason:
        pytest.skip(reason)
    d, pkg = package
    src = tmp_path / "pkg"
    shutil.copytree(pkg.path, src)
    subprocess.run(["make", "-s", "clean"], cwd=src, capture_output=True, check=False)
    flags = " ".join(SAN)
    r = subprocess.run(["make", "-s", f"CFLAGS={flags}", f"DAQP_CFLAGS={flags}", "libcpmpc.a"],
                       cwd=src, capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stdout + r.stderr
    (tmp_path / "driver.c").write_text(DRIVER)
    exe = tmp_path / "driver"
    subprocess.run(["cc", *SAN, "-I", str(src), str(tmp_path / "driver.c"),
                    str(src / "libcpmpc.a"), "-lm", "-o", str(exe)], check=True)

    M, R = pkg_sizes(src)
    walk = d.make_walk()
    bases = [base_tick(d, t) for t in (0.1, walk.t_init + walk.t_ds + 0.1)]  # DS and SS
    cases = [c for b in bases for c in corpus(b, R)]
    (tmp_path / "corpus.bin").write_bytes(b"".join(np.concatenate(c).astype("<f8").tobytes()
                                                   for c in cases))
    run = subprocess.run([str(exe), str(tmp_path / "corpus.bin")], capture_output=True,
                         text=True, check=False, timeout=300,
                         env={"ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0",
                              "UBSAN_OPTIONS": "print_stacktrace=1", "PATH": "/usr/bin:/bin"})
    assert run.returncode == 0, run.stderr[-3000:]
    assert f"{len(cases)} ticks" in run.stderr and "runtime error" not in run.stderr
    lines = run.stdout.splitlines()
    assert len(lines) == len(cases)
    seen = set()
    for line, c in zip(lines, cases):
        v = line.split()
        i, st = int(v[0]), int(v[1])
        out = np.array([float(x) for x in v[2:]])
        p, P = out[:2], out[2:].reshape(M, 2)
        seen.add(st)
        assert st in (0, 1, 2, 3), (i, st)
        np.testing.assert_array_equal(p, P[0])
        if st != 3:
            assert np.all(np.isfinite(P)), (i, st)
            if st in (0, 1):  # verified: every ZMP row holds (a NaN row holds nowhere)
                ap = np.einsum("krj,kj->kr", c[3].reshape(M, R, 2), P).ravel()
                tol = FEAS_TOL * (1 + 1e-9)
                ok = (ap >= c[4] - tol) & (ap <= c[5] + tol)
                assert ok.all(), (i, st, np.flatnonzero(~ok)[:4])
            continue
        a0, lb0, ub0 = c[3][: 2 * R].reshape(R, 2), c[4][:R], c[5][:R]
        with np.errstate(all="ignore"):
            hold = project_halfspaces(c[1], a0, np.where(np.isnan(lb0), -np.inf, lb0),
                                      np.where(np.isnan(ub0), np.inf, ub0))
        np.testing.assert_allclose(P, np.tile(hold, (M, 1)), rtol=1e-12, atol=1e-15,
                                   equal_nan=True, err_msg=f"tick {i}")
        if all(np.all(np.isfinite(x)) and np.max(np.abs(x)) < 1e100
               for x in (c[1], a0, lb0, ub0)):
            assert np.all(np.isfinite(P)), (i, "the hold of finite inputs is finite")
    assert {0, 3} <= seen  # the corpus reaches both the solve and the hold


def pkg_sizes(src) -> tuple[int, int]:
    text = (src / "cpmpc.h").read_text()

    def define(name):
        import re

        return int(re.search(rf"#define {name} (\d+)", text).group(1))
    return define("CPMPC_M"), define("CPMPC_R")


def tick_scale(c) -> float:
    """The scale of a tick's finite inputs [m] (at least 1): plans agree to 1e-9 of it."""
    finite = np.concatenate([x[np.isfinite(x)] for x in c])
    return max(1.0, float(np.max(np.abs(finite), initial=0.0)))


def same_outcome(st, P, sol, scale) -> bool:
    """The same status, and the same plan: within 1e-9 m x scale when a QP solved, the hold
    to rounding (NaN where NaN) when none did."""
    if st != int(sol.status):
        return False
    if st == 3:
        return np.allclose(P, sol.P, rtol=1e-12, atol=1e-15, equal_nan=True)
    return bool(np.max(np.abs(P - sol.P)) <= 1e-9 * scale)


def casadi_data_chain(design, plugin):
    """The Python chain on the QP data of CasADi's own evaluation of ``qp_data``, the expression
    graph the C evaluates (``cpmpc_qp_data``), instead of numpy's affine map of it: the same QP
    up to rounding (a few ulps of g)."""
    from workbench.mpc import MPCController
    from workbench.mpc.problem import QPData

    step = MPCController(design, plugin=plugin).solver
    pb = step.problem

    def numeric(xi, p_prev, xi_ref, con_a, con_lb, con_ub):
        g, A, lba, uba = (np.array(v) for v in pb.qp_data(
            xi, p_prev, np.asarray(xi_ref).T, np.asarray(con_a).T, con_lb, con_ub))
        return QPData(g.ravel(), A, lba.ravel(), uba.ravel())
    pb.numeric = numeric
    return step


#: ticks whose coordinates reach this [m] are where qrqp's outcome may depend on round-off
QRQP_ROUNDOFF_SCALE = 1e5
#: qrqp's status when it stops at its iteration limit (mpc.solvers.casadi_conic: 2000)
QRQP_LIMIT = "Maximum number of iterations"


def test_c_and_python_agree_on_bad_input(package):
    """The same corpus through the package's step (ctypes) and the Python chain: the same
    status on every tick, and when a QP solved the same plan, within 1e-9 m times the scale
    of the tick's finite inputs (ticks at 1e100 m agree to rounding at that scale). Found by
    this corpus: a +-inf bound or a NaN in con_a made every bound NaN in Python's dense affine
    map (0 * inf), and a NaN row passed Python's check; both paths now treat them alike; qrqp
    reported "success" (x = 0) on the NaN gradient of a NaN CP or reference, where the C holds
    at once: Python holds at once too.

    qrqp's own limit, recorded here rather than hidden: on ticks with coordinates of 1e5 m and
    beyond, whether qrqp converges within its iteration limit flips under a few ulps of g (it
    cycles: 2000 iterations on one rounding, 20 on the other). There the C may differ from
    Python's chain on numpy's QP data; it must then equal the chain on CasADi's evaluation of
    the same QP (the graph the C runs), which itself differs from numpy's, one of the two at
    qrqp's iteration limit: the disagreement is Python's own under round-off, not the C's. daqp
    has no such tick; qrqp has 18 of 458 (CasADi 3.8.2), all at 3e5 m or beyond."""
    d, pkg = package
    lib = codegen.CompiledLibrary(pkg.path)
    from workbench.mpc import MPCController

    ctrl = MPCController(d, plugin=pkg.solver)
    alt = casadi_data_chain(d, pkg.solver)
    pb = ctrl.solver.problem
    walk = d.make_walk()
    bases = [base_tick(d, t) for t in (0.1, walk.t_init + walk.t_ds + 0.1)]
    cases = [c for b in bases for c in corpus(b, pb.R)]
    roundoff = []
    for i, c in enumerate(cases):
        inp = [c[0], c[1], c[2].reshape(pb.Np, 2), c[3].reshape(-1, 2), c[4], c[5]]
        lib.lib.cpmpc_reset()
        st, P = lib.step(*inp)
        ctrl.solver.reset()
        with np.errstate(all="ignore"):
            ref = ctrl.solver.solve(*inp)
        scale = tick_scale(c)
        if same_outcome(st, P, ref, scale):
            continue
        alt.reset()
        with np.errstate(all="ignore"):
            other = alt.solve(*inp)
        msg = (i, st, int(ref.status), ref.plugin_status, int(other.status), other.plugin_status,
               scale)
        assert same_outcome(st, P, other, scale), msg
        assert not same_outcome(int(ref.status), ref.P, other, scale), msg
        # qrqp's limit: one of the two roundings ran into its iteration limit, the other not
        assert any(s.plugin_status.startswith(QRQP_LIMIT) for s in (ref, other)), msg
        roundoff.append((i, scale))
    if pkg.solver == "daqp":
        assert roundoff == []
    else:
        assert all(scale >= QRQP_ROUNDOFF_SCALE for _, scale in roundoff), roundoff
        assert len(roundoff) <= len(cases) // 10, roundoff
