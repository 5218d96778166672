"""The package as a user installs it: a wheel built once per test session from a copy of the
tree (tests/conftest.py `built_wheel`), and the commands that install and run it outside this
session's environment (tests/test_wheel_install.py, tests/test_python_versions.py)."""

from __future__ import annotations

import os
import shutil
import site
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def clean_env() -> dict:
    """This environment without its PYTHONPATH (which may point into the repository)."""
    return {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}


def run(*cmd, timeout: float = 300, **kw) -> subprocess.CompletedProcess:
    """A command without this session's PYTHONPATH; its output in the error if it fails."""
    r = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, env=clean_env(),
                       timeout=timeout, check=False, **kw)
    if r.returncode != 0:
        raise AssertionError(f"{' '.join(map(str, cmd))}: exit {r.returncode}\n"
                             f"{r.stdout[-3000:]}\n{r.stderr[-3000:]}")
    return r


def source_copy(dst: Path) -> Path:
    """What a wheel is built from (a copy: the build writes build/ and *.egg-info)."""
    dst.mkdir()
    for f in ("pyproject.toml", "README.md"):
        shutil.copy2(REPO / f, dst / f)
    skip = shutil.ignore_patterns("__pycache__", "*.pyc")
    for d in ("workbench", "models"):
        shutil.copytree(REPO / d, dst / d, symlinks=True, ignore=skip)
    return dst


def build_wheel(tmp: Path) -> Path:
    """The project's wheel, built in tmp (nothing downloaded)."""
    src, dist = source_copy(tmp / "src"), tmp / "dist"
    run(sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index",
        "-q", "-w", dist, src)
    (whl,) = dist.glob("cpmpc_workbench-*.whl")
    return whl


def dependency_paths() -> list[str]:
    """.pth lines that let a new venv of this Python import this environment's dependencies:
    its site-packages and the lines of its .pth files (e.g. cmeel's for pinocchio), except
    those of an editable install of this project (they would import the repository's
    workbench)."""
    lines = []
    for sp in site.getsitepackages():
        lines.append(sp)
        for pth in sorted(Path(sp).glob("*.pth")):
            if "__editable__" not in pth.name and "cpmpc" not in pth.name:
                lines += pth.read_text().splitlines()
    return lines
