"""A real full output directory (issue 11): "An output directory that becomes read-only or full
gives a clear error, and the results already committed survive in the store."

Two real ways for writes to fail, each in a `workbench run` subprocess, each a study of 8 jobs
(one trace of ~170 kB each) after a first run has committed one result:

* a file size limit (``RLIMIT_FSIZE`` of 100 kB, SIGXFSZ ignored, as any shell's ``ulimit -f``):
  the trace of the next job fails with EFBIG while the store (a few pages) still takes writes,
  so a job failure caused by the output directory could be stored as the job's result; needs
  nothing but Linux;
* a full tmpfs (a private mount namespace, root): a filler file leaves 64 kB, less than one
  trace; then, with every result stored, 200 kB free: room for the store, not for the report.

Each must end with one line (exit 2, no traceback) naming the cause, leave the committed rows
intact (counted in the store with sqlite3 directly), and resume after the space is back with
nothing lost or repeated.
"""

from __future__ import annotations

import os
import resource
import signal
import sqlite3
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

STUDY = """
[study]
name = "disk_full"
[base]
walk.n_steps = 1
walk.t_final = 0.5
mpc.backend = "python"
mpc.schedule = "table1"
[sweep]
kind = "grid"
[sweep.axes]
"mpc.r" = {values}
"""
ALL = "[0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8]"


def studies(tmp_path: Path) -> tuple[Path, Path]:
    one, eight = tmp_path / "one.toml", tmp_path / "eight.toml"
    one.write_text(STUDY.format(values="[0.05]"))
    eight.write_text(STUDY.format(values=ALL))
    return one, eight


def env() -> dict:
    e = dict(os.environ)
    e["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)  # this tree's workbench
    return e


def run(study: Path, out: Path, *extra: str, fsize: int | None = None):
    def limit():  # in the child only: the file size limit, SIGXFSZ ignored (EFBIG instead)
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, fsize))
    return subprocess.run([sys.executable, "-m", "workbench.cli", "run", str(study), "--out",
                           str(out), "--workers", "1", "--quiet", *extra], cwd=ROOT, env=env(),
                          capture_output=True, text=True, timeout=300, check=False,
                          preexec_fn=limit if fsize else None)


def count_rows(out: Path) -> list[tuple[str, str]]:
    """(design, status) of every stored row, read with sqlite3 directly (read-only)."""
    db = sqlite3.connect(f"file:{out / 'results.sqlite'}?mode=ro", uri=True)
    try:
        assert db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        return sorted(db.execute("SELECT design, status FROM results").fetchall())
    finally:
        db.close()


def one_line_error(r) -> str:
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr[-2000:]
    return lines[0]


def test_file_size_limit_mid_run_one_line_committed_rows_kept_and_resumed(tmp_path):
    one, eight = studies(tmp_path)
    out = tmp_path / "out"
    r = run(one, out, "--no-report")
    assert r.returncode == 0, r.stderr
    assert count_rows(out) == [("r=0.05", "ok")]
    r = run(eight, out, "--no-report", fsize=100_000)
    err = one_line_error(r)
    assert err.startswith(f"error: {out}: --out: ") and "File too large" in err, err
    assert "the 1 results committed before are kept" in err, err
    # the job that could not write its trace is not stored as a failed result of its design
    assert count_rows(out) == [("r=0.05", "ok")]
    r = run(eight, out, "--no-report")
    assert r.returncode == 0, r.stderr
    assert "ran 7 (7 ok, 0 failed), 1 already stored" in r.stderr, r.stderr
    assert [s for _, s in count_rows(out)] == ["ok"] * 8


FULL = """set -u
mount -t tmpfs -o size=8m tmpfs {mnt}
{run} {one} --out {out} --no-report; echo "rc=$?"
{fill} 65536
{run} {eight} --out {out} --no-report; echo "rc=$?"
{rows}
rm {mnt}/filler
{run} {eight} --out {out} --no-report; echo "rc=$?"
{rows}
{fill} 204800
{run} {eight} --out {out}; echo "rc=$?"
{rows}
rm {mnt}/filler
{run} {eight} --out {out}; echo "rc=$?"
head -c 17 {out}/report.md | grep -q "# Study disk_full" && echo "report written"
"""

FILL = """import os, sys
path, leave = sys.argv[1], int(sys.argv[2])
st = os.statvfs(os.path.dirname(path))
free = st.f_bavail * st.f_frsize
with open(path, "wb") as f:
    try:
        f.write(b"\\0" * max(free - leave, 0))
        if not leave:
            while True:
                f.write(b"\\0" * 4096)
                f.flush()
    except OSError:
        pass
"""

ROWS = """import sqlite3, sys
db = sqlite3.connect("file:" + sys.argv[1] + "?mode=ro", uri=True)
print("rows", db.execute("PRAGMA integrity_check").fetchone()[0],
      sorted(db.execute("SELECT status FROM results").fetchall()).count(("ok",)),
      db.execute("SELECT count(*) FROM results").fetchone()[0])
"""


def test_real_full_file_system_one_line_committed_rows_kept_and_resumed(private_tmpfs):
    """A tmpfs of 8 MB in a private mount namespace (root only)."""
    tmp_path = private_tmpfs
    one, eight = studies(tmp_path)
    (tmp_path / "fill.py").write_text(FILL)
    (tmp_path / "rows.py").write_text(ROWS)
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    out = mnt / "out"
    py = sys.executable
    script = FULL.format(mnt=mnt, out=out, one=one, eight=eight,
                         run=f"{py} -m workbench.cli run --workers 1 --quiet",
                         fill=f"{py} {tmp_path / 'fill.py'} {mnt / 'filler'}",
                         rows=f"{py} {tmp_path / 'rows.py'} {out / 'results.sqlite'}")
    r = subprocess.run(["unshare", "-m", "sh", "-c", script], cwd=ROOT, env=env(),
                       capture_output=True, text=True, timeout=600, check=False)
    rc = [ln for ln in r.stdout.splitlines() if ln.startswith("rc=")]
    rows = [ln for ln in r.stdout.splitlines() if ln.startswith("rows")]
    assert rc == ["rc=0", "rc=2", "rc=0", "rc=2", "rc=0"], r.stdout + r.stderr[-3000:]
    # committed rows intact, and nothing lost or repeated on resuming
    assert rows == ["rows ok 1 1", "rows ok 8 8", "rows ok 8 8"], r.stdout
    assert "ran 7 (7 ok, 0 failed), 1 already stored" in r.stderr, r.stderr[-3000:]
    assert "Traceback" not in r.stderr, r.stderr[-3000:]
    err = [ln for ln in r.stderr.splitlines() if ln.startswith("error")]
    assert len(err) == 2, r.stderr[-3000:]
    # the disk full mid-run: one line naming it and what is kept
    assert err[0].startswith(f"error: {out}: --out: "), err
    assert "No space left on device" in err[0] or "disk is full" in err[0], err
    assert "the 1 results committed before are kept" in err[0], err
    # every result stored, 200 kB free, less than the report: one line, the rows stay
    assert err[1].startswith(f"error: {out}: --out: ") and "report" in err[1], err
    assert "No space left on device" in err[1] or "disk is full" in err[1], err
    assert "report written" in r.stdout, r.stdout  # and once space is back, the report
