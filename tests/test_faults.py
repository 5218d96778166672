"""Nothing is lost or destroyed (issue 11): exit statuses of `workbench run`, one run per output
directory (the lock, a stale lock), user directories never overwritten, a damaged store
reported, a failing C package kept for inspection."""

import fcntl
import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import WORKBENCH

from workbench.errors import SpecError
from workbench.study import Store, load_study
from workbench.study.store import LOCK_NAME, OutDirLock, check_out_dir

STUDY = """
[study]
name = "f"
[base]
walk.n_steps = 1
walk.t_final = 0.5
mpc.schedule = "uniform_80ms_x20"
mpc.backend = "python"
{designs}
"""


def run(*args, timeout=300):
    return subprocess.run([*WORKBENCH, *args], capture_output=True, text=True, timeout=timeout)


def one_line_error(res, *needles):
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr and len(lines) == 1, res.stderr
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


def study(tmp_path, designs="", name="f.toml"):
    path = tmp_path / name
    path.write_text(STUDY.format(designs=designs))
    return path


# --- exit statuses ----------------------------------------------------------------------------
def test_exit_0_when_every_job_gave_a_result_1_when_one_failed(tmp_path):
    ok = run("run", str(study(tmp_path)), "--out", str(tmp_path / "ok"), "--workers", "1",
             "--quiet", "--no-report")
    assert ok.returncode == 0, ok.stderr
    bad = study(tmp_path, '[[designs]]\nname = "good"\n[[designs]]\nname = "bad1"\n'
                          'mpc.solver_options = { bogus_option = 1 }\n[[designs]]\n'
                          'name = "bad2"\nmpc.solver_options = { other_bogus = 2 }\n', "b.toml")
    res = run("run", str(bad), "--out", str(tmp_path / "bad"), "--workers", "2", "--quiet",
              "--no-report")
    assert res.returncode == 1, res.stderr
    last = res.stderr.strip().splitlines()[-1]
    assert last.startswith("2 of 3 jobs failed: ")
    assert "bad1 / nominal / nominal: " in last and "bogus_option" in last
    assert "bad2 / nominal / nominal: " in last and "other_bogus" in last
    with Store(tmp_path / "bad") as store:  # the count is the store's
        assert sorted(r.design for r in store.rows() if not r.ok) == ["bad1", "bad2"]
    # a rerun that runs nothing still reports the stored failures
    again = run("run", str(bad), "--out", str(tmp_path / "bad"), "--quiet", "--no-report")
    assert again.returncode == 1 and again.stderr.strip().splitlines()[-1] == last


def test_exit_2_for_bad_input(tmp_path):
    path = tmp_path / "x.toml"
    path.write_text(STUDY.format(designs="").replace("walk.n_steps = 1", "walk.n_steps = 10**9"))
    one_line_error(run("run", str(path), "--out", str(tmp_path / "o")), str(path))
    path.write_text(STUDY.format(designs="").replace("walk.n_steps = 1",
                                                     "walk.n_steps = 1000000000"))
    one_line_error(run("run", str(path), "--out", str(tmp_path / "o")), "walk.n_steps", "limit")
    assert not (tmp_path / "o").exists()


# --- one run per output directory --------------------------------------------------------------
HOLD = """
import fcntl, json, os, sys, time
fd = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT)
fcntl.flock(fd, fcntl.LOCK_EX)
os.write(fd, json.dumps({"pid": os.getpid(), "host": "h", "started": "now"}).encode())
print("held", flush=True)
time.sleep(120)
"""


def test_second_run_on_a_directory_in_use_exits_2_naming_the_holder(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(out / LOCK_NAME)],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        t0 = time.monotonic()
        res = run("run", str(study(tmp_path)), "--out", str(out), "--quiet")
        line = one_line_error(res, str(out), f"PID {holder.pid} on h", "in use")
        assert time.monotonic() - t0 < 60, line  # it did not wait for the holder
        assert not (out / "results.sqlite").exists()  # nothing ran
    finally:
        holder.kill()
        holder.wait()
    # the holder was killed: its lock is stale and the next run takes it over
    res = run("run", str(study(tmp_path)), "--out", str(out), "--quiet", "--workers", "1",
              "--no-report")
    assert res.returncode == 0, res.stderr
    meta = json.loads((out / LOCK_NAME).read_text())
    assert meta["pid"] != holder.pid and meta["host"] == socket.gethostname()


def test_lock_in_process_is_exclusive_and_released(tmp_path):
    with OutDirLock(tmp_path):
        fd = os.open(tmp_path / LOCK_NAME, os.O_RDWR)
        with pytest.raises(BlockingIOError):  # flock: another open file description
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(SpecError, match=f"PID {os.getpid()} on"):
            OutDirLock(tmp_path).__enter__()
        os.close(fd)
    with OutDirLock(tmp_path) as again:  # released on exit
        assert again.fd is not None


def test_stale_lock_file_of_a_killed_run_is_taken_over(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", HOLD, str(tmp_path / LOCK_NAME)],
                            stdout=subprocess.PIPE, text=True)
    assert dead.stdout.readline().strip() == "held"
    dead.kill()  # SIGKILL: no clean-up, the file stays with the dead holder's PID in it
    dead.wait()
    assert json.loads((tmp_path / LOCK_NAME).read_text())["pid"] == dead.pid
    with OutDirLock(tmp_path):
        assert json.loads((tmp_path / LOCK_NAME).read_text())["pid"] == os.getpid()


