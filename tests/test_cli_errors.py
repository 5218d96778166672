"""Bad input: one line naming the file and the key, exit status 2, no traceback."""

import json
import re
import socket
import subprocess
from pathlib import Path

import pytest
from conftest import WORKBENCH

from workbench.study import Store

GOOD = """
[study]
name = "cli"
[base]
walk.n_steps = 1
walk.t_final = 0.5
"""


def run(*args, cwd=None):
    return subprocess.run([*WORKBENCH, *args], capture_output=True, text=True, timeout=120,
                          cwd=cwd)


def assert_one_line_error(res, *needles):
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr
    assert len(lines) == 1, res.stderr
    for n in needles:
        assert n in lines[0], lines[0]


CASES = {
    "malformed_toml": ("[study\nname = 'x'\n", ["toml", "valid TOML"]),
    "unknown_parameter": (GOOD + 'mpc.shedule = "table1"\n', ["base.mpc.shedule",
                                                              "mpc.schedule"]),
    "unknown_axis": (GOOD + '[sweep]\naxes."walk.nsteps" = [1, 2]\n', ["sweep.axes.walk.nsteps"]),
    "axis_wrong_type": (GOOD + '[sweep]\naxes."walk.n_steps" = ["one", "two"]\n',
                        ["sweep.axes.walk.n_steps", "an integer"]),
    "axis_not_a_list": (GOOD + '[sweep]\naxes."mpc.r" = 0.1\n', ["sweep.axes.mpc.r", "list"]),
    "empty_axis": (GOOD + '[sweep]\naxes."mpc.r" = []\n', ["sweep.axes.mpc.r", "non-empty"]),
    "empty_sweep": (GOOD + "[sweep]\nkind = 'grid'\n", ["sweep.axes", "non-empty"]),
    "random_without_samples": (GOOD + '[sweep]\nkind = "random"\naxes."mpc.r" = [1.0]\n',
                               ["sweep.samples"]),
    "core_schedule_error": (GOOD + 'mpc.schedule = { rows = [{ control_period = 0.015, '
                            'control_samples = 2, prediction_dt = 0.01 }] }\n',
                            ["rows[0].control_period", "multiple of prediction_dt"]),
    "core_enum_error": (GOOD + '[[designs]]\nname = "x"\nmpc.terminal = "soft"\n',
                        ["designs[0].mpc.terminal", "one of none, weight, hard"]),
    "bad_scenario": (GOOD + '[[scenarios]]\nname = "p"\npushes = [{ t = 1.0, dv = [0.1] }]\n',
                     ["pushes[0].dv", "two numbers"]),
    "unknown_stage": (GOOD.replace('name = "cli"', 'name = "cli"\nstages = ["fly"]'),
                      ["study.stages[0]", "nominal"]),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_study_file(tmp_path, case):
    text, needles = CASES[case]
    path = tmp_path / f"{case}.toml"
    path.write_text(text)
    assert_one_line_error(run("run", str(path), "--out", str(tmp_path / "out")), str(path),
                          *needles)


def test_missing_study_file(tmp_path):
    assert_one_line_error(run("run", str(tmp_path / "nope.toml")), "nope.toml", "file")


def test_unreachable_scheduler(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(GOOD)
    with socket.socket() as s:  # a free port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    res = run("run", str(path), "--out", str(tmp_path / "out"), "--scheduler",
              f"tcp://127.0.0.1:{port}")
    assert_one_line_error(res, "--scheduler", f"tcp://127.0.0.1:{port}", "reachable")


def test_output_directory_of_another_study(tmp_path):
    out = tmp_path / "out"
    with Store(out) as store:
        store.claim("someone_else")
    path = tmp_path / "s.toml"
    path.write_text(GOOD)
    assert_one_line_error(run("run", str(path), "--out", str(out)), "results.sqlite",
                          "study.name", "someone_else")


def test_report_of_a_directory_without_results(tmp_path):
    assert_one_line_error(run("report", str(tmp_path)), str(tmp_path), "results.sqlite")


def test_compare_unknown_table():
    assert_one_line_error(run("compare", "table1", "no_such_table"), "mpc.schedule",
                          "no_such_table")


CODEGEN_STUDY = GOOD + """
[[designs]]
name = "B"
mpc.schedule = "uniform_80ms_x20"
[[designs]]
name = "D"
mpc.schedule = "table2_3"
"""


def test_codegen_is_a_subcommand_with_its_options():
    res = run("codegen", "--help")
    assert res.returncode == 0, res.stderr
    for option in ("--design", "--out", "--solver", "--force"):
        assert option in res.stdout


def test_codegen_unknown_design_lists_the_studys_designs(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(CODEGEN_STUDY)
    res = run("codegen", str(path), "--design", "E", "--out", str(tmp_path / "o"))
    assert_one_line_error(res, str(path), "design", "B, D", "'E'")
    assert not (tmp_path / "o").exists()


def test_codegen_missing_study_file(tmp_path):
    res = run("codegen", str(tmp_path / "nope.toml"), "--design", "B", "--out",
              str(tmp_path / "o"))
    assert_one_line_error(res, "nope.toml", "file", "an existing study file")


def test_codegen_solver_that_cannot_generate_c(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(CODEGEN_STUDY)
    res = run("codegen", str(path), "--design", "B", "--out", str(tmp_path / "o"),
              "--solver", "qpoases")
    assert_one_line_error(res, "<command line>", "--solver", "daqp", "qpoases")


def test_codegen_build_error_is_one_line(tmp_path, monkeypatch, capsys):
    from workbench import codegen
    from workbench.cli import main

    def no_compiler(*args, **kwargs):
        raise codegen.BuildError("no C compiler (cc) on PATH")

    monkeypatch.setattr(codegen, "generate_package", no_compiler)
    path = tmp_path / "s.toml"
    path.write_text(CODEGEN_STUDY)
    assert main(["codegen", str(path), "--design", "D", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["workbench codegen: no C compiler (cc) on PATH"]


def test_codegen_solver_defaults_to_the_designs(tmp_path, monkeypatch, capsys):
    from workbench import codegen
    from workbench.cli import main

    calls = []

    def fake(design, out, solver, force=False, prefix="cpmpc"):
        calls.append((design.name, solver, force))
        return codegen.Package(Path(out), solver, 3, {"ok": 2, "failed": 1}, 1, 3, 0, "")

    monkeypatch.setattr(codegen, "generate_package", fake)
    path = tmp_path / "s.toml"
    path.write_text(CODEGEN_STUDY + '[[designs]]\nname = "Q"\nmpc.solver = "qrqp"\n'
                    '[[designs]]\nname = "O"\nmpc.solver = "osqp"\n'
                    '[[designs]]\nname = "G"\nmpc.solver = "osqp"\ncodegen.solver = "qrqp"\n')
    for name in ("B", "Q", "O", "G"):
        assert main(["codegen", str(path), "--design", name, "--out", str(tmp_path / name)]) == 0
    assert main(["codegen", str(path), "--design", "Q", "--out", str(tmp_path / "x"),
                 "--solver", "daqp", "--force"]) == 0
    assert calls == [("B", "daqp", False), ("Q", "qrqp", False), ("O", "daqp", False),
                     ("G", "qrqp", False), ("Q", "daqp", True)]
    first = capsys.readouterr().out.splitlines()[0]
    assert first == (f"wrote {tmp_path / 'B'} (design B, daqp): 3 vectors (ok 2, failed 1; 1 "
                     "with active ZMP rows); make test: 3 passed, 0 failed")


def test_codegen_writes_a_tested_package_of_the_named_design(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(CODEGEN_STUDY)
    out = tmp_path / "pkg"
    res = run("codegen", str(path), "--design", "B", "--out", str(out), "--solver", "qrqp")
    assert res.returncode == 0, res.stderr
    m = re.fullmatch(rf"wrote {re.escape(str(out))} \(design B, qrqp\): (\d+) vectors \(ok (\d+), "
                     r"fallback_terminal \d+, fallback_soft \d+, failed \d+; \d+ with active ZMP "
                     r"rows\); make test: (\d+) passed, 0 failed", res.stdout.strip())
    assert m, res.stdout
    assert int(m.group(1)) >= 1000 and int(m.group(3)) == int(m.group(1))
    meta = json.loads((out / "cpmpc_package.json").read_text())
    assert meta["design_name"] == "B" and meta["solver"] == "qrqp"
    assert meta["design"]["mpc.schedule"] == "uniform_80ms_x20"
    # a non-empty directory that is not a package is replaced only with --force
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    res = run("codegen", str(path), "--design", "B", "--out", str(tmp_path / "other"))
    assert_one_line_error(res, "out", "--force")
