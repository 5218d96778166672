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


def test_one_design_is_judged_by_what_happened_to_it():
    """Nothing to compare: the verdict says survived or fell, when and why."""
    (a,) = verdict([row("A", "nominal", cp_err_rms_mm=1.0, diverged=False, sim_time_s=3.0)])
    assert a.question == "Outcome (A, nominal, nominal)" and a.winner == "survived"
    assert "no divergence, no fall over 3.00 s" in a.short


def dart_row(design, scenario, fell, t=None, reason="", **metrics):
    r = row(design, scenario, stage="dart", cp_err_rms_mm=12.0, fell=fell, fall_time_s=t,
            fall_reason=reason, steps_completed=1, n_steps=1, ended_standing=not fell,
            sim_time_s=t if fell else 3.0, **metrics)
    return r


def test_single_run_says_survived_or_fell_when_and_why(tmp_path):
    from workbench.report.build import _verdict
    from workbench.report.document import Document, to_markdown

    fell = dart_row("D", "push", True, 1.43, "torso_tilt")
    (a,) = verdict([fell])
    assert a.winner == "fell at 1.43 s"
    assert a.short == ("Outcome (D, dart, push): fell at 1.43 s: torso_tilt: the torso or the "
                       "base tilted past the fall limit")
    # the report's verdict starts with that line
    doc = Document("t")
    _verdict([fell], doc)
    md = to_markdown(doc, tmp_path).splitlines()
    first = md[md.index("## Verdict") + 2]
    assert first == "- " + a.short
    assert "No question to answer" not in "\n".join(md)
    (b,) = verdict([dart_row("D", "push", False)])
    assert b.winner == "survived" and "ends standing" in b.short
    # a reason the monitor may add later is shown as stored
    (c,) = verdict([dart_row("D", "push", True, 2.0, "new_reason")])
    assert c.short.endswith("fell at 2.00 s: new_reason")
    # one design in many scenarios: how many survived, the first that did not
    rows = [dart_row("D", f"s{k}", k >= 4, 1.0 + k / 10, "lost_contact") for k in range(6)]
    (m,) = verdict(rows)
    assert m.question == "Outcome (D, dart)" and m.winner == "4 of 6 survived"
    assert m.short == ("Outcome (D, dart): survived 4 of 6; s4: fell at 1.40 s (lost_contact: "
                       "the support feet carried too little of the weight for too long) and 1 "
                       "more")


def test_differences_within_the_resolution_are_ties():
    """The measured case: 0.0017 mm between two CP errors of 3 mm is a tie, said so; the
    resolution is 0.01 mm or 0.1 % (whichever is larger), timings 0.1 us or 5 %."""
    from workbench.report import analysis as an

    rows = [row("loc", "nominal", cp_err_rms_mm=3.0207, zmp_rate_rms=0.7270),
            row("fixed", "nominal", cp_err_rms_mm=3.0224, zmp_rate_rms=0.7277),
            row("D", "nominal", cp_err_rms_mm=13.8, zmp_rate_rms=1.62)]
    v = by_question(rows)
    cp = v["Best CP tracking (nominal)"]
    assert cp.winner == "loc, fixed"
    assert "loc 3.02 mm ties with fixed 3.02 mm (within 0.01 mm or 0.1 %)" in cp.numbers
    assert "a tie" in cp.why and "the next, D, is 10.8 mm behind" in cp.why
    assert cp.short.startswith("Best CP tracking (nominal): a tie between loc and fixed "
                               "(0.0017 mm apart, within 0.01 mm or 0.1 %)")
    assert "a tie between loc and fixed" in v["Smoothest ZMP (nominal)"].short
    # the rule, against a hand computation: |a - b| <= max(abs, rel * max(|a|, |b|))
    for metric, a, b, tie in [("cp_err_rms_mm", 3.0207, 3.0224, True),
                              ("cp_err_rms_mm", 3.0, 3.011, False),
                              ("cp_err_rms_mm", 200.0, 200.19, True),   # 0.1 % of 200 mm
                              ("cp_err_rms_mm", 200.0, 200.21, False),
                              ("c_step_median_us", 12.0, 12.55, True),  # 4.4 % < 5 %
                              ("c_step_median_us", 1.46, 1.59, False),  # 8 %
                              ("n_vars_per_axis", 9, 9, True), ("n_vars_per_axis", 9, 8, False)]:
        assert an.same(metric, a, b) == tie, (metric, a, b)
    # a clear winner is still one
    rows[1] = row("fixed", "nominal", cp_err_rms_mm=3.5, zmp_rate_rms=0.9)
    cp = by_question(rows)["Best CP tracking (nominal)"]
    assert cp.winner == "loc" and cp.short.startswith("Best CP tracking (nominal): loc (CP "
                                                      "error rms 3.02 mm against fixed 3.5 mm)")


