"""The wheel ships the package's data files: built from a copy of the tree, its file list is the
tracked data files of workbench/ (and of the robot models it links to); installed into a fresh
venv (nothing downloaded), a short full-body walk run from outside the repository loads the
installed models/talos.toml, and the C package of an adapting (``location``) design is
generated, built and tested from the installed templates."""

import json
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from wheels import REPO, dependency_paths, run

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

LOCATION = """
import json
import workbench
from workbench import codegen
from workbench.config import Design
d = Design.from_dict({"name": "L", "mpc.schedule": "table2_3", "mpc.adapt": "location",
                      "walk.n_steps": 2}, source="wheel-test")
p = codegen.generate_package(d, "pkg", "daqp", n_vectors=20)
print(json.dumps({"package": workbench.__file__, "passed": p.test_passed,
                  "failed": p.test_failed}))
"""


def _tracked_data_files() -> set[str]:
    """The non-Python files git tracks under workbench/, those of the robot models it links
    to (workbench/models -> models/) under workbench/models/."""
    if shutil.which("git") is None:
        pytest.skip("git is not installed (the tracked files are the reference)")
    r = subprocess.run(["git", "ls-files", "-s", "workbench", "models"], cwd=REPO,
                       capture_output=True, text=True, check=False)
    if r.returncode != 0 or not r.stdout.strip():
        pytest.skip("not a git checkout: " + r.stderr.strip()[:200])
    out = set()
    for line in r.stdout.splitlines():
        mode, _, _, path = line.split(maxsplit=3)
        if mode == "120000" or path.endswith(".py"):  # a symlink (workbench/models), code
            continue
        out.add("workbench/" + path if path.startswith("models/") else path)
    return out


def test_the_wheel_holds_every_data_file_of_the_package(built_wheel):
    names = zipfile.ZipFile(built_wheel).namelist()
    shipped = {n for n in names if n.startswith("workbench/") and not n.endswith(".py")}
    expected = _tracked_data_files()
    assert "workbench/codegen/templates/adapt/cpmpc_adapt.c" in expected
    assert shipped == expected, (f"missing from the wheel: {sorted(expected - shipped)}; "
                                 f"not tracked: {sorted(shipped - expected)}")


@pytest.fixture(scope="module")
def installed(built_wheel, tmp_path_factory):
    """A fresh venv of this Python holding the wheel, importing this environment's
    dependencies; and a directory outside the repository to run it in."""
    venv = tmp_path_factory.mktemp("venv")
    run(sys.executable, "-m", "venv", "--clear", "--without-pip", venv)
    py = venv / "bin" / "python"
    run(sys.executable, "-m", "pip", "--python", py, "install", "--no-deps", "--no-index",
        "-q", built_wheel)
    (purelib,) = venv.glob("lib/python*/site-packages")
    (purelib / "_deps.pth").write_text("\n".join(dependency_paths()) + "\n")
    return py, purelib, tmp_path_factory.mktemp("elsewhere")


def test_installed_wheel_walks_with_its_own_robot_models(installed):
    py, purelib, elsewhere = installed
    out = json.loads(run(py, "-c", RUN, cwd=elsewhere).stdout.strip().splitlines()[-1])
    assert Path(out["package"]).is_relative_to(purelib)
    assert Path(out["model"]) == purelib / "workbench" / "models" / "talos.toml"
    assert not Path(out["model"]).is_symlink() and not Path(out["model"]).is_relative_to(REPO)
    assert not out["fell"] and out["sim_time_s"] == pytest.approx(1.0)


@pytest.mark.slow
def test_installed_wheel_generates_the_c_package_of_a_location_design(installed):
    py, purelib, elsewhere = installed
    out = json.loads(run(py, "-c", LOCATION, cwd=elsewhere, timeout=900)
                     .stdout.strip().splitlines()[-1])
    assert Path(out["package"]).is_relative_to(purelib)
    assert (out["passed"], out["failed"]) == (20, 0)
    assert (elsewhere / "pkg" / "cpmpc_adapt.c").is_file()
