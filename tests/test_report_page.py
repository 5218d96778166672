"""The report page fits: units in the headers (the metric names still findable), numbers rounded
per unit and right-aligned, sortable columns by inline JS with nothing loaded from the web; and
its Pareto figures are chosen by what varies in the study, every point labelled."""

from __future__ import annotations

import math
import shutil
import subprocess
from html.parser import HTMLParser

import matplotlib.axes
import pytest

from workbench.report import analysis as an
from workbench.report.build import _pareto, write_report
from workbench.report.document import SORT_JS, Document
from workbench.report.figures import FigurePool
from workbench.report.units import column, fmt_mm, significant
from workbench.study import LocalExecutor, parse_study, run_study
from workbench.study.result import OK
from workbench.study.store import Row

STUDY = """
[study]
name = "page_test"
stages = ["nominal"]
[base]
walk.n_steps = 1
walk.t_final = 0.3
[[designs]]
name = "A"
mpc.schedule = "uniform_80ms_x20"
[[designs]]
name = "C"
mpc.schedule = "table1"
[[scenarios]]
name = "nominal"
"""


class Page(HTMLParser):
    """The tables (header cells and body cells with their attributes), the scripts, the style
    and every attribute that could load something."""

    def __init__(self):
        super().__init__()
        self.tables, self.scripts, self.style, self.links = [], [], "", []
        self._cell = self._where = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.links += [v for k, v in attrs if k in ("src", "href") and v]
        if tag == "table":
            self.tables.append({"th": [], "td": []})
        elif tag in ("th", "td"):
            self._cell = {"attrs": a, "text": ""}
            self.tables[-1][tag].append(self._cell)
        elif tag == "tr" and self.tables:
            self.tables[-1]["td"].append("row")
        self._where = tag

    def handle_endtag(self, tag):
        if tag in ("th", "td"):
            self._cell = None
        self._where = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell["text"] += data
        elif self._where == "script":
            self.scripts.append(data)
        elif self._where == "style":
            self.style += data


def body_rows(table) -> list[list[dict]]:
    rows, cur = [], None
    for c in table["td"]:
        if c == "row":
            cur = []
            rows.append(cur)
        else:
            cur.append(c)
    return [r for r in rows if r]


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    out = tmp_path_factory.mktemp("page") / "out"
    run_study(parse_study(STUDY, "page_test.toml"), out, LocalExecutor(2), progress=False)
    write_report(out)
    p = Page()
    p.feed((out / "report.html").read_text())
    return p, (out / "report.md").read_text()


def test_units_in_the_headers_with_the_metric_names(page):
    p, md = page
    ranked = next(t for t in p.tables if any(h["text"] == "CP error rms [mm]" for h in t["th"]))
    heads = {h["text"]: h["attrs"] for h in ranked["th"]}
    assert heads["CP error rms [mm]"]["title"] == "cp_err_rms_mm"
    assert heads["QP solve median [us]"]["title"] == "qp_solve_median_us"
    assert heads["infeasible count"]["title"] == "infeasible_count"
    assert "title" not in heads["design"]
    # in markdown the name sits in the footnote under the table
    assert "CP error rms [mm] = `cp_err_rms_mm`" in md
    assert "QP solve median [us] = `qp_solve_median_us`" in md


def test_numbers_rounded_per_unit_and_right_aligned(page):
    p, md = page
    ranked = next(t for t in p.tables if any(h["text"] == "CP error rms [mm]" for h in t["th"]))
    names = [h["text"] for h in ranked["th"]]
    rows = body_rows(ranked)
    assert len(rows) == 2
    for r in rows:
        cells = dict(zip(names, r))
        mm = cells["CP error rms [mm]"]
        v = float(mm["attrs"]["data-v"])  # the full value, kept for sorting
        assert mm["attrs"]["class"] == "num"
        assert v > 1.0 and mm["text"] == f"{round(v, 2):.2f}"  # 0.01 mm
        us = cells["QP solve median [us]"]
        u = float(us["attrs"]["data-v"])
        assert u > 0  # Python (~100 us) or the compiled step (~5 us), by the backend
        assert float(us["text"]) == float(f"{u:.3g}")  # 3 significant digits, no more
        assert ("." not in us["text"]) if u >= 100 else \
            len(us["text"].replace(".", "").lstrip("0")) == 3
        count = cells["infeasible count"]
        assert count["text"] == str(int(float(count["attrs"]["data-v"])))
        assert cells["design"]["attrs"].get("class") is None  # text stays left
    assert "td.num { text-align: right" in p.style and "text-align: left" in p.style
    assert any(h["attrs"].get("class") == "num" for h in ranked["th"])
    # markdown: numeric columns right-aligned in the separator row (rank, design, status,
    # flags, then the metrics)
    sep = next(line for line in md.splitlines() if line.startswith("|---:|---|---|---|---:|"))
    assert sep.count("---:") >= 5