def ladder(design, survive, sizes=(0.05, 0.1, 0.2, 0.3), t=1.0, **extra):
    return [row(design, f"dv{dv}_{t}", pushes=[{"t": t, "dv": [0.0, dv]}], cp_err_rms_mm=1.0,
                diverged=dv > survive + 1e-12, sim_time_s=2.0 if dv > survive else 3.0,
                **extra) for dv in sizes]


def test_ladder_ends_are_at_least_the_top_and_below_the_bottom(tmp_path):
    from workbench.report import analysis as an
    from workbench.report.build import _push_boundary
    from workbench.report.document import Document, to_markdown

    rows = ladder("A", 0.3) + ladder("B", 0.0) + ladder("C", 0.1)
    e = {x.design: x for x in an.boundary_entries(rows)}
    assert e["A"].at_top and e["A"].text == ">= 0.3"
    assert e["B"].at_bottom and e["B"].text == "< 0.05" and e["B"].boundary == 0.0
    assert not e["C"].at_top and not e["C"].at_bottom and e["C"].text == "0.1"
    pb = by_question(rows)["Largest push boundary (nominal)"]
    assert pb.winner == "A" and pb.numbers == ">= 0.3 m/s against C 0.1 m/s"
    assert "or more (the top of the ladder)" in pb.why
    # in the table
    doc = Document("t")
    _push_boundary(rows, tmp_path, doc)
    md = to_markdown(doc, tmp_path)
    # (design, boundary, capture limit, fraction of it, first failure, reason)
    cells = {c[0]: c for c in ([x.strip() for x in line.strip().strip("|").split("|")]
                               for line in md.splitlines() if line.startswith("| "))}
    assert cells["A"][1] == ">= 0.3" and cells["A"][3].startswith(">= ")
    assert cells["A"][4] == "none (every push tried survived)"
    assert cells["B"][1] == "< 0.05" and cells["B"][3].startswith("< ")
    assert cells["B"][4] == "0.05" and cells["B"][5].startswith(
        "diverged at 2.00 s: the CP left its reference")
    assert cells["C"][1] == "0.1" and cells["C"][4] == "0.2"
    # two designs at the top tie: the ladder does not separate them
    rows = ladder("A", 0.3) + ladder("E", 0.3) + ladder("C", 0.1)
    pb = by_question(rows)["Largest push boundary (nominal)"]
    assert pb.winner == "A, E"
    assert pb.short == ("Largest push boundary (nominal): a tie between A and E at >= 0.3 m/s "
                        "(the top of the ladder), ahead of C 0.1 m/s")


def test_ladder_ends_in_the_figures(tmp_path, monkeypatch):
    import matplotlib.axes

    from workbench.report import analysis as an
    from workbench.report.figures import boundary_time_figure, push_boundary_figure

    texts: list[str] = []
    orig_text, orig_annotate = matplotlib.axes.Axes.text, matplotlib.axes.Axes.annotate

    def text(self, x, y, s, *a, **kw):
        texts.append(s)
        return orig_text(self, x, y, s, *a, **kw)

    def annotate(self, s, *a, **kw):
        texts.append(s)
        return orig_annotate(self, s, *a, **kw)

    monkeypatch.setattr(matplotlib.axes.Axes, "text", text)
    monkeypatch.setattr(matplotlib.axes.Axes, "annotate", annotate)
    rows = ladder("A", 0.3) + ladder("B", 0.0) + ladder("C", 0.1)
    rows += ladder("A", 0.3, t=1.5) + ladder("B", 0.0, t=1.5) + ladder("C", 0.1, t=1.5)
    entries = {}
    for e in an.boundary_entries(rows):
        entries.setdefault(e.key, []).append(e)
    assert len(entries) == 2
    push_boundary_figure(entries, tmp_path / "pb.png")
    assert texts.count(">=") == 2 and texts.count("< 0.05") == 2  # A and B at both times
    texts.clear()
    data = an.boundary_over_time(rows)["nominal"]
    boundary_time_figure(data, an.design_styles(rows), "t", tmp_path / "bt.png")
    assert texts.count(">=") == 2 and texts.count("< 0.05") == 2


