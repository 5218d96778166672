"""docs/results.md documents every column a real study writes, and its example parses."""

import csv
import io
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOC = (ROOT / "docs" / "results.md").read_text()
REQUIRED = ["design", "scenario", "status", "cp_err_rms_mm", "cp_err_max_mm",
            "zmp_violation_max_mm", "n_vars", "qp_solve_median_us", "infeasible_count"]


def documented() -> set[str]:
    names = set()
    for cell in re.findall(r"^\| ([^|]+) \|", DOC, flags=re.M):
        names |= set(re.findall(r"`([a-z_0-9<>.]+)`", cell))
    return names


def test_annotated_example_parses_with_the_required_columns():
    block = re.search(r"```csv\n(.*?)```", DOC, flags=re.S).group(1)
    rows = list(csv.DictReader(io.StringIO(block)))
    assert len(rows) == 2
    assert set(REQUIRED) <= set(rows[0])
    assert all(r["status"] == "ok" and float(r["cp_err_rms_mm"]) > 0 for r in rows)


def test_every_column_of_a_real_study_is_documented(tmp_path):
    study = tmp_path / "s.toml"
    study.write_text("""
[study]
name = "doc_columns"
stages = ["nominal"]
[base]
walk.n_steps = 1
walk.t_final = 0.3
[[designs]]
name = "C"
mpc.schedule = "table1"
[[designs]]
name = "B"
mpc.schedule = "uniform_80ms_x20"
[[scenarios]]
name = "nominal"
""")
    out = tmp_path / "out"
    subprocess.run([sys.executable, "-m", "workbench.cli", "run", str(study), "--out", str(out),
                    "--workers", "1"], check=True, capture_output=True, cwd=ROOT)
    with open(out / "results.csv") as f:
        header = next(csv.reader(f))
    assert set(REQUIRED) <= set(header)
    doc = documented() | {"mpc.schedule"}  # a varying design parameter (dotted key)
    missing = [c for c in header if c not in doc]
    assert not missing, f"columns not documented in docs/results.md: {missing}"
