"""The wheel ships the robot model files: built from a copy of the tree, installed into a fresh
venv (nothing downloaded), a short full-body walk run from outside the repository loads the
installed models/talos.toml."""

import json
import os
import shutil
import site
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

RUN = """
import json, sys
import workbench
from workbench.config import Design, Scenario
from workbench.sim.fullbody import run_fullbody
d = Design.from_dict({"mpc.schedule": "table2_3", "mpc.solve_period": 0.002,
                      "walk.n_steps": 1, "robot.model": "talos"}, source="wheel-test")
m = run_fullbody(d, Scenario.from_dict({"duration": 1.0}), workdir="out").metrics
model = json.load(open("out/fullbody_settings.json"))["robot"]["source"]
print(json.dumps({"package": workbench.__file__, "model": model, "fell": m["fell"],
                  "sim_time_s": m["sim_time_s"]}))
"""


def _source_copy(dst: Path) -> Path:
    """What a wheel is built from (a copy: the build writes build/ and *.egg-info)."""
    dst.mkdir()
    for f in ("pyproject.toml", "README.md"):
        shutil.copy2(REPO / f, dst / f)
    skip = shutil.ignore_patterns("__pycache__", "*.pyc")
    for d in ("workbench", "models"):
        shutil.copytree(REPO / d, dst / d, symlinks=True, ignore=skip)
    return dst


def _dependency_paths() -> list[str]:
    """.pth lines that let the new venv import this environment's dependencies: its
    site-packages and the lines of its .pth files (e.g. cmeel's for pinocchio), except those of
    an editable install of this project (they would import the repository's workbench)."""
    lines = []
    for sp in site.getsitepackages():
        lines.append(sp)
        for pth in sorted(Path(sp).glob("*.pth")):
            if "__editable__" not in pth.name and "cpmpc" not in pth.name:
                lines += pth.read_text().splitlines()
    return lines


def run(*cmd, **kw) -> subprocess.CompletedProcess:
    """A command without this session's PYTHONPATH (which may point into the repository)."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    return subprocess.run(cmd, check=True, capture_output=True, text=True, env=env, timeout=300,
                          **kw)


def test_installed_wheel_walks_with_its_own_robot_models(tmp_path):
    src, dist, venv = _source_copy(tmp_path / "src"), tmp_path / "dist", tmp_path / "venv"
    run(sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index",
        "-q", "-w", str(dist), str(src))
    (whl,) = dist.glob("cpmpc_workbench-*.whl")
    # the package data of every layer: schedule tables, C templates, robot models
    shipped = set(zipfile.ZipFile(whl).namelist())
    assert {"workbench/config/tables/table2_3.toml", "workbench/codegen/templates/cpmpc.c",
            "workbench/codegen/templates/Makefile.in", "workbench/codegen/daqp/api.c",
            "workbench/codegen/daqp/LICENSE", "workbench/models/talos.toml"} <= shipped
    run(sys.executable, "-m", "venv", "--without-pip", str(venv))
    py = venv / "bin" / "python"
    run(sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "--no-index",
        "-q", str(whl))
    (purelib,) = venv.glob("lib/python*/site-packages")
    (purelib / "_deps.pth").write_text("\n".join(_dependency_paths()) + "\n")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    out = json.loads(run(str(py), "-c", RUN, cwd=elsewhere).stdout.strip().splitlines()[-1])
    assert Path(out["package"]).is_relative_to(purelib)
    assert Path(out["model"]) == purelib / "workbench" / "models" / "talos.toml"
    assert not Path(out["model"]).is_symlink() and not Path(out["model"]).is_relative_to(REPO)
    assert not out["fell"] and out["sim_time_s"] == pytest.approx(1.0)