def test_sortable_by_inline_script_and_nothing_loaded_from_the_web(page):
    p, _ = page
    assert len(p.scripts) == 1 and p.scripts[0].strip() == SORT_JS.strip()
    assert "addEventListener(\"click\"" in SORT_JS and "data-v" in SORT_JS
    assert all(not link.startswith(("http:", "https:", "//")) for link in p.links)
    assert all(link.startswith(("#", "data:image/png;base64,")) for link in p.links)
    assert "http" not in SORT_JS and "import" not in SORT_JS
    node = shutil.which("node")
    if node:  # the script at least parses
        res = subprocess.run([node, "--check", "-"], input=SORT_JS, text=True,
                             capture_output=True)
        assert res.returncode == 0, res.stderr


def test_rounding_rules():
    assert fmt_mm(3.20134) == "3.20" and fmt_mm(1234.567) == "1234.57"
    assert fmt_mm(0.5) == "0.500" and fmt_mm(0.00123456) == "0.00123"
    assert fmt_mm(-0.0456) == "-0.0456"
    assert significant(1234.5) == "1230" and significant(150.14) == "150"
    assert significant(0.012345) == "0.0123" and significant(7.0) == "7.00"
    assert column("cp_err_rms_mm").label == "CP error rms [mm]"
    assert column("c_step_median_us").fmt(12345.6) == "12300"
    assert column("fallback_count").fmt(3.0) == "3"
    assert column("zmp_rate_rms").label == "ZMP rate rms [m/s]"


# --- figures chosen by what varies ----------------------------------------------------------
def row(design, scenario, stage="nominal", pushes=(), **metrics):
    return Row(design_hash=design, stage=stage, scenario_hash=scenario, design=design,
               scenario=scenario, params={"model.mass": 60.0},
               scenario_params={"name": scenario, "pushes": list(pushes)}, status=OK,
               metrics=metrics, error=None, artifacts={}, wall_s=1.0, started_at=0.0,
               finished_at=1.0, host="h", version="v")


def labels(monkeypatch) -> list[str]:
    seen: list[str] = []
    orig = matplotlib.axes.Axes.annotate

    def spy(self, text, *a, **kw):
        seen.append(text)
        return orig(self, text, *a, **kw)

    monkeypatch.setattr(matplotlib.axes.Axes, "annotate", spy)
    return seen


def draw(rows, tmp_path):
    doc = Document("t")
    fig_dir = tmp_path / "fig"
    fig_dir.mkdir()
    _pareto(rows, fig_dir, doc, FigurePool(workers=1))  # in this process: the spy sees it
    return doc, sorted(p.name for p in fig_dir.iterdir())


def test_equal_variables_give_only_the_smoothness_figure(tmp_path, monkeypatch):
    """Three schedules at 9 variables each (the issue's study): no figure at x = 9, the
    tracking-smoothness trade-off instead, with every point labelled."""
    rows = [row(d, s, cp_err_rms_mm=cp, zmp_rate_rms=rate, n_vars_per_axis=9)
            for s in ("nominal", "other")
            for d, cp, rate in [("front3", 2.0, 0.885), ("doubling", 2.5, 0.6),
                                ("even100", 3.0, 0.467)]]
    seen = labels(monkeypatch)
    assert [p.axis for p in an.pareto_plots(rows)] == ["zmp_rate_rms"]
    doc, files = draw(rows, tmp_path)
    assert files == ["pareto_smoothness.png"]
    assert doc.headings() == ["Pareto figures"]
    assert sorted(seen) == sorted(["front3", "doubling", "even100"] * 2)  # every point


