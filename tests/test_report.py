"""The report generated from a stored study holds its tables, failures and figures."""

import csv
import subprocess

from conftest import WORKBENCH

from workbench.study import LocalExecutor, parse_study, run_study

STUDY = """
[study]
name = "report_test"
[base]
walk.n_steps = 1
walk.t_final = 0.5
[[designs]]
name = "A"
mpc.schedule = "uniform_40ms_x40"
[[designs]]
name = "C"
mpc.schedule = "table1"
[[designs]]
name = "broken"
mpc.solver_options = { bogus_option = 1 }
[[scenarios]]
name = "nominal"
[[scenarios]]
name = "push"
pushes = [{ t = 0.9, dv = [0.0, 0.1] }]
"""

REQUIRED = ["design", "scenario", "status", "cp_err_rms_mm", "cp_err_max_mm",
            "zmp_violation_max_mm", "n_vars", "qp_solve_median_us", "infeasible_count"]


def test_report_from_a_stored_study(tmp_path):
    out = tmp_path / "out"
    run_study(parse_study(STUDY, "report_test.toml"), out, LocalExecutor(2), progress=False)
    # the report is written by the command from the store alone
    res = subprocess.run([*WORKBENCH, "report", str(out)], capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr
    md = (out / "report.md").read_text()
    html = (out / "report.html").read_text()

    assert "| rank | design | status | flags | CP error rms [mm]" in md  # units in the headers
    assert "CP error rms [mm] = `cp_err_rms_mm`" in md        # the metric's name below
    assert "stage nominal, scenario push" in md
    assert "| A | uniform_40ms_x40 | 40x40 |" in md          # schedule tables side by side
    assert "| C | table1 | 10x1, 40x2, 80x4, 160x1, 320x1 |" in md
    assert "Unknown option: bogus_option" in md                # failures with their reason
    assert 'name = "report_test"' in md                        # the study spec
    assert "cpu" in md and "project version" in md            # the machine
    # the study's wall time, from the stored job times (here: one run, both workers busy)
    from workbench.study import Store

    with Store(out) as store:
        stored = store.rows()
    wall = max(r.finished_at for r in stored) - min(r.started_at for r in stored)
    assert f"Wall time {wall:.1f} s from the first job's start" in md
    for fig in ("pareto_nvars.png", "pareto_smoothness.png", "cpzmp_nominal_A_nominal.png",
                "cpzmp_nominal_C_push.png", "cp_error_nominal.png"):
        assert f"figures/{fig}" in md
        assert (out / "figures" / fig).read_bytes()[:4] == b"\x89PNG"
    # 2 pareto + 2 designs x 2 scenarios + the CP error over time (its pushed scenario)
    assert html.count("data:image/png;base64,") == 7
    assert "<img" in html and "src='figures/" not in html      # self-contained

    with open(out / "results.csv") as f:
        rows = list(csv.DictReader(f))
    assert set(REQUIRED) <= set(rows[0])
    assert len(rows) == 6
    by = {(r["design"], r["scenario"]): r for r in rows}
    assert by[("broken", "push")]["status"] == "failed"
    assert float(by[("C", "nominal")]["cp_err_rms_mm"]) > 0
    assert by[("C", "nominal")]["n_vars"] == "18"


def test_push_boundary_per_direction_from_a_real_study(tmp_path):
    """Lateral and forward pushes give one boundary each, and the report draws them."""
    from workbench.report.analysis import push_boundaries
    from workbench.study import Store

    pushes = "".join(f'[[scenarios]]\nname = "{n}"\npushes = [{{ t = 1.2, dv = {v} }}]\n'
                     for n, v in [("y1", "[0.0, 0.05]"), ("y2", "[0.0, 0.6]"),
                                  ("x1", "[0.05, 0.0]"), ("x2", "[0.6, 0.0]")])
    text = ('[study]\nname = "pb"\n[base]\nwalk.n_steps = 1\nwalk.t_final = 0.5\n'
            '[[designs]]\nname = "C"\nmpc.schedule = "table1"\n' + pushes)
    out = tmp_path / "out"
    run_study(parse_study(text, "pb.toml"), out, LocalExecutor(1), progress=False)
    with Store(out) as store:
        b = push_boundaries(store.rows())
    assert set(b) == {"nominal +x", "nominal +y"}
    for key in b:
        boundary, first_fail = b[key]["C"]
        assert boundary == 0.05 and first_fail[0] == 0.6
    subprocess.run(WORKBENCH + ["report", str(out)], check=True, capture_output=True)
    assert (out / "figures" / "push_boundary.png").exists()
    assert "Push boundary (nominal +x)" in (out / "report.md").read_text()
