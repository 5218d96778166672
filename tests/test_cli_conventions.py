"""CLI conventions: --version, `list` against the keys where they are defined, `run --dry-run`
(nothing runs, nothing is written), counts that read right, generated package permissions and
DART's zero-mass warnings on welded frames."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

import workbench
from workbench.cli import main
from workbench.cli.catalog import key_rows, unit_of
from workbench.codegen.stage import KEYS as CODEGEN_KEYS
from workbench.config.design import KEYS, QP_PLUGINS
from workbench.config.schedule import named_tables
from workbench.sim.fullbody.options import OPTIONS
from workbench.study import load_study, parse_study
from workbench.study.progress import expansion

ROOT = Path(__file__).resolve().parents[1]


def run_cli(capsys, *argv) -> tuple[int, str, str]:
    try:
        rc = main(list(argv))
    except SystemExit as e:  # argparse's --version / errors
        rc = e.code
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_version(capsys):
    rc, out, _ = run_cli(capsys, "--version")
    assert rc == 0
    assert out.startswith(f"workbench {workbench.__version__}")


def _rows(text: str) -> dict[str, list[str]]:
    """`list keys` output -> key -> its columns (split on runs of two spaces or more)."""
    import re

    lines = text.splitlines()
    return {cells[0]: cells for cells in (re.split(r"\s{2,}", ln.strip()) for ln in lines[1:])}


def test_list_keys_every_key_with_type_default_unit(capsys):
    rc, out, _ = run_cli(capsys, "list", "keys")
    assert rc == 0
    rows = _rows(out)
    expected = set(KEYS) | {f"dart.{k}" for k in OPTIONS} | {f"codegen.{k}" for k in CODEGEN_KEYS}
    assert set(rows) == expected
    # the columns are the definitions' facts, not copies
    key, typ, default, unit, desc = rows["model.z_com"]
    assert (typ, default, unit) == ("number", "0.8", "m") and desc == KEYS["model.z_com"][2]
    assert rows["walk.n_steps"][1:3] == ["integer", str(KEYS["walk.n_steps"][0])]
    assert rows["dart.zmp_delay_ms"][1:4] == ["number", "0.0", "ms"]
    assert rows["dart.com_ref"][1:3] == ["string", "'lipm'"]
    assert rows["dart.collide_all_links"][1:3] == ["boolean", "false"]
    assert rows["codegen.n_vectors"][1:3] == ["integer", "1000"]
    assert rows["codegen.solver"][2] == "unset"
    for k, cells in rows.items():
        assert len(cells) == 5 and cells[4], k


def test_units_from_descriptions():
    assert unit_of("gravity [m/s^2]") == "m/s^2"
    assert unit_of("ankle damping [N m s/rad] (default 5 %)") == "N m s/rad"
    assert unit_of("list of [x, y, yaw] f_0 .. f_{n+1}") == ""  # not a unit
    by_key = {r["key"]: r for r in key_rows()}
    assert by_key["walk.footprints"]["unit"] == ""
    assert by_key["sim.dt"]["unit"] == "s"


def test_list_schedules_plugins_studies_models(capsys):
    _, out, _ = run_cli(capsys, "list", "schedules")
    names = [ln.split()[0] for ln in out.splitlines()[1:]]
    assert names == named_tables()
    assert "table1            9          0.890" in out  # Table 1: 9 variables per axis, 0.89 s
    _, out, _ = run_cli(capsys, "list", "plugins")
    rows = {ln.split()[0]: ln.split()[1:] for ln in out.splitlines()[1:]}
    assert list(rows) == list(QP_PLUGINS)
    assert rows["daqp"][1] == "yes" and rows["osqp"][1] == "no"
    _, out, _ = run_cli(capsys, "list", "studies", "--dir", str(ROOT / "studies"))
    files = sorted(p.name for p in (ROOT / "studies").glob("*.toml"))
    assert [Path(ln.split()[0]).name for ln in out.splitlines()[1:]] == files
    _, out, _ = run_cli(capsys, "list", "models")
    assert [ln.split()[0] for ln in out.splitlines()[1:]] == ["g1", "icub", "romeo", "talos"]
    rc, _, err = run_cli(capsys, "list", "nonsense")
    assert rc == 2 and "invalid choice" in err


STUDY = """
[study]
name = "dry"
stages = ["nominal", {name = "codegen", scenarios = ["calm"]}]
[base]
mpc.schedule = "table1"
[sweep.axes]
"mpc.r" = [0.1, 0.2]
"dart.zmp_gain" = [0.0]
[[scenarios]]
name = "calm"
[[scenarios]]
name = "shove"
pushes = [{t = 2.0, dv = [0.0, 0.1]}]
"""


def test_dry_run_expands_without_running(tmp_path, capsys):
    path = tmp_path / "dry.toml"
    path.write_text(STUDY)
    out_dir = tmp_path / "out"
    rc, out, _ = run_cli(capsys, "run", str(path), "--out", str(out_dir), "--dry-run")
    assert rc == 0
    assert not out_dir.exists()  # nothing written
    study = load_study(path)
    assert len(study.jobs(out_dir)) == 6
    assert out.splitlines()[0].startswith(
        "study dry: 2 designs x (nominal on 2 scenarios + codegen on 1 scenario) = 6 jobs")
    assert "varying mpc.r" in out and "dart.zmp_gain" not in out.split("stages")[0].split(
        "varying")[1]  # the same for both designs
    for d in study.designs:
        assert d.name in out
    assert "nominal  on calm, shove" in out and "codegen  on calm" in out
    assert '"dv": [0.0, 0.1]' in out


@pytest.mark.parametrize("text, line", [
    ("", "1 design x 1 stage x 1 scenario = 1 job"),
    ('[[scenarios]]\nname = "a"\n[[scenarios]]\nname = "b"\n',
     "1 design x 1 stage x 2 scenarios = 2 jobs"),
    ('[sweep.axes]\n"mpc.r" = [0.1, 0.2, 0.3]\n', "3 designs x 1 stage x 1 scenario = 3 jobs"),
])
def test_counts_read_right(text, line):
    study = parse_study('[study]\nname = "c"\n' + text, "<test>")
    assert expansion(study) == line
    n = int(line.split("= ")[1].split()[0])
    assert len(study.jobs("/tmp/x")) == n


def test_every_canonical_study_counts_its_jobs():
    for p in sorted((ROOT / "studies").glob("*.toml")):
        study = load_study(p)
        n = int(expansion(study).rsplit("= ", 1)[1].split()[0])
        assert n == len(study.jobs("/tmp/x")), p.name


def test_generated_package_has_normal_permissions(tmp_path):
    from workbench import codegen
    from workbench.config import Design

    design = Design.from_dict({"mpc.schedule": "table2_3", "walk.n_steps": 2}, "<test>")
    pkg = codegen.generate_package(design, tmp_path / "pkg", "daqp", n_vectors=20, verify=False)
    mode = stat.S_IMODE(os.stat(pkg.path).st_mode)
    assert mode == 0o755, oct(mode)
    umask = os.umask(0)
    os.umask(umask)
    for f in pkg.path.iterdir():
        if f.is_file():
            assert stat.S_IMODE(f.stat().st_mode) == 0o666 & ~umask, f


URDF = """<robot name="r">
  <link name="base"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1"
    iyz="0" izz="1"/></inertial></link>
  <joint name="cam_joint" type="fixed"><parent link="base"/><child link="cam_frame"/></joint>
  <link name="cam_frame"><inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0"
    iyz="0" izz="0"/></inertial></link>
  <joint name="arm_joint" type="revolute"><parent link="base"/><child link="arm"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <link name="arm"><inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0"
    iyz="0" izz="0"/></inertial></link>
