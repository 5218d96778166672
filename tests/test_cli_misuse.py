"""The command line under misuse (issue 19): a study by its name and "did you mean" for unknown
studies, schedules and robot models; --design / --scenario / --stage globs for run and report;
a dry run's wall-time estimate; quiet on a closed pipe; error lines whole; exit statuses
(2 bad input, 1 a failed job, 3 an internal error with its traceback in a file)."""

import csv
import os
import re
import subprocess
from pathlib import Path
from types import SimpleNamespace

import pytest
from conftest import WORKBENCH

from workbench import cli
from workbench.cli import main
from workbench.config import Design
from workbench.errors import SpecError, WorkbenchError

REPO = Path(__file__).resolve().parents[1]

TWO_BY_TWO = """
[study]
name = "sel"
[base]
walk.n_steps = 1
walk.t_final = 0.5
mpc.backend = "python"
[[designs]]
name = "B_slow"
mpc.schedule = "uniform_80ms_x20"
[[designs]]
name = "C_fine"
mpc.schedule = "table1"
[[scenarios]]
name = "calm"
[[scenarios]]
name = "push_y"
pushes = [{ t = 1.0, dv = [0.0, 0.05] }]
"""


def wb(*args, cwd=REPO, **kw):
    return subprocess.run([*WORKBENCH, *map(str, args)], capture_output=True, text=True,
                          timeout=300, cwd=cwd, **kw)


def one_line(res, status=2):
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == status and len(lines) == 1, res.stderr
    assert "Traceback" not in res.stderr
    return lines[0]


# --- names ------------------------------------------------------------------------------------
def test_a_study_runs_by_the_name_list_studies_prints():
    listed = wb("list", "studies").stdout
    assert re.search(r"^studies/paper_nominal\.toml\s+paper_nominal\s", listed, re.M)
    by_name = wb("run", "paper_nominal", "--dry-run")
    assert by_name.returncode == 0, by_name.stderr
    by_file = wb("run", "studies/paper_nominal.toml", "--dry-run")
    assert by_name.stdout.splitlines()[0] == by_file.stdout.splitlines()[0]
    assert "paper_nominal" in by_name.stdout.splitlines()[0]


def test_an_unknown_study_lists_the_known_ones_and_suggests_one():
    line = one_line(wb("run", "paper_nomnal", "--dry-run"))
    assert "did you mean 'paper_nominal'?" in line
    assert "push_recovery" in line and "studies/" in line
    line = one_line(wb("codegen", "codegn", "--design", "C", "--out", "/tmp/never-written"))
    assert "did you mean 'codegen'?" in line
    # a path stays a path: a missing file is named as one
    line = one_line(wb("run", "studies/paper_nomnal.toml"))
    assert "studies/paper_nomnal.toml: file: expected an existing study file" in line


def test_unknown_schedules_and_robot_models_list_the_known_ones_and_suggest_one(tmp_path):
    with pytest.raises(SpecError) as e:
        Design.from_dict({"mpc.schedule": "tabel1"}, "my.toml")
    assert "did you mean 'table1'?" in str(e.value) and "uniform_80ms_x20" in str(e.value)
    study = tmp_path / "s.toml"
    study.write_text('[study]\nname = "m"\nstages = ["dart"]\n[base]\nrobot.model = "tallos"\n')
    line = one_line(wb("run", study, "--dry-run"))
    assert "robot.model" in line and "(g1, icub, romeo, talos; did you mean 'talos'?)" in line


# --- selections ---------------------------------------------------------------------------------
def _results(out):
    with open(out / "results.csv") as f:
        return sorted((r["design"], r["scenario"]) for r in csv.DictReader(f))


