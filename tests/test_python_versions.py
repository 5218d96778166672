"""Every Python that pyproject.toml declares works: the oldest and the newest minor version of
``requires-python`` each get a fresh virtual environment (uv's when uv is installed, else the
interpreter's own venv and pip; dependencies from the package registry, pip's or uv's cache
once downloaded), the session's wheel installed with its dependencies, and the installed
``workbench`` runs --version, list, a dry run, a two-job study with its report and a codegen
from a directory outside the repository. A Python that is not on this machine (uv, pyenv,
python3.X on PATH) is a skip that names it."""

from __future__ import annotations

import glob
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from wheels import REPO, run

from workbench.tomlio import read

pytestmark = pytest.mark.slow

TWO_JOBS = """
[study]
name = "two"
stages = ["nominal"]

[base]
walk.n_steps = 1

[[designs]]
name = "C"
mpc.schedule = "table1"

[[designs]]
name = "D"
mpc.schedule = "table2_3"
"""


def declared() -> tuple[str, str]:
    """The oldest and the newest Python (``3.X``) of requires-python (``>=3.A,<3.B``)."""
    spec = read(REPO / "pyproject.toml")["project"]["requires-python"]
    lo = re.search(r">=\s*3\.(\d+)", spec)
    hi = re.search(r"<\s*3\.(\d+)", spec) or re.search(r"<=\s*3\.(\d+)", spec)
    assert lo and hi, f"requires-python {spec!r} needs a lower and an upper bound"
    newest = int(hi.group(1)) - (1 if spec[hi.start():hi.start() + 2] != "<=" else 0)
    return f"3.{lo.group(1)}", f"3.{newest}"


def _version_of(py: str) -> str | None:
    try:
        r = subprocess.run([py, "-c", "import sys; print('%d.%d' % sys.version_info[:2])"],
                           capture_output=True, text=True, timeout=60, check=False)
    except OSError:
        return None
    return r.stdout.strip() if r.returncode == 0 else None


def uv() -> str | None:
    """uv (a test dependency: beside this Python, else on the PATH), or None."""
    beside = Path(sys.executable).parent / "uv"
    return str(beside) if beside.is_file() else shutil.which("uv")


def find_python(version: str) -> str | None:
    """An interpreter of ``version`` (3.X): uv's, pyenv's (newest patch), python3.X on PATH."""
    candidates = []
    if uv():
        r = subprocess.run([uv(), "python", "find", version], capture_output=True, text=True,
                           check=False)
        candidates += r.stdout.split()[:1] if r.returncode == 0 else []
    root = os.environ.get("PYENV_ROOT", str(Path.home() / ".pyenv"))
    def patch(p: str) -> int:  # .../versions/3.13.0/bin/python -> 0
        tail = Path(p).parents[1].name.split(".")[-1]
        return int(tail) if tail.isdigit() else -1

    candidates += sorted(glob.glob(f"{root}/versions/{version}.*/bin/python"), key=patch,
                         reverse=True)
    candidates += [p for p in (shutil.which(f"python{version}"),) if p]
    return next((c for c in candidates if _version_of(c) == version), None)


def _venv(py: str, venv: Path, wheel: Path) -> Path:
    """A fresh venv of interpreter py holding the wheel and its dependencies."""
    if uv():
        run(uv(), "venv", "-q", "--python", py, venv)
        run(uv(), "pip", "install", "-q", "--python", venv / "bin" / "python", wheel,
            timeout=1800)
    else:
        run(py, "-m", "venv", venv)
        run(venv / "bin" / "python", "-m", "pip", "install", "-q", wheel, timeout=1800)
    return venv / "bin"


@pytest.mark.parametrize("which", ["oldest", "newest"])
def test_a_declared_python_installs_and_runs_the_workbench(which, built_wheel, tmp_path):
    version = dict(zip(("oldest", "newest"), declared()))[which]
    py = find_python(version)
    if py is None:
        pytest.skip(f"Python {version} (the {which} that pyproject.toml declares) is not on "
                    "this machine: looked for uv, pyenv (~/.pyenv/versions), python"
                    f"{version} on PATH")
    bin_ = _venv(py, tmp_path / "venv", built_wheel)
    here = tmp_path / "elsewhere"
    here.mkdir()
    wb = bin_ / "workbench"

    def cli(*args, timeout=600):
        return run(wb, *args, cwd=here, timeout=timeout)

    where = run(bin_ / "python", "-c", "import sys, workbench; print('%d.%d' % "
                "sys.version_info[:2], workbench.__file__)", cwd=here).stdout.split()
    assert where[0] == version and Path(where[1]).is_relative_to(tmp_path / "venv")
    project = read(REPO / "pyproject.toml")["project"]
    assert cli("--version").stdout.startswith(f"workbench {project['version']}")
    assert "paper_nominal" in cli("list", "studies", "--dir", REPO / "studies").stdout
    assert "walk.t_ss" in cli("list", "keys").stdout
    dry = cli("run", REPO / "studies" / "paper_nominal.toml", "--dry-run").stdout
    assert re.search(r"= (\d+) jobs", dry)
    (here / "two.toml").write_text(TWO_JOBS)
    r = cli("run", "two.toml", "--out", "two", "--workers", "1", "--quiet")
    assert "ran 2 (2 ok, 0 failed)" in r.stderr
    assert (here / "two" / "report.md").is_file() and (here / "two" / "results.csv").is_file()
    rows = (here / "two" / "results.csv").read_text().splitlines()
    assert len(rows) == 3  # a header, the two jobs
    g = cli("codegen", "two.toml", "--design", "C", "--out", "pkg", timeout=900).stdout
    assert re.search(r"make test: 1000 passed, 0 failed", g), g