</robot>
"""

CHILD = """
import sys, dartpy as dart
from workbench.sim.dart_world import _parse_quietly
skel = _parse_quietly(dart.utils.DartLoader(), sys.argv[1])
print(skel.getNumBodyNodes())
"""


def test_dart_zero_mass_warning_only_for_moving_bodies(tmp_path):
    """The welded massless frame is not warned about, the moving massless link still is (the
    parse runs in a child: DART writes to the process's file descriptor 2)."""
    urdf = tmp_path / "r.urdf"
    urdf.write_text(URDF)
    env = {**os.environ}
    r = subprocess.run([sys.executable, "-c", CHILD, str(urdf)], capture_output=True,
                       text=True, env=env, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "3"
    assert "[arm]" in r.stderr and "zero mass" in r.stderr
    assert "cam_frame" not in r.stderr


def test_talos_parses_without_zero_mass_warnings():
    code = ("import dartpy as dart\n"
            "from workbench.sim.robot import load_robot_spec\n"
            "from workbench.sim.dart_world import _parse_quietly\n"
            "spec = load_robot_spec('talos')\n"
            "loader = dart.utils.DartLoader()\n"
            "[loader.addPackageDirectory(n, str(d)) for n, d in spec.packages.items()]\n"
            "print(_parse_quietly(loader, str(spec.urdf)).getNumDofs())\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert int(r.stdout) > 30
    assert "zero mass" not in r.stderr
