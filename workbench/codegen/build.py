"""Building a package: subprocesses (make, the compiler) and reading what they print.

Every failure is a `BuildError` of one line (the first error line of the tool's output).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

from .checks import MARKER, BuildError, compiler

#: the CasADi installation
CASADI_DIR = Path(ca.__file__).parent
#: DAQP's C sources and headers (MIT, its LICENSE beside them), copied into daqp packages
DAQP_DIR = Path(__file__).parent / "daqp"
#: the C sources of the step of every package (what `build_shared` compiles; the library)
STEP_SOURCES = ("cpmpc.c", "cpmpc_ref.c", "cpmpc_gen.c", "cpmpc_data.c")
#: the same for a package of a design that adapts its footprints (``mpc.adapt = "location"``)
ADAPT_STEP_SOURCES = ("cpmpc_adapt.c", "cpmpc_gen.c", "cpmpc_data.c")
#: the same for ``mpc.adapt = "location_timing"``: the location step and the timing step
TIMING_STEP_SOURCES = ("cpmpc_adapt.c", "cpmpc_timing.c", "cpmpc_gen.c", "cpmpc_data.c")
#: the translation unit that compiles DAQP's sources (daqp packages only)
DAQP_UNIT = "cpmpc_daqp.c"
#: the header that prefixes DAQP's external names (cpmpc_daqp_<name>), included before DAQP
DAQP_NAMES = "cpmpc_daqp_names.h"


def step_sources(solver: str, adapt: str = "none") -> tuple[str, ...]:
    """The C sources of the step of a package of this plugin (daqp: DAQP's unit too) and
    adapt mode (``"location"``: the adapting step; ``"location_timing"``: and the timing
    step)."""
    base = {"location": ADAPT_STEP_SOURCES, "location_timing": TIMING_STEP_SOURCES}.get(
        adapt, STEP_SOURCES)
    return base + ((DAQP_UNIT,) if solver == "daqp" else ())


def _run(cmd, cwd, what: str, timeout: float = 600) -> str:
    """Run cmd in cwd and return its stdout; BuildError with one line on any failure."""
    try:
        r = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout,
                           check=False)
    except FileNotFoundError as e:
        raise BuildError(f"{what}: {e.filename or cmd[0]} not found") from None
    except subprocess.TimeoutExpired:
        raise BuildError(f"{what}: timed out after {timeout:.0f} s") from None
    if r.returncode != 0:
        lines = [ln for ln in (r.stderr + "\n" + r.stdout).splitlines()
                 if re.search(r"error|Error|failed|not found", ln)]
        first = (lines or (r.stderr + r.stdout).strip().splitlines() or ["(no output)"])[0]
        raise BuildError(f"{what} failed (exit {r.returncode}): {first.strip()}")
    return r.stdout


#: the warnings every C source this project writes compiles clean of (ISO C99, no GNU
#: extension; the package's Makefile has them in its default CFLAGS)
WARN_FLAGS = ("-std=c99", "-Wall", "-Wextra")
#: environment variable: more compiler flags for every build the workbench runs (a package's
#: make, the loop builds), e.g. ``-Werror`` (the test suite sets it: tests/conftest.py)
CFLAGS_ENV = "WORKBENCH_CFLAGS"


def extra_flags() -> list[str]:
    """The flags of `CFLAGS_ENV` (none when unset)."""
    return os.environ.get(CFLAGS_ENV, "").split()


def cflags(opt: str = "-O2") -> str:
    """The CFLAGS of a package build the workbench runs: `opt`, `WARN_FLAGS`, `extra_flags`."""
    return " ".join([opt, *WARN_FLAGS, *extra_flags()])


def make(pkg: Path, target: str = "test", timeout: float = 600) -> str:
    """Run ``make <target>`` in a package (CFLAGS: `cflags`); BuildError with one line on
    failure."""
    if shutil.which("make") is None:
        raise BuildError("make not found (install make)")
    env_cc = compiler()
    return _run(["make", "-s", f"CC={env_cc}", f"CFLAGS={cflags()}", target], pkg,
                f"make {target}", timeout)


def daqp_arena_bytes(n: int, m: int) -> int:
    """A bound of what DAQP's setup allocates for a QP of n variables and m constraints of which
    n simple bounds (the largest QP of the package: the soft one): M, Rinv, the LDL factors and
    the vectors, with alignment slack. The test program fails if the arena ever overflows."""
    doubles = n * (m - n) + n * (n + 1) // 2 + (n + 2) * (n + 3) // 2 + 4 * m + 12 * (n + 2)
    return 8 * doubles + 64 * 40


def parse_test_output(text: str) -> tuple[int, int]:
    """(passed, failed) of ``make test``; BuildError if it printed no count."""
    m = re.search(r"(\d+) passed, (\d+) failed", text)
    if not m:
        raise BuildError("make test printed no 'N passed, M failed' line")
    return int(m.group(1)), int(m.group(2))


def parse_bench_output(text: str) -> dict:
    """The timings [us], call count, static memory and arena high-water mark of ``make bench``."""
    out = {}
    for what, pat in (("step", "step"), ("step_ok", r"step \(status ok vectors only\)"),
                      ("unconstrained", "unconstrained")):
        m = re.search(rf"^{pat}: median ([\d.]+) us, p99 ([\d.]+) us, max ([\d.]+) us per step "
                      r"over (\d+) calls", text, re.MULTILINE)
        if m:
            out[f"{what}_median_us"], out[f"{what}_p99_us"], out[f"{what}_max_us"] = (
                float(m.group(1)), float(m.group(2)), float(m.group(3)))
            if what == "step":  # (the ok vectors' line counts only those calls)
                out["calls"] = int(m.group(4))
    m = re.search(r"static memory of the step: (\d+) bytes", text)
    if m:
        out["static_bytes"] = int(m.group(1))
    m = re.search(r"solver arena high-water mark: (\d+) bytes", text)
    if m:
        out["arena_high_water_bytes"] = int(m.group(1))
    return out


def parse_heapcheck_output(text: str) -> int | None:
    """Heap allocations inside the step counted by ``make heapcheck`` (None if not printed)."""
    m = re.search(r"heap allocations inside the step: (\d+)", text)
    return int(m.group(1)) if m else None


def compile_daqp(pkg: Path, obj: Path) -> Path:
    """DAQP's unit of a package compiled (PIC) at its own level, as the Makefile does."""
    src = Path(pkg).resolve()
    _run(compiler().split() + ["-O3", "-fPIC", *WARN_FLAGS, *extra_flags(), "-I", str(src),
                               "-c", str(src / DAQP_UNIT), "-o", str(obj)],
         pkg, "shared library build (DAQP)")
    return obj


#: the flags of the step's sources in a shared library (`build_shared`, `compile_objects`),
#: and of its link (`build_shared`, `link_shared`; ``-lm`` after the inputs)
SHARED_FLAGS = ("-O2", "-fPIC")
LINK_FLAGS = ("-shared", "-Wl,-Bsymbolic")


def compile_objects(pkg: Path, sources: tuple[str, ...]) -> list[Path]:
    """The sources of a package compiled (`SHARED_FLAGS`) into objects beside them, in one
    compiler call."""
    pkg = Path(pkg).resolve()
    _run(compiler().split() + [*SHARED_FLAGS, *WARN_FLAGS, *extra_flags(), "-I", str(pkg),
                               "-c",
                               *(str(pkg / s) for s in sources)], pkg, "shared library build")
    return [pkg / Path(s).with_suffix(".o").name for s in sources]


def link_shared(objects: list[Path], out: Path) -> Path:
    """Objects linked into the shared library out (as `build_shared` links)."""
    out = Path(out).resolve()
    _run(compiler().split() + [*LINK_FLAGS, *(str(o) for o in objects), "-o", str(out), "-lm"],
         out.parent, "shared library link")
    return out


def build_shared(pkg: Path, out: Path | None = None, extra_sources: tuple = ()) -> Path:
    """Compile the package's sources (and ``extra_sources`` of the same directory) into a
    shared library for ctypes (PIC), DAQP included (from the package's own sources: the same
    code as ``make``)."""
    pkg = Path(pkg).resolve()  # the compiler runs inside the package: paths must be absolute
    meta = json.loads((pkg / MARKER).read_text())
    cc = compiler()
    out = (Path(out) if out else Path(tempfile.mkdtemp(prefix="cpmpc_so_")) / "libcpmpc.so"
           ).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    objs, scratch = [], []
    if meta["solver"] == "daqp":
        daqp_object = compile_daqp(pkg, out.with_name(out.stem + "_daqp.o"))
        scratch.append(daqp_object)
        objs.append(str(daqp_object))
    base = step_sources("none", meta.get("adapt", "none"))
    cmd = cc.split() + [*SHARED_FLAGS, *WARN_FLAGS, *extra_flags(), *LINK_FLAGS, "-I", str(pkg),
                        *(str(pkg / s) for s in (*base, *extra_sources)), *objs,
                        "-o", str(out)]
    _run(cmd + ["-lm"], pkg, "shared library build")
    for o in scratch:
        Path(o).unlink(missing_ok=True)
    return out
