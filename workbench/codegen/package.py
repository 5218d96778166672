"""`generate_package`: write, build and test a package in a temporary directory, then rename it
into place (atomically: a failure leaves what was there before, and no temporary directory)."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path

import casadi as ca
import numpy as np

from ..config import Design, Scenario
from ..mpc import MPCController, Status
from .build import make, parse_test_output
from .checks import FALLBACK_SOLVER, GENERATOR, MARKER, BuildError, check_inputs
from .emit import write_sources
from .vectors import VECTORS, collect_vectors, write_vectors

PACKAGE_FORMAT = 1
#: the tag of every vector, one JSON list (a package file beside the vectors)
TAGS = "vector_tags.json"


@dataclass(frozen=True)
class Package:
    """A generated, built and tested package."""

    path: Path
    solver: str
    n_vectors: int
    status_counts: dict
    n_active: int
    test_passed: int
    test_failed: int
    test_output: str


def _metadata(design: Design, solver: str, vec: dict, counts: dict, info: dict) -> dict:
    """The content of the package's `MARKER` file."""
    return {"generator": GENERATOR, "format": PACKAGE_FORMAT,
            "design": design.to_dict(), "design_name": design.name, "solver": solver,
            "casadi": ca.__version__, "n_vectors": len(vec["xi"]),
            "status_counts": counts, "n_active": vec["n_active"],
            "dropped_unreliable_reference": vec["dropped_unreliable"], **info,
            "generated": time.strftime("%Y-%m-%dT%H:%M:%S")}


def _test(d: Path) -> tuple[int, int, str]:
    """``make test`` in d (then ``make clean``): passed, failed, output; BuildError if any
    vector failed."""
    out = make(d, "test")
    passed, failed = parse_test_output(out)
    if failed:
        raise BuildError(f"make test: {passed} passed, {failed} failed")
    make(d, "clean")
    return passed, failed, out


def _move_into_place(tmp: Path, out_dir: Path) -> None:
    """Rename tmp to out_dir; a previous out_dir is moved aside first, removed after."""
    old = None
    if out_dir.exists():
        old = out_dir.parent / f".{out_dir.name}.old-{os.getpid()}-{time.time_ns()}"
        out_dir.rename(old)
    tmp.rename(out_dir)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _write(design: Design, solver: str, d: Path, n_vectors: int, verify: bool,
           scenarios: list[Scenario] | None) -> Package:
    """Every file of the package into d, tested if verify; the package as it will be named."""
    info = write_sources(MPCController(design, plugin=solver), d)
    vec = collect_vectors(design, n_vectors, solver, scenarios)
    write_vectors(d / VECTORS, vec)
    counts = {k.label: int(np.sum(vec["status"] == k)) for k in Status}
    (d / TAGS).write_text(json.dumps(vec["tags"]))
    passed, failed, out = _test(d) if verify else (0, 0, "")
    (d / MARKER).write_text(json.dumps(_metadata(design, solver, vec, counts, info), indent=1,
                                       default=str))
    return Package(d, solver, len(vec["xi"]), counts, vec["n_active"], passed, failed, out)


def generate_package(design: Design, out_dir, solver: str | None = FALLBACK_SOLVER,
                     force: bool = False, n_vectors: int = 1000, verify: bool = True,
                     scenarios: list[Scenario] | None = None) -> Package:
    """Write, build and test the C package of a design in out_dir (atomically).

    Raises SpecError (non-generatable plugin, out_dir not a package and not force, bad design
    options) before doing any work, BuildError (compiler missing, build or test failing) with
    nothing left at out_dir but what was there before.
    """
    solver, out_dir = check_inputs(design, out_dir, solver, force, verify)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.tmp-", dir=out_dir.parent))
    tmp.chmod(0o755)  # mkdtemp makes it 0700, which the package would keep
    try:
        pkg = _write(design, solver, tmp, n_vectors, verify, scenarios)
        _move_into_place(tmp, out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return replace(pkg, path=out_dir)
