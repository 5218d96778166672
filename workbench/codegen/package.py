"""`generate_package`: write, build and test a package in a temporary directory, then rename it
into place (atomically: a failure leaves what was there before, and no temporary directory).

A previous package at the path is replaced only with ``force``, and then only the files this
generator wrote (the manifest ``files`` of its `MARKER`): whatever the user added to it
(``my_controller.c``, ``mynotes/``, ``build/``) is moved into the new package and named in
`Package.kept`.

A package that builds but fails its own test (`make test`: a vector where C and Python differ,
a crash of the test program) is not deleted: it is kept beside the target as
``<out>.failed-<timestamp>/`` with the test's output in `TEST_LOG`, and the error names that
directory and the first failing vector (index, tag, status, difference)."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path

import casadi as ca
import numpy as np

from ..config import Design, Scenario
from ..errors import SpecError
from ..mpc import MPCController, Status
from .adapt_emit import write_adapt_sources
from .adapt_vectors import collect_adapt_vectors, write_adapt_vectors
from .build import make
from .checks import FALLBACK_SOLVER, GENERATOR, MARKER, BuildError, check_inputs, compiler
from .emit import write_sources
from .prefix import apply_prefix, check_prefix
from .vectors import VECTORS, collect_vectors, write_vectors

PACKAGE_FORMAT = 1
#: the tag of every vector, one JSON list (a package file beside the vectors)
TAGS = "vector_tags.json"
#: the output of ``make test`` in a package kept after its test failed
TEST_LOG = "make_test.log"


class TestFailed(BuildError):
    """The package built but its own test failed; the package directory is worth keeping."""

    __test__ = False  # not a pytest test class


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
    #: tags of the inputs left out for want of a reliable reference (qrqp, `is_reliable`)
    dropped: tuple = ()
    #: what the user had added to the previous package at the path, kept (``mynotes/``)
    kept: tuple = ()


def _metadata(design: Design, solver: str, vec: dict, counts: dict, info: dict) -> dict:
    """The content of the package's `MARKER` file; ``robot``: the model file and URDF of a
    design that names one, with their SHA-256 (`robot_summary`), and ``n_dart_vectors``."""
    from ..sim.robot_design import robot_summary

    robot = robot_summary(design)
    return {"generator": GENERATOR, "format": PACKAGE_FORMAT,
            "design": design.to_dict(), "design_name": design.name, "solver": solver,
            **({"robot": robot, "n_dart_vectors": vec.get("n_dart", 0)} if robot else {}),
            "casadi": ca.__version__, "n_vectors": len(vec["xi"]),
            "status_counts": counts, "n_active": vec["n_active"],
            "dropped_unreliable_reference": vec["dropped_unreliable"],
            "dropped_unreliable_tags": vec.get("dropped_tags", []),
            **{k: vec[k] for k in ("n_moved", "n_moved_touchdown", "n_timing_fallbacks")
               if k in vec}, **info,
            "generated": time.strftime("%Y-%m-%dT%H:%M:%S")}


def _first_failure(d: Path, text: str) -> str:
    """``vector 12 (tag soft-fallback ...): status 2 (expected 2), max |P - P_python| = 0.164 m``
    from the test's output, with the vector's tag; or the test's last error line."""
    m = re.search(r"^vector (\d+): (.*)$", text, re.MULTILINE)
    if not m:
        lines = [ln.strip() for ln in text.splitlines()
                 if re.search(r"error|Error|overflow|failed|Segmentation|Abort", ln)]
        return lines[0] if lines else "(no output)"
    try:
        tag = json.loads((d / TAGS).read_text())[int(m.group(1))]
    except (OSError, ValueError, IndexError):
        tag = "?"
    return f"first failing vector {m.group(1)} (tag {tag}): {m.group(2).strip()}"


def _test(d: Path) -> tuple[int, int, str]:
    """Build then ``make test`` in d (then ``make clean``): passed, failed, output. BuildError if
    it does not build; `TestFailed` (the test's output in d / TEST_LOG) if the test fails."""
    make(d, "all")  # the test programs too (the context test where the package has one)
    try:
        r = subprocess.run(["make", "-s", f"CC={compiler()}", "test"], cwd=d, text=True,
                           capture_output=True, timeout=600, check=False)
        out, code = r.stdout, r.returncode
        text = r.stdout + "\n" + r.stderr
    except subprocess.TimeoutExpired:
        out, code, text = "", None, "make test: timed out after 600 s"
    m = re.search(r"(\d+) passed, (\d+) failed", out)
    if code == 0 and m and int(m.group(2)) == 0:
        make(d, "clean")
        return int(m.group(1)), 0, out
    (d / TEST_LOG).write_text(text)
    counts = f"{m.group(1)} passed, {m.group(2)} failed" if m else (
        "timed out" if code is None else f"exit {code}")
    raise TestFailed(f"make test: {counts}; {_first_failure(d, text)}")


def _generated(d: Path) -> set[str]:
    """The files (and links) under d, as relative paths: what this generator wrote there."""
    return {p.relative_to(d).as_posix() for p in d.rglob("*") if not p.is_dir()}


def _written_by_us(out_dir: Path, new: set[str]) -> set[str]:
    """The files of the previous package at out_dir that this generator wrote: its manifest
    (`MARKER`'s ``files``); a package older than the manifest: the files the new one writes."""
    try:
        files = json.loads((out_dir / MARKER).read_text()).get("files")
    except (OSError, ValueError, AttributeError):
        files = None
    return set(files) if isinstance(files, list) else set(new)


