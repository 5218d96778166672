"""Running studies for real: resume after SIGKILL, failures and timeouts, reruns by hash."""

import os
import signal
import sqlite3
import subprocess
import time
from pathlib import Path

from conftest import WORKBENCH

from workbench.study import LocalExecutor, Store, load_study, run_study

SHORT = """
[study]
name = "{name}"
timeout_s = {timeout}
[base]
walk.n_steps = {steps}
walk.t_final = 0.5
mpc.schedule = "{schedule}"
{extra}
[sweep]
axes."mpc.r" = {rs}
[[scenarios]]
name = "nominal"
[[scenarios]]
name = "push"
pushes = [{{ t = 0.9, dv = [0.0, 0.1] }}]
"""


def write_study(tmp_path, name="s", timeout=120, steps=1, schedule="uniform_80ms_x20",
                rs="[0.1, 0.2]", extra=""):
    path = tmp_path / f"{name}.toml"
    path.write_text(SHORT.format(name=name, timeout=timeout, steps=steps, schedule=schedule,
                                 rs=rs, extra=extra))
    return path


def stored(out):
    db = sqlite3.connect(Path(out) / "results.sqlite")
    rows = db.execute("SELECT design, scenario, status FROM results").fetchall()
    db.close()
    return rows


def test_killed_run_loses_nothing_and_resumes_without_duplicates(tmp_path):
    rs = "[" + ", ".join(str(0.05 * (i + 1)) for i in range(8)) + "]"
    study = write_study(tmp_path, steps=8, schedule="uniform_40ms_x40", rs=rs)
    out = tmp_path / "out"
    proc = subprocess.Popen([*WORKBENCH, "run", str(study), "--out", str(out), "--workers", "2",
                             "--quiet"], stderr=subprocess.PIPE, stdout=subprocess.PIPE)
    n_before = 0
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if (out / "results.sqlite").exists():
            try:
                n_before = len(stored(out))
            except sqlite3.OperationalError:
                n_before = 0
            if n_before >= 1:
                break
        time.sleep(0.05)
    assert proc.poll() is None, "the study finished before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    survivors = stored(out)
    assert 1 <= len(survivors) < 16
    assert all(s == "ok" for _, _, s in survivors)

    res = subprocess.run([*WORKBENCH, "run", str(study), "--out", str(out), "--workers", "2",
                          "--no-report"], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert f"ran {16 - len(survivors)} " in res.stderr
    final = stored(out)
    assert len(final) == 16
    assert len({(d, s) for d, s, _ in final}) == 16
    assert set(survivors) <= set(final)


def test_failing_and_timed_out_designs_are_recorded_and_the_others_go_on(tmp_path):
    # "ok" (a 0.5 s walk) takes about 0.2-0.6 s on the loaded 2 cores, "slow" (200 steps on the
    # Python MPC with 80 variables) 10-20 s: the 3 s timeout sits far from both
    study = load_study(write_study(
        tmp_path, timeout=3, rs="[0.1]",
        extra='[[designs]]\nname = "ok"\nmpc.backend = "python"\n'
              '[[designs]]\nname = "bad"\nmpc.solver_options = { bogus_option = 1 }\n'
              '[[designs]]\nname = "slow"\nwalk.n_steps = 200\nwalk.t_final = 60.0\n'
              'mpc.schedule = "uniform_40ms_x40"\nmpc.backend = "python"\n'))
    out = tmp_path / "out"
    summary = run_study(study, out, LocalExecutor(2), progress=False)
    assert (summary.ran, summary.ok, summary.failed) == (6, 2, 4)
    with Store(out) as store:
        rows = {(r.design, r.scenario): r for r in store.rows()}
    assert rows[("ok[r=0.1]", "nominal")].status == "ok"
    assert rows[("ok[r=0.1]", "push")].metrics["cp_err_rms_mm"] > 0
    assert "Unknown option: bogus_option" in rows[("bad[r=0.1]", "nominal")].error
    assert rows[("slow[r=0.1]", "push")].error == "timed out after 3 s"


def test_rerun_runs_only_missing_changed_or_retried(tmp_path):
    path = write_study(tmp_path, rs="[0.1, 0.2]")
    out = tmp_path / "out"
    first = run_study(load_study(path), out, LocalExecutor(2), progress=False)
    assert (first.ran, first.skipped) == (4, 0)
    again = run_study(load_study(path), out, LocalExecutor(2), progress=False)
    assert (again.ran, again.skipped) == (0, 4)
    path.write_text(path.read_text().replace("[0.1, 0.2]", "[0.1, 0.3]"))
    changed = run_study(load_study(path), out, LocalExecutor(2), progress=False)
    assert (changed.ran, changed.skipped) == (2, 2)

    bad = path.read_text().replace('mpc.schedule = "uniform_80ms_x20"',
                                   'mpc.schedule = "uniform_80ms_x20"\n'
                                   'mpc.solver_options = { bogus_option = 1 }')
    path.write_text(bad)
    failing = run_study(load_study(path), out, LocalExecutor(2), progress=False)
    assert (failing.ran, failing.failed) == (4, 4)
    kept = run_study(load_study(path), out, LocalExecutor(2), progress=False)
    assert kept.ran == 0
    retried = run_study(load_study(path), out, LocalExecutor(2), retry_failed=True,
                        progress=False)
    assert (retried.ran, retried.failed) == (4, 4)
    with Store(out) as store:
        rows = store.rows()
    # kept: r = 0.1, 0.2, 0.3 ok (3 designs x 2 scenarios), the failed attempts replaced in place
    assert len(rows) == 10
    assert sum(r.status == "failed" for r in rows) == 4