def test_varying_push_c_time_and_variables(tmp_path, monkeypatch):
    """Smoothness held equal, variables, C time and push boundary differ: three figures."""
    rows = []
    for d, nv, c_us, cp, fails_at in [("A", 9, 12.0, 3.0, None), ("B", 20, 40.0, 2.0, "p2"),
                                      ("C", 40, 90.0, 1.5, "p1")]:
        rows.append(row(d, "nominal", cp_err_rms_mm=cp, zmp_rate_rms=0.5, n_vars_per_axis=nv))
        for s, dv in [("p1", 0.1), ("p2", 0.3)]:
            rows.append(row(d, s, pushes=[{"t": 1.0, "dv": [0.0, dv]}], cp_err_rms_mm=cp + 1,
                            zmp_rate_rms=0.5, n_vars_per_axis=nv, fell=(s == fails_at)
                            or (fails_at == "p1")))
        rows.append(row(d, "nominal", stage="codegen", c_step_median_us=c_us))
    plots = {p.axis: p for p in an.pareto_plots(rows)}
    assert list(plots) == ["push_boundary", an.C_STEP_METRIC, "n_vars_per_axis"]
    push = plots["push_boundary"].series["nominal"]
    # boundaries by construction: A survives both (0.3, the top of the ladder: ">="), B fails
    # at 0.3 (0.1), C at 0.1 (below the smallest push: "<")
    assert sorted(push) == [(0.0, 1.5, "C (< 0.1)"), (0.1, 2.0, "B"), (0.3, 3.0, "A (>= 0.3)")]
    assert plots["push_boundary"].maximise_x
    # the other figures: the unpushed scenario only (a pushed walk is in the push figure)
    assert list(plots["n_vars_per_axis"].series) == ["nominal/nominal"]
    seen = labels(monkeypatch)
    _, files = draw(rows, tmp_path)
    assert files == ["pareto_c_time.png", "pareto_nvars.png", "pareto_push_boundary.png"]
    assert seen.count("A (>= 0.3)") == 1 and seen.count("A") == 2  # C time, variables


def test_nothing_varies_no_heading(tmp_path):
    rows = [row(d, "nominal", cp_err_rms_mm=cp, zmp_rate_rms=0.5, n_vars_per_axis=9)
            for d, cp in [("A", 1.0), ("B", 2.0)]]
    doc, files = draw(rows, tmp_path)
    assert files == [] and doc.headings() == []


def brute_front(points, maximise_x):
    sx = -1 if maximise_x else 1
    out = []
    for i, (x, y) in enumerate(points):
        if not any((sx * a <= sx * x and b <= y) and (a, b) != (x, y) for a, b in points):
            out.append(i)
    return out


@pytest.mark.parametrize("maximise_x", [False, True])
def test_pareto_front_against_brute_force(maximise_x):
    pts = [(0.1, 1.0), (0.3, 2.0), (0.2, 3.0), (0.05, 0.5), (0.3, 1.8), (0.15, 0.9)]
    assert sorted(an.pareto_front(pts, maximise_x)) == brute_front(pts, maximise_x)
    xs = [pts[i][0] for i in an.pareto_front(pts, maximise_x)]
    assert xs == sorted(xs, reverse=maximise_x)
    assert math.isclose(pts[an.pareto_front(pts, True)[0]][0], 0.3)