# --- user files never destroyed ---------------------------------------------------------------
def test_run_refuses_a_folder_it_did_not_create(tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "report.md").write_text("my own report")
    (mine / "results.csv").write_text("a,b\n1,2\n")
    res = run("run", str(study(tmp_path)), "--out", str(mine))
    one_line_error(res, str(mine), "report.md", "results.csv", "another --out")
    assert (mine / "report.md").read_text() == "my own report"
    assert sorted(p.name for p in mine.iterdir()) == ["report.md", "results.csv"]


def test_run_at_an_existing_file_is_one_line(tmp_path):
    f = tmp_path / "notes.txt"
    f.write_text("keep")
    one_line_error(run("run", str(study(tmp_path)), "--out", str(f)), "it is a file")
    assert f.read_text() == "keep"


def test_study_directories_of_this_tool_are_accepted(tmp_path):
    check_out_dir(tmp_path / "new")           # does not exist
    (tmp_path / "empty").mkdir()
    check_out_dir(tmp_path / "empty")
    with Store(tmp_path / "store"):
        pass
    check_out_dir(tmp_path / "store")
    # a committed report of this tool, kept without its database (reports/*)
    shipped = Path(__file__).parents[1] / "reports" / "paper_nominal"
    check_out_dir(shipped)
    # the same files with a report.md of someone else are refused
    other = tmp_path / "other"
    (other / "figures").mkdir(parents=True)
    (other / "report.md").write_text("# Study notes\n\nmine\n")
    with pytest.raises(SpecError, match="other files"):
        check_out_dir(other)


def test_damaged_store_is_reported_not_replaced(tmp_path):
    path = study(tmp_path)
    out = tmp_path / "out"
    res = run("run", str(path), "--out", str(out), "--quiet", "--workers", "1", "--no-report")
    assert res.returncode == 0, res.stderr
    db = out / "results.sqlite"
    data = db.read_bytes()
    assert len(data) > 4096
    for wal in out.glob("results.sqlite-*"):
        wal.unlink()
    db.write_bytes(data[: len(data) // 2])  # truncated
    damaged = db.read_bytes()
    res = run("run", str(path), "--out", str(out), "--quiet")
    one_line_error(res, "results.sqlite", "damaged", "move it aside")
    assert db.read_bytes() == damaged  # never silently replaced
    db.write_bytes(b"not a database at all" * 100)
    one_line_error(run("report", str(out)), "results.sqlite", "damaged")
    assert load_study(path).designs  # (the study itself is fine)


# --- C packages --------------------------------------------------------------------------------
def codegen_design():
    from workbench.config import Design

    return Design.from_dict({"name": "B", "mpc.schedule": "uniform_80ms_x20",
                             "walk.n_steps": 2}, "test_faults")


def test_codegen_force_never_replaces_a_foreign_folder(tmp_path):
    from workbench import codegen

    thesis = tmp_path / "thesis"
    (thesis / "keep").mkdir(parents=True)
    (thesis / "thesis.tex").write_text("\\documentclass{article}")
    for force in (False, True):
        with pytest.raises(SpecError) as e:
            codegen.generate_package(codegen_design(), thesis, "qrqp", force=force)
        assert "thesis.tex" in str(e.value) and "--force replaces only" in str(e.value)
    assert (thesis / "thesis.tex").read_text() == "\\documentclass{article}"
    assert (thesis / "keep").is_dir() and list(tmp_path.iterdir()) == [thesis]
    # the command: one line, exit 2, the folder untouched
    path = tmp_path / "s.toml"
    path.write_text('[study]\nname = "s"\n[[designs]]\nname = "B"\n'
                    'mpc.schedule = "uniform_80ms_x20"\n')
    res = run("codegen", str(path), "--design", "B", "--out", str(thesis), "--force")
    one_line_error(res, str(thesis), "thesis.tex", "--force replaces only")
    assert sorted(p.name for p in thesis.iterdir()) == ["keep", "thesis.tex"]
    # --out at a file, and under a file: one line, exit 2
    f = tmp_path / "notes.txt"
    f.write_text("x")
    one_line_error(run("codegen", str(path), "--design", "B", "--out", str(f), "--force"),
                   "it is a file")
    one_line_error(run("codegen", str(path), "--design", "B", "--out", str(f / "pkg")),
                   "is a file")
    assert f.read_text() == "x"


def test_package_failing_its_test_is_kept_with_the_failing_vector(tmp_path, monkeypatch):
    """One expected output moved by 0.25 m: make test fails on that vector; the package is
    kept beside the target, the error names the vector, its tag and the difference."""
    from workbench import codegen
    from workbench.codegen import package

    real = package.write_vectors
    bad = {}

    def shifted(path, vec):
        k = len(vec["P"]) // 2
        vec["P"][k, 0] += 0.25
        bad.update(k=k, tag=vec["tags"][k])
        real(path, vec)

    monkeypatch.setattr(package, "write_vectors", shifted)
    out = tmp_path / "pkg"
    with pytest.raises(codegen.BuildError) as e:
        codegen.generate_package(codegen_design(), out, "qrqp", n_vectors=40)
    msg = str(e.value)
    assert "\n" not in msg and not out.exists()
    (kept,) = [p for p in tmp_path.iterdir() if p.name.startswith("pkg.failed-")]
    assert f"kept in {kept}" in msg
    assert f"first failing vector {bad['k']} (tag {bad['tag']})" in msg
    assert "1 failed" in msg and "0.25 m" in msg
    # the kept package is whole: its vectors, sources and the test's output
    assert (kept / "test_vectors.bin").exists() and (kept / "cpmpc.c").exists()
    assert f"vector {bad['k']}:" in (kept / "make_test.log").read_text()
    assert not [p for p in tmp_path.iterdir() if ".tmp-" in p.name]