def test_flags_in_every_table_and_no_win_for_a_flagged_run(tmp_path):
    """Diverged, fell, left the support (commanded ZMP > 1 mm outside the true support; an old
    row without zmp_saturated_s is judged on the violation alone)."""
    from workbench.report import analysis as an
    from workbench.report.build import _rank_tables, write_csv
    from workbench.report.document import Document, to_markdown

    rows = [row("off", "nominal", cp_err_rms_mm=1.0, zmp_violation_max_mm=151.0,
                zmp_saturated_s=0.2),
            row("old", "nominal", cp_err_rms_mm=1.5, zmp_violation_max_mm=60.0),  # old row
            row("edge", "nominal", cp_err_rms_mm=1.8, zmp_violation_max_mm=0.9),
            row("lost", "nominal", cp_err_rms_mm=0.5, diverged=True, sim_time_s=2.31),
            row("ok", "nominal", cp_err_rms_mm=2.0, zmp_violation_max_mm=0.0),
            row("ok2", "nominal", cp_err_rms_mm=3.0, zmp_violation_max_mm=0.0)]
    assert [an.flags(r) for r in rows] == [["left support"], ["left support"], [], ["diverged"],
                                           [], []]
    assert an.flag_text(rows[0]) == "left support (151 mm)"
    assert an.flag_text(rows[3]) == "diverged at 2.31 s"
    fell = row("fallen", "nominal", stage="dart", fell=True, fall_time_s=1.43,
               fall_reason="torso_tilt")
    assert an.flag_text(fell) == "fell at 1.43 s (torso_tilt)"
    assert an.outcome(rows[0]) == ("left the support", "the commanded ZMP left the true support "
                                   "by 151 mm (more than 1 mm), the applied ZMP was saturated "
                                   "for 0.2 s")
    # the unflagged run with the smallest error wins
    cp = by_question(rows)["Best CP tracking (nominal)"]
    assert cp.winner == "edge"
    # the ranked table: flagged runs last, each with its flags
    doc = Document("t")
    _rank_tables(rows, doc)
    md = to_markdown(doc, tmp_path)
    lines = [ln for ln in md.splitlines() if ln.startswith("| ") and "design" not in ln]
    assert [ln.split(" | ")[1] for ln in lines] == ["edge", "ok", "ok2", "lost", "off", "old"]
    assert "| lost | ok | diverged at 2.31 s |" in md and "| off | ok | left support (151 mm) |" \
        in md
    # ranks: a CP error within the resolution of the one before shares its rank
    from workbench.report.build import rank_numbers

    tie = [row("p", "s", cp_err_rms_mm=3.0207), row("q", "s", cp_err_rms_mm=3.0224),
           row("r", "s", cp_err_rms_mm=3.5), row("s", "s", cp_err_rms_mm=3.505),
           row("t", "s", cp_err_rms_mm=3.0, diverged=True)]
    assert rank_numbers(an.ranked(tie)) == [1, 1, 3, 3, "-"]
    # results.csv
    import csv

    write_csv(rows, tmp_path / "r.csv")
    got = {r["design"]: r["flags"] for r in csv.DictReader(open(tmp_path / "r.csv"))}
    assert got == {"off": "left_support", "old": "left_support", "edge": "", "lost": "diverged",
                   "ok": "", "ok2": ""}
    # a push survived only by leaving the support is no survival
    rows = ladder("A", 0.3, zmp_violation_max_mm=0.0)
    rows[2].metrics["zmp_violation_max_mm"] = 40.0  # 0.2 m/s: the ZMP off the feet
    (e,) = an.boundary_entries(rows)
    assert e.boundary == 0.1 and e.first_fail[0] == 0.2


