"""The step-adaptation parts of a report: push boundaries against the push time per adapt mode
(with the top of the ladder marked), top views of the footprints planned against executed for
the largest push each design survives, and verdicts that stay short with many scenarios. The
answers are known by construction (rows with chosen outcomes), or checked against the stored
traces and the designs' walks of a tiny study run here."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.config import Design
from workbench.report import analysis as an
from workbench.report import stepping
from workbench.report.document import Document
from workbench.report.verdict import FEW_SCENARIOS, verdict
from workbench.study import LocalExecutor, parse_study, run_study
from workbench.study.result import OK
from workbench.study.store import Row, Store
from workbench.study.traces import TRACE_ARTIFACT, load_trace


def row(design, scenario, pushes=(), adapt="none", **metrics):
    return Row(design_hash=design, stage="nominal", scenario_hash=scenario, design=design,
               scenario=scenario, params={"model.mass": 60.0, "mpc.adapt": adapt,
                                          "mpc.schedule": design[0]},
               scenario_params={"name": scenario, "pushes": list(pushes)}, status=OK,
               metrics=metrics, error=None, artifacts={}, wall_s=1.0, started_at=0.0,
               finished_at=1.0, host="h", version="v")


SIZES = (0.1, 0.2, 0.4)
#: design -> adapt mode, and its boundary per (direction, push time): the largest size survived
SURVIVES = {
    "C-fixed": ("none", {("+y", 2.0): 0.1, ("+y", 2.3): 0.2, ("+x", 2.0): 0.2, ("+x", 2.3): 0.0}),
    "C-loc": ("location", {("+y", 2.0): 0.4, ("+y", 2.3): 0.2, ("+x", 2.0): 0.4,
                           ("+x", 2.3): 0.1}),
    "D-loc": ("location", {("+y", 2.0): 0.2, ("+y", 2.3): 0.4, ("+x", 2.0): 0.1,
                           ("+x", 2.3): 0.2}),
}


def ladder_rows(times=(2.0, 2.3)):
    rows = []
    for d, (adapt, bounds) in SURVIVES.items():
        rows.append(row(d, "nominal", adapt=adapt, cp_err_rms_mm=3.0))
        for (direction, t), top in bounds.items():
            if t not in times:
                continue
            for dv in SIZES:
                v = [dv, 0.0] if direction == "+x" else [0.0, dv]
                rows.append(row(d, f"{direction}_{t}_{dv}", [{"t": t, "dv": v}], adapt=adapt,
                                cp_err_rms_mm=5.0, diverged=dv > top + 1e-12))
    return rows


def test_boundaries_over_push_time_with_the_top_of_the_ladder():
    rows = ladder_rows()
    entries = an.boundary_entries(rows)
    got = {(e.design, e.direction, e.t): e for e in entries}
    assert len(got) == len(entries) == 3 * 4
    for d, (_, bounds) in SURVIVES.items():
        for (direction, t), top in bounds.items():
            e = got[(d, direction, t)]
            assert e.boundary == pytest.approx(top)
            # at the top of the ladder: every push of the group survived, none failed
            assert e.at_top == (top == max(SIZES))
            assert (e.first_fail is None) == e.at_top
            if top > 0:  # the row of the largest push survived is that push
                assert e.largest.scenario == f"{direction}_{t}_{top}"
            else:
                assert e.largest is None and e.first_fail[0] == pytest.approx(SIZES[0])
    # the keyed view is the same numbers
    keyed = an.push_boundaries(rows)
    assert keyed["nominal +y at 2.3 s"]["D-loc"][0] == pytest.approx(0.4)
    assert {e.key for e in entries} == set(keyed)
    # the figure's data: per stage, per direction, per design, by push time
    over = an.boundary_over_time(rows)["nominal"]
    assert sorted(over) == ["+x", "+y"]
    assert [(e.t, e.boundary) for e in over["+x"]["C-loc"]] == [(2.0, 0.4), (2.3, 0.1)]
    # colour by mpc.adapt, line style by the other varying parameter (the schedule)
    styles = an.design_styles(rows)
    assert styles["C-fixed"][0] == "none" and styles["C-loc"][0] == styles["D-loc"][0]
    assert styles["C-loc"][1] == styles["C-fixed"][1] != styles["D-loc"][1]


def test_boundary_time_figure_only_with_several_push_times(tmp_path):
    doc = Document("t")
    pngs = stepping.boundary_time(ladder_rows(), tmp_path, doc)
    assert [p.name for p in pngs] == ["boundary_time_nominal.png"]
    assert pngs[0].stat().st_size > 10_000
    assert ("h", 2, "Push boundary against push time") in doc.blocks
    # one push time: no figure and no heading
    doc = Document("t")
    assert stepping.boundary_time(ladder_rows(times=(2.0,)), tmp_path, doc) == []
    assert doc.blocks == []
    assert an.boundary_over_time(ladder_rows(times=(2.0,))) == {}


def test_footprint_views_pick_the_largest_push_survived(tmp_path):
    views = an.footprint_views(ladder_rows(), "trace")
    assert views == {}  # no row carries a trace: nothing to draw
    rows = ladder_rows()
    for r in rows:
        r.artifacts["trace"] = "x.npz"
    views = an.footprint_views(rows, "trace")
    assert sorted(views) == [("nominal", "+x"), ("nominal", "+y")]
    e = [e for e in views[("nominal", "+y")] if e.design == "C-loc" and e.t == 2.0][0]
    assert e.largest.scenario == "+y_2.0_0.4" and e.at_top
    # a design that survived no push of a group keeps its cell, which says so
    lost = [e for e in views[("nominal", "+x")] if e.design == "C-fixed" and e.t == 2.3][0]
    assert lost.largest is None and lost.boundary == 0.0
    assert [e.design for e in views[("nominal", "+x")]] == ["C-fixed"] * 2 + ["C-loc"] * 2 \
        + ["D-loc"] * 2
    # traces that cannot be read: no figure, a line saying why
    doc = Document("t")
    assert stepping.footprint_views(rows, tmp_path, tmp_path, doc) == []
    notes = [b[1] for b in doc.blocks if b[0] == "p"]
    assert len(notes) == 3 and all("trace unreadable" in n for n in notes[1:])
    forward = next(n for n in notes if n.startswith("Push +x"))
    assert "C-fixed, push at 2.3 s: no push survived" in forward
    # a study without an adapting design has no footprint view
    fixed = [r for r in rows if r.design == "C-fixed"] + \
        [row("D-fixed", r.scenario, r.scenario_params["pushes"], **r.metrics)
         for r in rows if r.design == "C-fixed"]
    assert an.footprint_views(fixed, "trace") == {}


def test_verdict_with_many_scenarios_names_the_main_winner_and_counts():
    # nominal: A wins; 6 pushed scenarios: B wins 4, C 2; one more where only A keeps its walk
    rows = [row("A", "nominal", cp_err_rms_mm=1.0), row("B", "nominal", cp_err_rms_mm=2.0),
            row("C", "nominal", cp_err_rms_mm=3.0)]
    for k in range(6):
        push = [{"t": 1.0, "dv": [0.0, 0.1 * (k + 1)]}]
        best = "B" if k < 4 else "C"
        for d in "ABC":
            rows.append(row(d, f"p{k}", push, cp_err_rms_mm=4.0 if d == best else
                            6.0 + "ABC".index(d)))
    lone = [{"t": 1.0, "dv": [0.0, 0.9]}]
    rows += [row("A", "p9", lone, cp_err_rms_mm=9.0), row("B", "p9", lone, diverged=True,
                                                          cp_err_rms_mm=1.0)]
    assert len({r.scenario for r in rows}) > FEW_SCENARIOS
    cp = {a.question: a for a in verdict(rows)}["Best CP tracking (nominal)"]
    assert cp.winner == "A"
    assert cp.numbers.startswith("nominal: A 1 mm against B 2 mm; A wins 1 of the 7 scenarios "
                                 "compared (of 8:")
    assert "in the 6 pushed scenarios the winner is mostly B (4 of 6), then C (2)" in cp.numbers
    assert "by 1 mm (50% of the runner-up) in 'nominal'" in cp.why
    assert "the winner flips between scenarios: 3 of the 3 designs win at least one, and A is " \
           "beaten in 6" in cp.why
    # short: no scenario but the main one is named
    assert not any(f"p{k}" in cp.numbers + cp.why for k in range(10))


def test_verdict_with_many_scenarios_and_one_winner():
    rows = []
    for k in range(FEW_SCENARIOS + 2):
        rows += [row("A", f"s{k}", cp_err_rms_mm=1.0 + k), row("B", f"s{k}", cp_err_rms_mm=5.0 + k)]
    cp = verdict(rows)[0]
    n = FEW_SCENARIOS + 2
    assert cp.winner == "A" and f"A wins {n} of the {n} scenarios" in cp.numbers
    assert f"in the {n - 1} other scenarios the winner is mostly A ({n - 1} of {n - 1})" \
        in cp.numbers
    assert cp.why.endswith("A wins in every scenario.")


STUDY = """
[study]
name = "adapt_report"
stages = ["nominal"]
[base]
walk.n_steps = 3
walk.t_final = 0.5
mpc.terminal = "none"
mpc.schedule = "table1"
mpc.backend = "python"
# the exact hull: with the paper's double-support box, location "survived" 0.2 m/s at 1.2 s only
# by commanding the ZMP 78 mm off the feet, which the CP model's plant no longer applies
mpc.ds_polygon = "hull"
[[designs]]
name = "fixed"
mpc.adapt = "none"
[[designs]]
name = "loc"
mpc.adapt = "location"
[[scenarios]]
name = "nominal"
""" + "".join(f"""
[[scenarios]]
name = "{n}_{dv}"
pushes = [{{ t = {t}, dv = [0, {dv}] }}]
""" for n, t in (("a", 1.2), ("b", 1.4)) for dv in (0.05, 0.1, 0.2, 0.4))


@pytest.fixture(scope="module")
def tiny_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("adapt_report") / "out"
    run_study(parse_study(STUDY, "adapt_report.toml"), out, LocalExecutor(2), progress=False)
    with Store(out, create=False) as store:
        rows = store.rows()
    return out, rows


def test_footprint_panels_against_the_traces_and_the_walks(tiny_study):
    out, rows = tiny_study
    views = an.footprint_views(rows, TRACE_ARTIFACT)
    entries = views[("nominal", "+y")]
    assert [(e.design, e.t) for e in entries] == [("fixed", 1.2), ("fixed", 1.4), ("loc", 1.2),
                                                  ("loc", 1.4)]
    for e in entries:
        assert e.largest is not None and an.survived(e.largest)
        trace = load_trace(out / e.largest.artifacts[TRACE_ARTIFACT])
        q = stepping.footprint_panel(e, trace)
        design = Design.from_dict(e.largest.params)
        walk = design.make_walk()
        np.testing.assert_allclose(q["plan"], walk.centers(), atol=1e-12)
        if e.design == "fixed":  # no feet_* keys: executed as planned
            assert "feet_exec" not in trace
            np.testing.assert_array_equal(q["exec"], q["plan"])
        else:
            np.testing.assert_array_equal(q["exec"], trace["feet_exec"])
            moved = np.linalg.norm(q["exec"] - q["plan"], axis=1).max()
            assert moved * 1e3 == pytest.approx(e.largest.metrics["footstep_dev_max_mm"], rel=1e-9)
        # rectangles of the model's foot size around the centres
        size = q["corners_exec"].max(axis=1) - q["corners_exec"].min(axis=1)
        np.testing.assert_allclose(size, [[design.model.foot_length, design.model.foot_width]]
                                   * len(walk.footprints), atol=1e-12)
        # the push arrow: from the CP just before the push, as long as the CP's jump in the trace
        (start, jump) = q["push"]
        i = int(np.searchsorted(trace["t"], e.t - 1e-9)) - 1
        assert trace["t"][i] < e.t <= trace["t"][i + 1]
        np.testing.assert_array_equal(start, trace["xi"][i])
        dv = e.largest.scenario_params["pushes"][0]["dv"]
        np.testing.assert_allclose(jump, np.array(dv) / design.omega, atol=1e-15)
        np.testing.assert_allclose(trace["xi"][i + 1] - trace["xi"][i], jump, atol=2e-3)
    # each boundary, from the stored rows by hand: the largest push with every push up to it
    # neither diverged nor commanding the ZMP more than 1 mm off the true support (this CP
    # plant applies the commanded ZMP as it is: a walk that needs it off the feet did not
    # survive physically)
    for e in entries:
        tried = sorted((r.scenario_params["pushes"][0]["dv"][1], r) for r in rows
                       if r.design == e.design and r.scenario_params.get("pushes")
                       and r.scenario_params["pushes"][0]["t"] == e.t)
        expect = 0.0
        for dv, r in tried:
            if r.metrics["diverged"] or r.metrics["zmp_violation_max_mm"] > 1.0:
                break
            expect = dv
        assert e.boundary == pytest.approx(expect)


def test_report_of_the_tiny_study_has_both_figures_and_a_short_verdict(tiny_study, tmp_path):
    import shutil

    from workbench.report import write_report

    out = tmp_path / "copy"
    shutil.copytree(tiny_study[0], out)
    write_report(out)
    md = (out / "report.md").read_text()
    assert "## Push boundary against push time" in md
    assert "## Footprints, planned against executed" in md
    figs = {p.name for p in (out / "figures").iterdir()}
    assert {"boundary_time_nominal.png", "footprints_nominal_py.png",
            "cp_error_nominal.png"} <= figs
    assert "![CP error |xi - xi_ref| [mm] over time (nominal" in md
    line = next(ln for ln in md.splitlines() if ln.startswith("Best CP tracking (nominal):"))
    # 9 scenarios, 5 of them with both walks kept and on the feet (the 0.4 pushes diverge, the
    # 0.2 ones command the ZMP off the feet on this plant, or diverge)
    with Store(out, create=False) as store:
        stored = store.rows()
    kept = {r.scenario for r in stored if not r.metrics["diverged"]
            and r.metrics["zmp_violation_max_mm"] <= 1.0}
    both = [s for s in kept if sum(1 for r in stored if r.scenario == s and not
                                   r.metrics["diverged"]
                                   and r.metrics["zmp_violation_max_mm"] <= 1.0) == 2]
    assert f"of the {len(both)} scenarios compared (of 9:" in line
    assert "a_0.1" not in line  # the pushed scenarios are counted, not listed


# --- figures a reader can read -----------------------------------------------------------------
def synthetic_panel(title, shift=0.0):
    """A top-view panel of five footprints (the fields `stepping.footprint_panel` gives)."""
    centres = np.array([[0.0, 0.1], [0.0, -0.1], [0.2, 0.1], [0.4, -0.1], [0.4, 0.1]])
    exe = centres + np.array([[0, 0], [0, 0], [0.0, shift], [0, 0], [0, 0]])
    half = np.array([[0.1, 0.05], [-0.1, 0.05], [-0.1, -0.05], [0.1, -0.05]])
    t = np.linspace(0, 3, 300)
    xi = np.c_[t * 0.15, 0.08 * np.sin(3 * t)]
    return {"title": title, "plan": centres, "exec": exe, "corners_plan": centres[:, None] + half,
            "corners_exec": exe[:, None] + half,
            "sides": ["left", "right", "left", "right", "left"], "td_plan": np.arange(5.0),
            "td_exec": np.arange(5.0), "xi": xi, "p": xi * 0.9, "push": (xi[100], (0.0, 0.1)),
            "note": "push_0.3"}


def inside(inner, outer, tol=0.5) -> bool:
    return (inner.x0 >= outer.x0 - tol and inner.x1 <= outer.x1 + tol
            and inner.y0 >= outer.y0 - tol and inner.y1 <= outer.y1 + tol)


@pytest.mark.parametrize("grid", ["single", "grid"])
def test_footprints_figure_is_readable(tmp_path, grid):
    """The measured failure was one panel at 272 x 597 px, its title and half its legend cut
    off, no axis labels: now the whole title and the legend are inside the canvas (the
    renderer's extents), the legend inside an axes, the axes in metres."""
    import matplotlib.pyplot as plt
    from PIL import Image

    from workbench.report.figures import FOOTPRINT_MIN_WIDTH, footprints_canvas, footprints_figure

    title = ("footprints for the largest push survived, push +y (to the left) (nominal), a "
             "title as long as a design with a long name makes it")
    if grid == "single":
        panels = [[synthetic_panel("C[adapt=location_timing], push at 2.3 s: >= 0.9 m/s", 0.05)]]
    else:
        panels = [[synthetic_panel(f"D{i}, push at {t} s", 0.03 * i) for t in (2.0, 2.3, 2.75)]
                  for i in range(2)]
        panels[1][2] = {"title": "D1, push at 2.75 s", "note": "no push survived"}
    fig = footprints_canvas(panels, title)
    renderer = fig.canvas.get_renderer()
    canvas = fig.bbox
    sup = fig._suptitle
    assert sup.get_text().replace("\n", " ") == title  # the whole title, wrapped if need be
    assert inside(sup.get_window_extent(renderer), canvas)
    legends = [(ax, ax.get_legend()) for ax in fig.axes if ax.get_legend() is not None]
    assert len(legends) == 1
    ax, leg = legends[0]
    assert inside(leg.get_window_extent(renderer), ax.get_window_extent(renderer))
    assert len(leg.get_texts()) == 6
    drawn = [a for a in fig.axes if a.axison]
    assert len(drawn) == (1 if grid == "single" else 5)
    assert {a.get_xlabel() for a in drawn} <= {"x [m]", ""}
    assert {a.get_ylabel() for a in drawn} <= {"y [m]", ""}
    for a in drawn:  # every panel's title inside the canvas
        assert inside(a.title.get_window_extent(renderer), canvas)
    bottom = [a for a in drawn if a.get_xlabel() == "x [m]"]
    assert len(bottom) == (1 if grid == "single" else 3)   # the lowest panel of each column
    assert sum(a.get_ylabel() == "y [m]" for a in drawn) == (1 if grid == "single" else 2)
    assert fig.get_figwidth() >= FOOTPRINT_MIN_WIDTH
    plt.close(fig)
    png = footprints_figure(panels, title, tmp_path / "f.png")
    w, h = Image.open(png).size
    assert w >= 0.9 * FOOTPRINT_MIN_WIDTH * 80 and h >= 150


def test_cp_error_panels_show_each_design_at_its_boundary_and_its_first_failure():
    rows = ladder_rows()
    for r in rows:
        r.artifacts["trace"] = "x.npz"
    panels = an.cp_error_panels(rows, "trace")["nominal"]
    assert len(panels) == 4  # (+y, +x) x (2.0, 2.3 s)
    for q in panels:
        direction, t = q.title.split()[1], float(q.title.split()[3])
        for d, (_, bounds) in SURVIVES.items():
            top = bounds[(direction, t)]
            got = {(r.scenario, failed) for r, failed in q.runs if r.design == d}
            want = set()
            if top > 0:
                want.add((f"{direction}_{t}_{top}", False))
            bigger = [s for s in SIZES if s > top + 1e-12]
            if bigger:
                want.add((f"{direction}_{t}_{bigger[0]}", True))
            assert got == want, (q.title, d)
    # without ladders: the pushed scenarios, every design, a failure dashed
    rows = [row(d, s, [{"t": 1.0, "dv": [0.0, 0.3]}] if s == "push" else (),
                cp_err_rms_mm=1.0, diverged=(d == "B" and s == "push")) for d in "AB"
            for s in ("nominal", "push")]
    for r in rows:
        r.artifacts["trace"] = "x.npz"
    (q,) = an.cp_error_panels(rows, "trace")["nominal"]
    assert q.title == "scenario push" and [(r.design, f) for r, f in q.runs] == \
        [("A", False), ("B", True)]


def test_cp_error_figure_marks_pushes_and_ends(tmp_path, monkeypatch):
    import matplotlib.axes

    from workbench.report.figures import cp_error_figure

    spans, notes = [], []
    orig_span, orig_annotate = matplotlib.axes.Axes.axvspan, matplotlib.axes.Axes.annotate
    monkeypatch.setattr(matplotlib.axes.Axes, "axvspan",
                        lambda self, a, b, **kw: spans.append((a, b)) or orig_span(self, a, b,
                                                                                   **kw))
    monkeypatch.setattr(matplotlib.axes.Axes, "annotate",
                        lambda self, s, *a, **kw: notes.append(s) or orig_annotate(self, s, *a,
                                                                                   **kw))
    t = np.linspace(0, 3, 301)
    runs = [{"label": "A 0.2 m/s", "t": t, "err_mm": 5 + 0 * t, "dashed": False, "end": None},
            {"label": "B 0.3 m/s", "t": t[:200], "err_mm": np.exp(t[:200]), "dashed": True,
             "end": "diverged at 1.99 s"}]
    png = cp_error_figure([{"title": "push +y at 1.2 s", "runs": runs,
                            "pushes": [(1.2, 1.3)]}], "CP error over time (nominal)",
                          tmp_path / "e.png")
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert spans == [(1.2, 1.3)] and notes == ["diverged at 1.99 s"]


def test_push_boundary_tables_show_the_capture_limit_and_the_fraction_of_it(tmp_path, monkeypatch):
    """Each CP-model push group's table: the capture limit of the design's freedom (its
    mpc.adapt) and the boundary as a fraction of it; designs that differ only in the schedule
    share one computation."""
    from workbench.report import limits
    from workbench.report.build import _push_boundary
    from workbench.sim.capture import capture_limit_of

    calls = []

    def counted(design, t, u, *a, **k):
        calls.append((design.mpc.adapt, t, tuple(u)))
        return capture_limit_of(design, t, u, *a, **k)

    monkeypatch.setattr(limits, "capture_limit_of", counted)
    from dataclasses import replace

    tables_of = {"C": "table1", "D": "table2_3"}
    rows = [replace(r, params={**r.params, "mpc.schedule": tables_of[r.design[0]]})
            for r in ladder_rows(times=(2.3,))]
    doc = Document("t")
    _push_boundary(rows, tmp_path, doc)
    tables = [b for b in doc.blocks if b[0] == "table"]
    assert len(tables) == 2                                  # +x and +y at 2.3 s
    heads = [c.label for c in tables[0][1]]
    assert heads[2:4] == ["capture limit [m/s]", "of the limit"]
    # C-loc and D-loc: the same walk and freedom, one program per group; C-fixed its own
    assert sorted(calls) == sorted({c for c in calls}) and len(calls) == 4
    for (_, _, cells), direction in zip(tables, ("+x", "+y")):
        for line in cells:
            d, text, lim, frac = line[:4]
            adapt, bounds = SURVIVES[d]
            u = (1.0, 0.0) if direction == "+x" else (0.0, 1.0)
            design = Design.from_dict({"model.mass": 60.0, "mpc.adapt": adapt,
                                       "mpc.schedule": tables_of[d[0]]})
            want = capture_limit_of(design, 2.3, u).v
            assert lim == pytest.approx(want, abs=1e-3)
            b = bounds[(direction, 2.3)]
            if b == 0.0:
                assert frac == f"< {SIZES[0] / want:.0%}"
            else:
                assert frac == (">= " if b == max(SIZES) else "") + f"{b / want:.0%}"


def test_the_capture_limit_starts_from_the_cp_of_the_designs_unpushed_run(tmp_path):
    """With the design's unpushed trace stored, the limit is the program's from the CP that
    run had at the push time (a design that lags its reference starts the push elsewhere);
    without it, from the walk's reference."""
    from dataclasses import replace

    from workbench.model.reference import CPReference
    from workbench.report.limits import Limits
    from workbench.sim.capture import capture_limit_of
    from workbench.study.traces import save_trace

    params = {"model.mass": 60.0, "mpc.adapt": "none", "mpc.schedule": "table1"}
    rows = [replace(r, params=params) for r in ladder_rows(times=(2.3,))
            if r.design == "C-fixed"]
    design = Design.from_dict(params)
    ts = np.arange(0.0, 3.0, 0.001)
    xi = CPReference(design.make_walk(), design.omega, design.mpc.preview).xi(ts)
    xi[:, 1] -= 0.02                                   # the run lags its reference by 20 mm
    save_trace({"t": ts, "xi": xi}, tmp_path / "trace.npz")
    rows = [replace(r, artifacts={TRACE_ARTIFACT: "trace.npz"}) if r.scenario == "nominal"
            else r for r in rows]
    e = next(e for e in an.boundary_entries(rows) if e.direction == "+y")
    i = int(np.searchsorted(ts, 2.3 - 1e-9))
    np.testing.assert_array_equal(Limits(rows, tmp_path).start("C-fixed", "nominal", 2.3), xi[i])
    from_run = Limits(rows, tmp_path).of(e)
    from_ref = Limits(rows).of(e)
    assert from_run == pytest.approx(capture_limit_of(design, 2.3, (0, 1), xi0=xi[i]).v)
    assert from_ref == pytest.approx(capture_limit_of(design, 2.3, (0, 1)).v)
    # 20 mm further from the outer edge: omega * 0.02 m/s more push along +y
    assert from_run - from_ref == pytest.approx(design.omega * 0.02, rel=0.05)