def test_run_and_report_take_design_scenario_and_stage_globs(tmp_path):
    study = tmp_path / "sel.toml"
    study.write_text(TWO_BY_TWO)
    out = tmp_path / "out"
    dry = wb("run", study, "--out", out, "--dry-run", "--design", "B*", "--scenario", "calm")
    assert dry.returncode == 0 and "1 design x 1 stage x 1 scenario = 1 job" in dry.stdout
    assert "rough" in dry.stdout  # no stored job time yet
    r = wb("run", study, "--out", out, "--workers", "1", "--quiet", "--design", "B*",
           "--scenario", "calm")
    assert r.returncode == 0 and "ran 1 (1 ok, 0 failed)" in r.stderr, r.stderr
    assert _results(out) == [("B_slow", "calm")]
    r = wb("run", study, "--out", out, "--workers", "1", "--quiet", "--scenario", "push_?")
    assert "ran 2 (2 ok, 0 failed)" in r.stderr, r.stderr
    assert _results(out) == [("B_slow", "push_y"), ("C_fine", "push_y")]
    # the estimate from the stored job times, only the job not stored yet
    dry = wb("run", study, "--out", out, "--dry-run").stdout
    assert re.search(r"estimate: 1 jobs to run \(3 stored\).*nominal 1 x [0-9.]+ s \(mean of 3 "
                     r"stored job times\)", dry), dry
    # a report of a subset, and the whole latest run
    assert wb("report", out, "--design", "C_*").returncode == 0
    assert _results(out) == [("C_fine", "push_y")]
    assert wb("report", out, "--stage", "nominal").returncode == 0
    assert _results(out) == [("B_slow", "push_y"), ("C_fine", "push_y")]
    # a glob matching nothing: one line listing the names there are
    line = one_line(wb("run", study, "--out", out, "--design", "D*"))
    assert "--design" in line and "B_slow, C_fine" in line and "'D*'" in line
    line = one_line(wb("report", out, "--scenario", "windy"))
    assert "--scenario" in line and "push_y" in line


# --- output and exit statuses -----------------------------------------------------------------
def test_a_closed_pipe_is_quiet():
    read, write = os.pipe()
    os.close(read)  # the reader is gone before the first line (``| head -0``)
    try:
        r = subprocess.run([*WORKBENCH, "run", "push_recovery", "--dry-run"], stdout=write,
                           stderr=subprocess.PIPE, text=True, timeout=120, cwd=REPO)
    finally:
        os.close(write)
    assert r.stderr == "" and r.returncode == 141, r.stderr


def test_a_failed_jobs_reasons_are_whole(capsys):
    why = ("RuntimeError: " + "the solver said something long " * 12
           + "(at nominal.py:123)")
    summary = SimpleNamespace(failures=[("D / nominal / calm", why)], total=4)
    assert cli._failure_status(summary) == 1
    line = capsys.readouterr().err.strip()
    assert line.endswith("(at nominal.py:123)") and "\n" not in line


def test_an_internal_error_is_one_line_exit_3_with_its_traceback_in_a_file(monkeypatch,
                                                                          capsys, tmp_path):
    from workbench.report import plan

    def broken(*a, **k):
        raise KeyError("a bug inside the workbench")

    monkeypatch.setattr(plan, "dry_run_text", broken)
    monkeypatch.setattr(cli.tempfile, "gettempdir", lambda: str(tmp_path))
    assert main(["run", str(REPO / "studies" / "paper_nominal.toml"), "--dry-run"]) == 3
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("internal error: KeyError:"), err
    path = Path(re.search(r"traceback in (\S+);", lines[0]).group(1))
    assert path.parent == tmp_path and "Traceback" in path.read_text()
    assert "broken" in path.read_text()  # where it was raised


def test_the_exit_statuses_of_bad_input_tools_and_internal_errors():
    from workbench.codegen import BuildError

    assert issubclass(SpecError, WorkbenchError) and SpecError.exit_status == 2
    assert issubclass(BuildError, WorkbenchError) and BuildError.exit_status == 2
    assert WorkbenchError.exit_status == 3
    r = wb("run", "studies/paper_nominal.toml", "--workers", "0")
    assert one_line(r).startswith("error: --workers")