# --- counts as the user wrote them ----------------------------------------------------------
def test_step_counts_and_qp_size_of_full_body_rows_documented():
    """``n_steps`` is the user's, the closing step apart; the QP size of a dart row is the
    nominal stage's; and docs/results.md documents every one of these columns."""
    import importlib.util
    from pathlib import Path

    from workbench.config import Design
    from workbench.sim.fullbody.metrics import qp_size, step_counts

    d = Design.from_dict({"mpc.schedule": "table1", "walk.n_steps": 2, "walk.t_final": 0.5})
    walk = d.make_walk()
    assert len(walk.footprints) == 2 + 2 + 1  # two initial feet, two steps, the closing one
    done = step_counts(walk, walk.duration + 1e-9)
    assert done == {"steps_completed": 2, "n_steps": 2, "n_steps_closing": 1,
                    "closing_step_completed": True}
    # at the end of the first step's single support: one step walked, the closing one not
    one = step_counts(walk, walk.t_init + walk.t_step + 1e-9)
    assert one["steps_completed"] == 1 and not one["closing_step_completed"]
    assert step_counts(walk, 0.0)["steps_completed"] == 0
    size = qp_size(d)
    assert size == {"n_vars": 18, "n_vars_per_axis": 9,  # table1: 9 control samples
                    "n_constraints": d.schedule.n_constraints(d.mpc.ds_polygon, d.mpc.terminal),
                    "horizon_s": pytest.approx(0.89)}
    spec = importlib.util.spec_from_file_location(
        "results_doc", Path(__file__).with_name("test_results_doc.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    missing = [k for k in (*done, *size) if k not in mod.documented()]
    assert not missing


def _cannot_draw(path):
    raise ValueError(f"cannot draw {path.name}")


def test_figures_drawn_in_worker_processes_equal_those_drawn_here(tmp_path):
    from workbench.report.figures import pareto_figure

    series = {"a": [(1.0, 2.0, "d1"), (2.0, 1.0, "d2"), (3.0, 3.0, "d3")], "b": [(1.5, 2.5, "e")]}
    with FigurePool(workers=2) as pool:
        drawn = pool.draw(pareto_figure, tmp_path / "pool.png", series, "x", "y")
        assert drawn == tmp_path / "pool.png"
    here = FigurePool(workers=1).draw(pareto_figure, tmp_path / "here.png", series, "x", "y")
    assert drawn.read_bytes() == here.read_bytes()
    # a drawing that fails in a worker fails the report at wait, with its error
    pool = FigurePool(workers=2)
    pool.draw(_cannot_draw, tmp_path / "b.png")
    with pytest.raises(ValueError, match="cannot draw b.png"):
        pool.wait()


def test_pareto_labels_do_not_overlap_and_stay_inside(tmp_path):
    """Twelve designs with long names close together (the measured failure: labels on top of
    each other and cut off at the right edge): every label drawn, none overlapping another or
    a point, all inside the axes."""
    import matplotlib.pyplot as plt

    from workbench.report.figures import place_labels

    names = [f"{c}[adapt={a}]" for c in "CD" for a in ("none", "location", "location_timing")]
    names += [n + ",r=0.3" for n in names]
    rng = __import__("numpy").random.default_rng(3)
    # ten in a cluster (a few percent of the axes), two far away
    pts = [(0.7 + 0.004 * i + 0.002 * rng.random(), 3.0 + 0.03 * (i % 4) + 0.01 * rng.random())
           for i in range(len(names) - 2)] + [(0.9, 5.0), (0.65, 4.5)]
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    ax.scatter(*zip(*pts))
    ax.margins(0.12)
    fig.subplots_adjust(left=0.11, right=0.97, bottom=0.11, top=0.97)
    fig.canvas.draw()
    anns = place_labels(ax, pts, names)
    r = fig.canvas.get_renderer()
    from matplotlib.text import Text

    for a in anns:
        a.update_positions(r)
    boxes = [Text.get_window_extent(a, r) for a in anns]  # the text (not its leader line)
    frame = ax.get_window_extent(r)
    assert [a.get_text() for a in anns] == names
    for i, b in enumerate(boxes):
        assert b.x0 >= frame.x0 - 0.5 and b.x1 <= frame.x1 + 0.5, names[i]
        assert b.y0 >= frame.y0 - 0.5 and b.y1 <= frame.y1 + 0.5, names[i]
        for c in boxes[i + 1:]:
            assert not b.overlaps(c) or min(b.x1, c.x1) - max(b.x0, c.x0) < 0.5 \
                or min(b.y1, c.y1) - max(b.y0, c.y0) < 0.5
    disp = ax.transData.transform(pts)
    for b in boxes:  # no label covers a point's centre
        assert not any(b.x0 < x < b.x1 and b.y0 < y < b.y1 for x, y in disp)
    fig.savefig(tmp_path / "labels.png", dpi=110)
    plt.close(fig)
