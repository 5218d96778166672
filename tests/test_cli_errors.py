"""Bad input: one line naming the file and the key, exit status 2, no traceback."""

import socket
import subprocess
import sys

import pytest

from workbench.study import Store

WORKBENCH = [sys.executable, "-c", "import sys; from workbench.cli import main; sys.exit(main())"]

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


def test_codegen_forwards_or_says_it_is_missing():
    res = run("codegen", "--help")
    assert "Traceback" not in res.stderr
    try:
        import workbench.codegen  # noqa: F401
    except ModuleNotFoundError:
        assert res.returncode == 1
        assert "not available" in res.stderr