def _users_entries(out_dir: Path, ours: set[str]) -> list[str]:
    """What the user added to a package directory: files not in `ours`, and whole directories
    holding none of ours (``mynotes/``, ``build/``), as relative paths."""
    dirs_of_ours = {q for f in ours for q in map(str, Path(f).parents) if q != "."}
    out = []

    def walk(d: Path, prefix: str) -> None:
        for p in sorted(d.iterdir()):
            rel = prefix + p.name
            if p.is_dir() and not p.is_symlink():
                if rel in dirs_of_ours:
                    walk(p, rel + "/")
                else:
                    out.append(rel + "/")
            elif rel not in ours:
                out.append(rel)

    walk(out_dir, "")
    return out


def _move_into_place(tmp: Path, out_dir: Path) -> tuple[str, ...]:
    """Rename tmp to out_dir. A previous package there (replaced with force only, see
    `check_out_dir`) loses only the files this generator wrote (its manifest): everything the
    user added is moved into the new package first; returns those entries (kept). A user's
    file where the new package writes one is refused (SpecError), nothing changed."""
    if not out_dir.exists():
        tmp.rename(out_dir)
        return ()
    new = _generated(tmp)
    ours = _written_by_us(out_dir, new) | new
    kept = _users_entries(out_dir, ours)
    clash = [k for k in kept if (tmp / k.rstrip("/")).exists()
             or any(str(q) in new for q in Path(k.rstrip("/")).parents if str(q) != ".")]
    if clash:
        raise SpecError(str(out_dir), "out", "a package whose added files do not stand where "
                        "the new package writes its own (move them away, or choose another "
                        "--out)", ", ".join(clash[:3]))
    old = out_dir.parent / f".{out_dir.name}.old-{os.getpid()}-{time.time_ns()}"
    out_dir.rename(old)
    moved = []
    try:
        for rel in kept:
            dst = tmp / rel.rstrip("/")
            dst.parent.mkdir(parents=True, exist_ok=True)
            (old / rel.rstrip("/")).rename(dst)
            moved.append(rel)
        tmp.rename(out_dir)
    except BaseException:
        for rel in moved:  # the user's files back where they were, the old package in place
            (tmp / rel.rstrip("/")).rename(old / rel.rstrip("/"))
        old.rename(out_dir)
        raise
    shutil.rmtree(old, ignore_errors=True)
    return tuple(kept)


def _write(design: Design, solver: str, d: Path, n_vectors: int, verify: bool,
           scenarios: list[Scenario] | None, prefix: str = "cpmpc") -> Package:
    """Every file of the package into d, tested if verify; the package as it will be named."""
    if design.mpc.adapt in ("location", "location_timing"):
        info = write_adapt_sources(design, solver, d)
        vec = collect_adapt_vectors(design, n_vectors, solver, scenarios)
        write_adapt_vectors(d / VECTORS, vec)
    else:
        info = write_sources(MPCController(design, plugin=solver), d)
        vec = collect_vectors(design, n_vectors, solver, scenarios)
        write_vectors(d / VECTORS, vec)
    counts = {k.label: int(np.sum(vec["status"] == k)) for k in Status}
    (d / TAGS).write_text(json.dumps(vec["tags"]))
    apply_prefix(d, prefix)
    passed, failed, out = _test(d) if verify else (0, 0, "")
    meta = _metadata(design, solver, vec, counts, info)
    meta["prefix"] = prefix
    # the manifest: what a later --force replaces (all else in the directory is the user's)
    meta["files"] = sorted(_generated(d) | {MARKER})
    (d / MARKER).write_text(json.dumps(meta, indent=1, default=str))
    return Package(d, solver, len(vec["xi"]), counts, vec["n_active"], passed, failed, out,
                   tuple(vec.get("dropped_tags", ())))


def generate_package(design: Design, out_dir, solver: str | None = FALLBACK_SOLVER,
                     force: bool = False, n_vectors: int = 1000, verify: bool = True,
                     scenarios: list[Scenario] | None = None, prefix: str = "cpmpc") -> Package:
    """Write, build and test the C package of a design in out_dir (atomically); its C names
    under `prefix` (`workbench.codegen.prefix`: another than the default ``cpmpc`` lets two
    packages link into one program).

    Raises SpecError (non-generatable plugin, out_dir a file or a directory that is not a
    package of this generator, bad design options) before doing any work, BuildError (compiler
    missing, build or test failing) with nothing left at out_dir but what was there before;
    a package that fails its test (`TestFailed`) is kept as ``<out>.failed-<timestamp>``.
    """
    from ..sim.robot_design import resolve_robot_design

    # the robot's numbers (a no-op for a design the study resolved, or one without a robot)
    design = resolve_robot_design(design)
    check_prefix(prefix)
    solver, out_dir = check_inputs(design, out_dir, solver, force, verify)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.tmp-", dir=out_dir.parent))
    tmp.chmod(0o755)  # mkdtemp makes it 0700, which the package would keep
    try:
        pkg = _write(design, solver, tmp, n_vectors, verify, scenarios, prefix)
        kept = _move_into_place(tmp, out_dir)
    except TestFailed as err:
        kept = _keep_failed(tmp, out_dir)
        raise TestFailed(f"{err}; the package is kept in {kept} ({TEST_LOG})") from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return replace(pkg, path=out_dir, kept=kept)


def _keep_failed(tmp: Path, out_dir: Path) -> Path:
    """Rename a package that failed its test to ``<out>.failed-<timestamp>`` beside out_dir."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    kept = out_dir.parent / f"{out_dir.name}.failed-{stamp}"
    n = 1
    while kept.exists():
        n += 1
        kept = out_dir.parent / f"{out_dir.name}.failed-{stamp}-{n}"
    tmp.rename(kept)
    return kept