def test_pareto_sets_and_figures_leave_flagged_runs_out():
    from workbench.report import analysis as an

    rows = [row("A", "nominal", cp_err_rms_mm=4.0, zmp_rate_rms=0.5),
            row("B", "nominal", cp_err_rms_mm=3.0, zmp_rate_rms=0.9),
            # would dominate both, but its ZMP left the feet / it diverged
            row("X", "nominal", cp_err_rms_mm=1.0, zmp_rate_rms=0.3, zmp_violation_max_mm=50.0),
            row("Y", "nominal", cp_err_rms_mm=200.0, zmp_rate_rms=0.1, diverged=True)]
    p = by_question(rows)["Pareto set"]
    assert p.winner == "A, B"
    axes = design_axes(rows)
    assert "X" not in axes or not axes["X"]
    (plot,) = an.pareto_plots(rows)
    assert sorted(d for _, _, d in plot.series["nominal/nominal"]) == ["A", "B"]
    # designs equal within resolution on every axis are one trade-off, named together
    rows.append(row("A2", "nominal", cp_err_rms_mm=4.001, zmp_rate_rms=0.5002))
    p = by_question(rows)["Pareto set"]
    assert p.winner == "A, B, A2" and "A (= A2: equal within resolution)" in p.numbers


def test_first_lines_are_one_recommendation_per_question(tmp_path):
    from workbench.report.build import _verdict
    from workbench.report.document import Document

    rows = [row("A", "nominal", cp_err_rms_mm=4.0, zmp_rate_rms=0.5),
            row("B", "nominal", cp_err_rms_mm=3.0, zmp_rate_rms=0.9)]
    rows += ladder("A", 0.2) + ladder("B", 0.1)
    doc = Document("t")
    _verdict(rows, doc)
    assert doc.blocks[0] == ("h", 2, "Verdict")
    kind, lines = doc.blocks[1]
    questions = [a.question for a in verdict(rows)]
    assert questions == ["Best CP tracking (nominal)", "Smoothest ZMP (nominal)",
                         "Largest push boundary (nominal)", "Pareto set"]
    assert kind == "bullets" and len(lines) == len(questions)
    assert [ln.split(":")[0] for ln in lines] == questions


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


def test_a_flagged_run_wins_no_schedule_search(tmp_path):
    from workbench.report.build import _search
    from workbench.report.document import Document, to_markdown

    def srow(design, schedule, **metrics):
        r = row(design, "nominal", **metrics)
        r.params.update({"mpc.schedule": schedule})
        return r

    rows = [srow("X", "table1", cp_err_rms_mm=1.0, n_vars_per_axis=9, zmp_violation_max_mm=30.0),
            srow("A", "table1", cp_err_rms_mm=3.2, n_vars_per_axis=9, zmp_violation_max_mm=0.0),
            srow("B", "uniform_40ms_x40", cp_err_rms_mm=4.0, n_vars_per_axis=40)]
    doc = Document("t")
    _search(rows, {"minimise": "cp_err_rms_mm", "scenario": "nominal", "push_boundary": False,
                   "references": ["table1"]}, doc)
    md = to_markdown(doc, tmp_path)
    assert "| 9 | 1 | A | 3.20 |" in md  # one clean candidate at 9 variables: A, not X
    assert "| 40 | 1 | B | 4.00 |" in md
    # the reference table1 is X's schedule too (the first design with it): shown, flagged
    assert "table1 = X" in md and "left support (30 mm) |" in md


def test_survival_is_what_the_plant_allowed():
    """On the CP model that projects the commanded ZMP onto the support (rows with
    zmp_saturated_s) a run whose commanded ZMP left the feet and that did not diverge is a
    recovery, flagged; on the older plant that applied it as it was (no zmp_saturated_s) it is
    none; in DART only the fall counts."""
    from workbench.report import analysis as an

    push = [{"t": 2.3, "dv": [0.0, 0.3]}]
    projected = row("p", "s", pushes=push, zmp_violation_max_mm=40.0, zmp_saturated_s=0.12)
    old = row("o", "s", pushes=push, zmp_violation_max_mm=40.0)
    diverged = row("d", "s", pushes=push, zmp_violation_max_mm=40.0, zmp_saturated_s=0.3,
                   diverged=True)
    dart_ok = row("r", "s", stage="dart", pushes=push, zmp_violation_max_mm=5.0, fell=False)
    dart_fell = row("f", "s", stage="dart", pushes=push, fell=True, fall_time_s=2.9)
    assert [an.survived(r) for r in (projected, old, diverged, dart_ok, dart_fell)] == \
        [True, False, False, True, False]
    # the recovery on the projecting plant keeps its flag: no ranking win, no Pareto point
    assert an.flags(projected) == ["left support"] and not an.clean(projected)
