"""The verdict at the top of a report names the right winners on studies whose answers are
known by construction (rows with chosen metrics), and a real report carries it with a table of
contents and no empty section."""

from __future__ import annotations

import re

from workbench.report.analysis import C_STEP_METRIC
from workbench.report.verdict import design_axes, pareto_set, varying_axes, verdict
from workbench.study import LocalExecutor, parse_study, run_study
from workbench.study.result import OK
from workbench.study.store import Row


def row(design, scenario, stage="nominal", pushes=(), **metrics):
    return Row(design_hash=design, stage=stage, scenario_hash=scenario, design=design,
               scenario=scenario, params={"model.mass": 60.0},
               scenario_params={"name": scenario, "pushes": list(pushes)}, status=OK,
               metrics=metrics, error=None, artifacts={}, wall_s=1.0, started_at=0.0,
               finished_at=1.0, host="h", version="v")


def by_question(rows):
    return {a.question: a for a in verdict(rows)}


def test_tracking_winner_holds_in_every_scenario():
    rows = [row("A", "nominal", cp_err_rms_mm=4.0, zmp_rate_rms=0.5),
            row("B", "nominal", cp_err_rms_mm=3.0, zmp_rate_rms=0.9),
            row("C", "nominal", cp_err_rms_mm=5.0, zmp_rate_rms=0.7),
            row("A", "push", cp_err_rms_mm=4.5, zmp_rate_rms=0.6),
            row("B", "push", cp_err_rms_mm=3.5, zmp_rate_rms=1.0),
            row("C", "push", cp_err_rms_mm=5.5, zmp_rate_rms=0.8)]
    v = by_question(rows)
    cp = v["Best CP tracking (nominal)"]
    assert cp.winner == "B"
    assert "nominal: B 3 mm against A 4 mm" in cp.numbers
    assert "by 1 mm (25% of the runner-up)" in cp.why and "B wins in every scenario" in cp.why
    assert "the whole ranking holds" in cp.why
    z = v["Smoothest ZMP (nominal)"]
    assert z.winner == "A" and "against C 0.7" in z.numbers
    # the trade-off: B tracks best, A is smoothest, C is beaten on both by A -> not Pareto
    p = v["Pareto set"]
    assert p.winner == "A, B"
    assert "cp_err_rms_mm, zmp_rate_rms" in p.why
    assert "B is best in cp_err_rms_mm" in p.why and "A is best in zmp_rate_rms" in p.why


def test_ranking_flips_between_scenarios():
    rows = [row("front3", "nominal", cp_err_rms_mm=2.0),
            row("even100", "nominal", cp_err_rms_mm=3.0),
            row("front3", "push", cp_err_rms_mm=4.0),
            row("even100", "push", cp_err_rms_mm=3.5)]
    cp = by_question(rows)["Best CP tracking (nominal)"]
    assert cp.winner == "front3, even100"
    assert "flips" in cp.why
    assert "nominal: front3 < even100" in cp.why and "push: even100 < front3" in cp.why


def test_lost_walks_never_win():
    rows = [row("A", "nominal", cp_err_rms_mm=1.0, diverged=True),
            row("B", "nominal", cp_err_rms_mm=9.0), row("C", "nominal", cp_err_rms_mm=10.0)]
    assert by_question(rows)["Best CP tracking (nominal)"].winner == "B"


def test_push_boundary_and_c_step():
    rows = []
    for d, survive in (("A", 0.2), ("B", 0.1)):
        for dv in (0.05, 0.1, 0.2, 0.3):
            rows.append(row(d, f"dv{dv}", pushes=[{"t": 1.0, "dv": [0.0, dv]}],
                            cp_err_rms_mm=1.0, diverged=dv > survive))
    rows += [row("A", "nominal", stage="codegen", **{C_STEP_METRIC: 12.0}),
             row("B", "nominal", stage="codegen", **{C_STEP_METRIC: 8.0})]
    v = by_question(rows)
    pb = v["Largest push boundary (nominal)"]
    assert pb.winner == "A" and pb.numbers == "0.2 m/s against B 0.1 m/s"
    c = v["Fastest C step (codegen)"]
    assert c.winner == "B" and "B 8 us against A 12 us" in c.numbers
    axes = design_axes(rows)
    assert axes["A"]["push_boundary"] == 0.2 and axes["B"][C_STEP_METRIC] == 8.0
    # the CP error is the same for both: not an axis of the trade-off
    assert varying_axes(axes) == ["push_boundary", C_STEP_METRIC]
    assert pareto_set(axes, varying_axes(axes)) == ["A", "B"]


def test_no_question_for_one_design():
    assert verdict([row("A", "nominal", cp_err_rms_mm=1.0)]) == []


STUDY = """
[study]
name = "verdict_test"
[base]
walk.n_steps = 1
walk.t_final = 0.5
[[designs]]
name = "A"
mpc.schedule = "uniform_40ms_x40"
[[designs]]
name = "C"
mpc.schedule = "table1"
[[scenarios]]
name = "nominal"
[[scenarios]]
name = "push"
pushes = [{ t = 0.9, dv = [0.0, 0.1] }]
"""


def test_report_starts_with_the_verdict_and_a_toc(tmp_path):
    from workbench.report import write_report
    from workbench.study.store import Store

    out = tmp_path / "out"
    run_study(parse_study(STUDY, "verdict_test.toml"), out, LocalExecutor(2), progress=False)
    write_report(out)
    md = (out / "report.md").read_text()
    html = (out / "report.html").read_text()
    heads = re.findall(r"^## (.+)$", md, flags=re.M)
    assert heads[0] == "Verdict"
    # the table of contents lists every level-2 heading, and comes before the first section
    toc = re.findall(r"^- \[(.+?)\]\(#([\w-]+)\)$", md, flags=re.M)
    assert [t for t, _ in toc] == heads
    assert ("Pareto figures", "pareto-figures") in toc
    assert "<h2 id='pareto-figures'>" in html and "href='#pareto-figures'" in html
    # the winner named is the design with the smaller stored CP error in each scenario
    with Store(out, create=False) as store:
        rows = store.rows()
    best = {}
    for r in rows:
        if r.scenario not in best or r.metrics["cp_err_rms_mm"] < best[r.scenario][1]:
            best[r.scenario] = (r.design, r.metrics["cp_err_rms_mm"])
    line = next(ln for ln in md.splitlines() if ln.startswith("Best CP tracking (nominal):"))
    for scen, (d, _) in best.items():
        assert f"{scen}: {d} " in line
    # no empty section: every heading has something before the next heading
    blocks = re.split(r"^#{2,3} .+$", md, flags=re.M)[1:]
    assert all(b.strip() for b in blocks)


def test_wide_tables_scroll_in_their_own_box():
    from workbench.report.document import Document, to_html

    doc = Document("t")
    doc.table([f"c{i}" for i in range(30)], [list(range(30))])
    html = to_html(doc)
    assert "<div class='scroll'><table>" in html and "</table></div>" in html
    assert re.search(r"div\.scroll \{ overflow-x: auto;", html)
