"""Build the report of a stored study: report.md, report.html (self-contained), results.csv.

Everything comes from the study's SQLite store: the spec and the job list of the latest run, the
results, the artifacts (traces) and the machine the study ran on. What the report concludes is
computed in `analysis`; this module puts it into sections of a `Document`.
"""

from __future__ import annotations

import csv
import json
import logging
import re
import time
from pathlib import Path

import numpy as np

from workbench.report import analysis as an
from workbench.report import outputs, stepping
from workbench.report.document import Document, to_html, to_markdown
from workbench.report.figures import (
    FigurePool,
    cp_zmp_figure,
    filmstrip_figure,
    pareto_figure,
    push_boundary_figure,
    qp_solution_figure,
)
from workbench.report.limits import Limits, fraction_text
from workbench.report.replay import REPLAY_DIR, has_replay, write_replay
from workbench.report.robot_verdict import robot_recommendations, robot_verdict
from workbench.report.units import column
from workbench.sim.robot_design import DEFAULT_ROBOT
from workbench.study.select import SelectedStore, Selection
from workbench.study.store import Row, Store
from workbench.study.traces import TRACE_ARTIFACT, load_trace

log = logging.getLogger(__name__)

#: the metric columns results.csv always has, first (docs/results.md)
REQUIRED = ["cp_err_rms_mm", "cp_err_max_mm", "zmp_violation_max_mm", "n_vars",
            "qp_solve_median_us", "infeasible_count"]
#: the arrays a trace needs for its CP/ZMP figure
TRACE_KEYS = ("t", "xi", "xi_ref", "p", "p_ref", "support_lo", "support_hi")
META_KEYS = ("study_name", "study_path", "study_text", "jobs", "machine", "executor", "version",
             "timeout_s", "search")


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_")[:80]


def _schedule_label(value) -> str:
    if isinstance(value, dict):
        return str(value.get("name", "inline"))
    return str(value)


def _param_cell(value):
    if isinstance(value, dict):
        return _schedule_label(value) if "rows" in value else json.dumps(value, sort_keys=True)
    return value


def _first_line(text: str | None, limit: int = 160) -> str:
    line = (text or "").strip().splitlines()[0] if (text or "").strip() else ""
    return line if len(line) <= limit else line[: limit - 3] + "..."


def _mm(v) -> str:
    return f"{v:.2f}" if an.finite(v) else "nan"


def write_csv(rows: list[Row], path: Path) -> Path:
    """Long format: one line per design x stage x scenario, metrics then varying parameters."""
    metric_keys = list(REQUIRED)
    for r in rows:
        for k in r.metrics:
            if k not in metric_keys:
                metric_keys.append(k)
    params = an.varying_params(rows)
    head = ["design", "stage", "scenario", "status", "flags", *metric_keys, *params,
            "error", "job_wall_s", "host", "version", "design_hash", "scenario_hash"]
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(head)
        for r in rows:
            w.writerow([r.design, r.stage, r.scenario, r.status, " ".join(
                        f.replace(" ", "_") for f in an.flags(r)),
                        *[r.metrics.get(k) for k in metric_keys],
                        *[_param_cell(r.params.get(k)) for k in params],
                        r.error or "", r.wall_s, r.host, r.version, r.design_hash,
                        r.scenario_hash])
    return path


def schedule_rows(entries) -> tuple[list[str], list[list]]:
    """The designs' schedule tables side by side (`analysis.schedules` entries): one line a
    design."""
    headers = ["design", "schedule", "control periods [ms] x samples", "prediction dt [ms]",
               "q", "r", "horizon [s]", "vars/axis", "pred. samples", "constraints"]
    lines = []
    for r, sched, err in entries:
        if sched is None:
            lines.append([r.design, _schedule_label(r.params.get("mpc.schedule")), err,
                          "", "", "", "", "", "", ""])
            continue
        tr = sched.table_rows()
        d = sched.describe()
        terminal = r.params.get("mpc.terminal", "none")
        lines.append([
            r.design, sched.name,
            ", ".join(f"{x['control_period_ms']:g}x{x['control_samples']}" for x in tr),
            ", ".join(f"{x['prediction_dt_ms']:g}x{x['pred_samples']}" for x in tr),
            " | ".join(x["q"] for x in tr), " | ".join(x["r"] for x in tr),
            round(d["horizon_s"], 4), d["n_vars_per_axis"], d["n_pred"],
            sched.n_constraints(r.params.get("mpc.ds_polygon", "box"), terminal),
        ])
    return headers, lines


#: stick figures in a run's filmstrip
FILMSTRIP_FRAMES = 8


def _robot_model(r: Row, out_dir: Path) -> str:
    """The robot model file of a full-body row: the one its run resolved (settings artifact),
    else the design's ``robot.model``."""
    model = str(r.params.get("robot.model") or DEFAULT_ROBOT)
    rel = r.artifacts.get("settings")
    if rel:
        try:
            return str(json.loads((out_dir / rel).read_text())["robot"]["source"])
        except (OSError, ValueError, KeyError, TypeError) as err:
            log.warning("%s / %s / %s: its settings artifact %s does not name the robot it ran "
                        "(%s: %s); its figures use the design's robot %s", r.design, r.stage,
                        r.scenario, rel, type(err).__name__, err, model)
    return model


def film_frames(r: Row, trace: dict, n: int = FILMSTRIP_FRAMES) -> tuple[np.ndarray, dict]:
    """The replay samples of a filmstrip and what happens at some of them: `n` equally spaced
    samples, where the nearest of them is moved to each push's start ("push"), to a sample
    just after it ("push + 0.2 s"), and to the fall (the last sample of a run that fell, "fell
    at t s"), so that the strip always shows them. Returns (sorted unique sample indices,
    index -> mark)."""
    t = np.asarray(trace["replay_t"], float)
    last = len(t) - 1
    frames = list(np.linspace(0, last, n).round().astype(int))
    events: dict[int, str] = {}
    for t0, _ in np.asarray(trace.get("push_t", np.zeros((0, 2))), float).reshape(-1, 2):
        k = int(min(np.searchsorted(t, t0 - 1e-9), last))
        events.setdefault(k, "push")
        k2 = int(min(np.searchsorted(t, t0 + 0.2 - 1e-9), last))
        events.setdefault(k2, "push + 0.2 s")
    if r.metrics.get("fell"):
        tf = r.metrics.get("fall_time_s")
        k = last if not an.finite(tf) else int(min(np.searchsorted(t, tf - 1e-9), last))
        events[k] = f"fell at {tf:.2f} s" if an.finite(tf) else "fell"
    fixed = set()
    for k in sorted(events):  # each event takes the nearest equally spaced frame not taken
        free = [i for i in range(len(frames)) if i not in fixed]
        if not free:
            break
        i = min(free, key=lambda i: abs(frames[i] - k))
        frames[i] = k
        fixed.add(i)
    frames_u = np.unique(np.asarray(frames, int))
    return frames_u, {k: v for k, v in events.items() if k in set(frames_u.tolist())}


def _filmstrip(r: Row, trace: dict, model: str, png: Path, doc: Document) -> None:
    """The filmstrip of a full-body trace (`film_frames`: equally spaced samples with the
    pushes and the fall)."""
    from workbench.report.replay_robot import skeleton

    frames, marks = film_frames(r, trace)
    pts, segs, labels = skeleton(model, trace["replay_base"][frames], trace["replay_q"][frames],
                                 trace["replay_joint_names"])
    full = np.zeros((len(trace["replay_t"]),) + pts.shape[1:])
    full[frames] = pts
    what, _ = an.outcome(r)
    filmstrip_figure(full, segs, labels, trace, frames,
                     f"{r.design} / {r.stage} / {r.scenario}: the walk ({what})", png, marks)
    doc.img(png, f"Filmstrip of {r.design}, {r.stage}, {r.scenario}: the robot from the side "
                 "and from the front (left leg and arm blue, right red; orange: soles in "
                 "contact, red dot: CP, magenta: push; frames at the push and the fall named "
                 "in red)")


def _trace_figures(r: Row, trace: dict, fig_dir: Path, doc: Document, figs: FigurePool,
                   model: str | None = None) -> None:
    """The CP/ZMP figure of one trace and, for a full-body trace, its QP solutions and its
    filmstrip."""
    name = f"{_slug(r.stage)}_{_slug(r.design)}_{_slug(r.scenario)}"
    title = (f"{r.design} / {r.stage} / {r.scenario}: CP error rms "
             f"{_mm(r.metrics.get('cp_err_rms_mm'))} mm, max "
             f"{_mm(r.metrics.get('cp_err_max_mm'))} mm")
    png = figs.draw(cp_zmp_figure, fig_dir / f"cpzmp_{name}.png", trace, title)
    doc.img(png, f"CP (left) and ZMP (right) of {r.design}, {r.stage}, {r.scenario}")
    if r.stage == "dart" and len(trace.get("solve_t", ())) > 1:
        png = qp_solution_figure(trace, f"{r.design} / {r.stage} / {r.scenario}: QP solutions",
                                 fig_dir / f"qp_{name}.png", an.horizon_of(r))
        doc.img(png, f"Solutions of the QP over time (Figs. 11-12) of {r.design}, "
                     f"{r.stage}, {r.scenario}")
    if model is not None and has_replay(trace):
        _filmstrip(r, trace, model, fig_dir / f"film_{name}.png", doc)


def _error_runs(panel: an.ErrorPanel, out_dir: Path, colours: dict[str, str]) -> list[dict]:
    """The runs of a CP-error panel: each trace's CP error norm [mm] over time."""
    runs = []
    for r, failed in panel.runs:
        try:
            tr = load_trace(out_dir / r.artifacts[TRACE_ARTIFACT])
        except (OSError, ValueError) as err:
            log.warning("%s / %s / %s: trace unreadable (%s), left out of the CP error panel %s",
                        r.design, r.stage, r.scenario, err, panel.title)
            continue
        if not all(k in tr for k in ("t", "xi", "xi_ref")):
            log.debug("%s / %s / %s: trace without t, xi, xi_ref, left out of the CP error "
                      "panel %s", r.design, r.stage, r.scenario, panel.title)
            continue
        err = np.linalg.norm(np.asarray(tr["xi"], float) - np.asarray(tr["xi_ref"], float),
                             axis=1) * 1e3
        pushes = r.scenario_params.get("pushes") or []
        size = (" " + an.ladder_text(an.push_magnitude(
            r.scenario_params, float(r.params.get("model.mass") or an.DEFAULT_MASS)), False)
            + " m/s") if pushes else ""
        colour = colours.setdefault(r.design, f"C{len(colours) % 10}")
        flags = ", ".join(an.flags(r))
        runs.append({"label": f"{r.design}{size}" + (f" ({flags})" if flags else ""),
                     "t": np.asarray(tr["t"], float),
                     "err_mm": err, "dashed": failed, "colour": colour,
                     "end": an.outcome(r)[0] if r.metrics.get("diverged")
                     or r.metrics.get("fell") else None})
    return runs


def _push_spans(rows: list[Row]) -> list[tuple[float, float]]:
    """The pushes of the scenarios of some rows: (start, end) [s], each once."""
    spans = []
    for r in rows:
        for p in r.scenario_params.get("pushes") or []:
            span = (float(p["t"]), float(p["t"]) + float(p.get("duration", 0.0)))
            if span not in spans:
                spans.append(span)
    return spans


def _cp_error(rows: list[Row], out_dir: Path, fig_dir: Path, doc: Document,
              figs: FigurePool) -> None:
    """The CP error over time of each stage with traces (`analysis.cp_error_panels`), the
    pushes shaded and the ends of the runs that fell or diverged marked."""
    from workbench.report.figures import cp_error_figure

    for stage, panels in an.cp_error_panels(rows, TRACE_ARTIFACT).items():
        colours: dict[str, str] = {}
        drawn = []
        for q in panels[:an.MAX_ERROR_PANELS]:
            runs = _error_runs(q, out_dir, colours)
            if runs:
                drawn.append({"title": q.title, "runs": runs,
                              "pushes": _push_spans([r for r, _ in q.runs])})
        if not drawn:
            continue
        png = figs.draw(cp_error_figure, fig_dir / f"cp_error_{_slug(stage)}.png", drawn,
                        f"CP error over time ({stage})")
        left = len(panels) - len(drawn)
        doc.img(png, f"CP error |xi - xi_ref| [mm] over time ({stage}; log scale above 10 mm): "
                     "pushes shaded magenta, a run that fell or diverged ends with an x"
                     + (f"; {left} more panels left out" if left > 0 else ""))


def _figures(rows: list[Row], out_dir: Path, fig_dir: Path, doc: Document,
             figs: FigurePool) -> None:
    _cp_error(rows, out_dir, fig_dir, doc, figs)
    robots = an.robots(rows)
    if len(robots) > 1:
        doc.p(f"The designs run on {len(robots)} robots ({', '.join(robots)}): the figures "
              "that overlay or rank designs of several robots (Pareto, CP error over time, the "
              "best and the worst of a stage) are left out, the verdict ranks each robot's "
              "designs; below, per robot, the walk of its best design in the full-body stage's "
              "first scenario, with its filmstrip (every run's 3D replay: replay/, built by "
              "the run or `workbench report`).")
    for sel in an.traces_to_draw(rows, TRACE_ARTIFACT):
        if sel.scenario is not None:
            which = (f"per robot its best design by {an.RANK_METRIC}" if len(robots) > 1 else
                     f"the best and the worst design by {an.RANK_METRIC} when the study has "
                     "many designs")
            doc.p(f"{sel.total} traces; shown: {len(sel.rows)}, of scenario "
                  f"'{sel.scenario}' ({which}).")
        for r in sel.rows:
            try:
                trace = load_trace(out_dir / r.artifacts[TRACE_ARTIFACT])
            except (OSError, ValueError) as err:
                doc.p(f"trace of {r.design} / {r.scenario} unreadable: {err}")
                continue
            if all(k in trace for k in TRACE_KEYS):
                model = _robot_model(r, out_dir) if r.stage == "dart" else None
                _trace_figures(r, trace, fig_dir, doc, figs, model)


def _replays(rows: list[Row], out_dir: Path, doc: Document) -> None:
    """The 3D replay of every full-body run with a replay trace, in ``replay/``, linked."""
    links = []
    for r in rows:
        if not (r.ok and r.stage == "dart" and TRACE_ARTIFACT in r.artifacts):
            continue
        try:
            trace = load_trace(out_dir / r.artifacts[TRACE_ARTIFACT])
        except (OSError, ValueError) as err:
            log.warning("%s / %s / %s: no 3D replay, its trace is unreadable (%s)", r.design,
                        r.stage, r.scenario, err)
            continue
        if not has_replay(trace):
            log.debug("%s / %s / %s: no 3D replay, its trace holds no replay data (recorded "
                      "by an older version)", r.design, r.stage, r.scenario)
            continue
        name = f"{_slug(r.stage)}_{_slug(r.design)}_{_slug(r.scenario)}.html"
        title = f"{r.design} / {r.stage} / {r.scenario}"
        fall = ((float(r.metrics["fall_time_s"]), str(r.metrics.get("fall_reason") or ""))
                if r.metrics.get("fell") and an.finite(r.metrics.get("fall_time_s")) else None)
        write_replay(trace, out_dir / REPLAY_DIR / name, title, _robot_model(r, out_dir), fall)
        links.append((title, f"{REPLAY_DIR}/{name}"))
    if links:
        doc.h(2, "3D replays")
        doc.p("Each full-body run in 3D, in the browser, offline (the viewer and the robot's "
              "meshes are files beside the pages in replay/): play/pause, a time slider, the "
              "soles, the support polygon, the CP, the desired and the measured ZMP on the "
              "floor, the push as an arrow, and \"fell at t s\" (why) from a fall on.")
        doc.links(links)


def _pareto(rows: list[Row], fig_dir: Path, doc: Document, figs: FigurePool) -> None:
    """The Pareto figures over the axes that vary (`analysis.pareto_plots`), under their
    heading (none: no heading)."""
    plots = an.pareto_plots(rows)
    if plots:
        doc.h(2, "Pareto figures")
        doc.p("CP error rms [mm] (y, lower is better) against each axis on which the study's "
              "designs differ; every point is labelled with its design.")
    for p in plots:
        png = figs.draw(pareto_figure, fig_dir / f"{p.name}.png", p.series, p.xlabel,
                        "CP error rms [mm]", logx=p.logx, maximise_x=p.maximise_x)
        doc.img(png, p.caption)


def _push_boundary(rows: list[Row], fig_dir: Path, doc: Document,
                   out_dir: Path | None = None) -> None:
    by_key: dict[str, list[an.Boundary]] = {}
    for e in an.boundary_entries(rows):
        by_key.setdefault(e.key, []).append(e)
    limits = Limits(rows, out_dir)
    for key, entries in by_key.items():
        lines, lims = [], [limits.of(e) for e in entries]
        with_limit = any(v is not None for v in lims)
        lim_of = dict(zip((e.design for e in entries), lims))
        for e in sorted(entries, key=lambda e: (-e.boundary, e.at_bottom, e.design)):
            if e.first_fail:
                mag, r = e.first_fail
                what, why = an.outcome(r)
                fail, reason = f"{mag:.3g}", (f"{what}: {why}" if r.ok
                                               else _first_line(r.error))
            else:
                fail, reason = "none (every push tried survived)", ""
            line = [e.design, e.text, fail, reason]
            if with_limit:
                lim = lim_of[e.design]
                line[2:2] = [None if lim is None else round(lim, 3), fraction_text(e, lim)]
            lines.append(line)
        doc.h(2, f"Push boundary ({key})")
        doc.p("Largest push (velocity change [m/s]) survived together with every smaller push "
              "tried (survived: what physics allowed, no divergence on the CP model, whose "
              "plant applies only a ZMP on the soles in contact, no fall in DART; rows of an "
              "older CP-model plant, which applied the commanded ZMP as it was, also need it "
              "on the true support); >= x: every push tried survived, the boundary is at least "
              "the largest; < x: the smallest push tried already failed."
              + (" Capture limit: the largest push any controller with the design's freedom "
                 "(mpc.adapt: none keeps the footprints and the timing, location frees the "
                 "footprints in the kinematic region, location_timing also the touchdown) could "
                 "recover from on the CP model, a linear program over the ZMP, the footprints and "
                 "the touchdown (workbench.sim.capture; the double support as the box of both "
                 "soles, so an upper bound) from the CP the design's unpushed run had at the "
                 "push time (its stored trace; the walk's reference when there is none); the "
                 "boundary as a fraction of it (above 100 %: an assumption of the program "
                 "failed; in it only the first touchdown after the push moves, later steps keep "
                 "their planned duration, which location_timing may change too)." if with_limit
                 else ""))
        head = ["design", "boundary [m/s]", "first failure [m/s]", "reason"]
        if with_limit:
            head[2:2] = ["capture limit [m/s]", "of the limit"]
        doc.table(head, lines)
    if by_key:
        png = push_boundary_figure(by_key, fig_dir / "push_boundary.png")
        doc.img(png, "Push boundary of each design, per stage and push direction (>= : the top "
                     "of the ladder tried, < : below its smallest push)")


def _search(rows: list[Row], spec: dict, doc: Document) -> None:
    """Schedule search: the winner of each variable budget, next to the reference tables."""
    s = an.search(rows, spec)
    doc.h(2, "Schedule search")
    lines = []
    for b in s.budgets:
        line = [b.n_vars, b.candidates, b.best.design, b.best.metrics[s.metric]]
        if s.bounds:
            line += [b.top.design, an.boundary_text(s.bounds[b.top.design])] if b.top \
                else ["", None]
        lines.append(line)
    doc.p(f"Every candidate of the study is a point of the search; the winner of each budget "
          f"(decision variables per axis) minimises {s.metric} in scenario '{s.scenario}'"
          + (", and the push-boundary winner maximises the push boundary" if s.bounds else "")
          + ".")
    head = ["vars/axis", "candidates", f"best by {s.metric}", column(s.metric)]
    if s.bounds:
        head += ["best by push boundary", "boundary [m/s]"]
    doc.table(head, lines)
    for ref, r in s.references:
        if r is None:
            doc.p(f"Reference {ref} was not run in this study.")
    shown = s.shown
    doc.p("The winners' tables next to the references (" + ", ".join(
        f"{ref} = {r.design}" for ref, r in s.references if r is not None)
          + "), with their metrics:")
    headers, table = schedule_rows(an.schedules(shown))
    extra = [column(s.metric)] + (["push boundary [m/s]"] if s.bounds else []) + ["flags"]
    for line, r in zip(table, shown):
        line.append(r.metrics.get(s.metric))
        if s.bounds:
            line.append(an.boundary_text(s.bounds.get(r.design)))
        line.append(an.flag_text(r))  # a reference may be flagged; a winner never is
    doc.table(headers + extra, table)


def rank_numbers(order: list[Row]) -> list:
    """The rank of each row of a ranked list (`analysis.ranked`): clean runs whose CP error
    ties (within its resolution, `analysis.same`) with the first of their group share its
    rank (1, 1, 3); flagged runs (which follow) and failed jobs get no rank ("-")."""
    out, lead, lead_rank = [], None, 0
    for i, r in enumerate(order, 1):
        v = r.metrics.get(an.RANK_METRIC)
        if not an.clean(r, an.RANK_METRIC):
            out.append("-")
            continue
        if lead is not None and an.same(an.RANK_METRIC, v, lead.metrics[an.RANK_METRIC]):
            out.append(lead_rank)
            continue
        lead, lead_rank = r, i
        out.append(i)
    return out


def _rank_tables(rows: list[Row], doc: Document) -> None:
    """A ranked table per stage and scenario; with several robots (`analysis.robots`) each
    robot's designs ranked among themselves, robot by robot."""
    robots = an.robots(rows)
    if len(robots) > 1:
        doc.p(f"The designs run on {len(robots)} robots: each table ranks each robot's designs "
              "among themselves (a design on one robot is never ranked against one on another).")
    for (stage, scenario), grows in an.groups(rows).items():
        cols = an.rank_columns(stage, grows)
        doc.h(3, f"stage {stage}, scenario {scenario}")
        parts = ([[r for r in grows if an.robot_of(r) == rb] for rb in [*robots, None]]
                 if len(robots) > 1 else [grows])
        lines = []
        for part in parts:
            order = an.ranked(part)
            lines += [[k, *([an.robot_of(r)] if len(robots) > 1 else []), r.design, r.status,
                       an.flag_text(r), *[r.metrics.get(c) for c in cols]]
                      for k, r in zip(rank_numbers(order), order) if order]
        doc.table(["rank", *(["robot"] if len(robots) > 1 else []), "design", "status", "flags",
                   *[column(c) for c in cols]], lines)


def _verdict(rows: list[Row], doc: Document) -> None:
    """The verdict (`verdict.verdict`): first the recommendation of each question, a line each
    (`verdict.recommendations`), then one paragraph a question: winner, numbers and why. With a
    robot axis, the questions across robots first (`robot_verdict`)."""
    answers = robot_verdict(rows)
    doc.h(2, "Verdict")
    if not answers:
        doc.p("No result to judge: no job of this study has a result yet."
              if not any(r.ok for r in rows) else
              "No question to answer: no metric the verdict compares was measured.")
        return
    doc.bullets(robot_recommendations(answers, rows))
    if any(not a.question.startswith("Outcome") for a in answers):
        doc.p(f"Differences within a metric's resolution are ties ({_resolution_note()}); runs "
              "flagged diverged, fell or left support (commanded ZMP more than "
              f"{an.SUPPORT_TOL_MM:g} mm outside the true support) win nothing and are no "
              "points of a Pareto set; push boundaries at the ends of the ladder tried are >= "
              "its top or < its smallest push.")
    for a in answers:
        if a.winner:
            doc.p(f"{a.question}: {a.winner}. {a.numbers}. Why: {a.why}")
        else:  # a line that names no winner (one across robots, the real-time factors)
            head = "" if a.numbers.startswith(a.question) else f"{a.question}: "
            doc.p(f"{head}{a.numbers}. Why: {a.why}")


def _resolution_note() -> str:
    names = {"mm": "millimetres", "m/s": "m/s (ZMP rate)", "us": "timings"}
    return "; ".join(f"{label}: {an.RESOLUTION[u][0]:g} {u} or {an.RESOLUTION[u][1] * 100:g} %"
                     for u, label in names.items())


def _summary(rows: list[Row], meta: dict, store: Store, doc: Document) -> None:
    ok = sum(r.ok for r in rows)
    missing = len(meta["jobs"] or []) - len(rows)
    n_designs = len({r.design_hash for r in rows})
    doc.p(f"{len(rows)} results ({ok} ok, {len(rows) - ok} failed"
          + (f", {missing} not run yet" if missing > 0 else "")
          + f") of {n_designs} designs; generated {time.strftime('%Y-%m-%d %H:%M:%S')} "
          f"from {store.path.name}." + _wall_time(rows))


def _wall_time(rows: list[Row]) -> str:
    """" Ran in X s wall ..." from the stored job times (builds of the compiled MPC included),
    or "" when the rows carry no times."""
    t = [(r.started_at, r.finished_at) for r in rows if r.started_at and r.finished_at]
    if not t:
        return ""
    wall = max(b for _, b in t) - min(a for a, _ in t)
    busy = sum(b - a for a, b in t)
    return (f" Wall time {wall:.1f} s from the first job's start to the last one's finish "
            f"({busy:.1f} s of job time; a resumed study counts its pause too).")


def _failures(rows: list[Row], doc: Document) -> None:
    failures = [r for r in rows if not r.ok]
    doc.h(2, "Failures")
    if failures:
        doc.table(["design", "stage", "scenario", "reason"],
                  [[r.design, r.stage, r.scenario, _first_line(r.error)] for r in failures])
    else:
        doc.p("None.")


def _machine(rows: list[Row], meta: dict, doc: Document) -> None:
    doc.h(2, "Machine")
    machine = dict(meta["machine"] or {})
    machine["executor"] = meta["executor"]
    machine["project version"] = meta["version"]
    machine["per-design timeout [s]"] = meta["timeout_s"]
    machine.update(an.timings(rows))
    doc.table(["item", "value"], [[k, v] for k, v in machine.items()])
    doc.p("Timings (QP solve times, wall times) were measured on this machine while it may "
          "have been shared; compare them within one report, not across reports.")


def build_document(store: Store, out_dir: Path, fig_dir: Path,
                   figs: FigurePool | None = None) -> tuple[Document, list[Row]]:
    """The report document and the rows it covers (those of the latest run's job list); its
    Pareto and CP/ZMP figures drawn by figs (default: a `FigurePool` waited for here)."""
    if figs is None:
        with FigurePool() as own:
            return build_document(store, out_dir, fig_dir, own)
    meta = {k: store.get_meta(k) for k in META_KEYS}
    jobs = meta["jobs"] or []
    rows = store.rows([tuple(j[:3]) for j in jobs]) if jobs else store.rows()
    doc = Document(f"Study {meta['study_name']}")
    _summary(rows, meta, store, doc)
    _verdict(rows, doc)
    doc.toc()
    doc.h(2, "Ranked metrics")
    doc.p(f"Ranked by {an.RANK_METRIC} (RMS CP tracking error; runs within its resolution, "
          f"{an.RESOLUTION['mm'][0]:g} mm or {an.RESOLUTION['mm'][1] * 100:g} %, share a rank; "
          "flagged runs last, unranked, each with its flags); units in the headers, the "
          "metric names of docs/results.md under each table (in report.html: hover a header; "
          "click one to sort).")
    _rank_tables(rows, doc)
    _failures(rows, doc)
    doc.h(2, "Schedule tables")
    doc.table(*schedule_rows(an.schedules(rows)))
    _push_boundary(rows, fig_dir, doc, out_dir)
    stepping.boundary_time(rows, fig_dir, doc)
    stepping.footprint_views(rows, out_dir, fig_dir, doc)
    if meta["search"]:
        _search(rows, meta["search"], doc)
    _pareto(rows, fig_dir, doc, figs)
    doc.h(2, "CP and ZMP")
    _figures(rows, out_dir, fig_dir, doc, figs)
    _replays(rows, out_dir, doc)
    doc.h(2, "Study spec")
    doc.p(f"File: {meta['study_path']}")
    doc.code(meta["study_text"] or "")
    _machine(rows, meta, doc)
    return doc, rows


def write_report(out_dir: str | Path, select: Selection | None = None) -> list[str]:
    """Write report.md, report.html, results.csv and figures/ in a study output directory (of
    the selected jobs only, given a `Selection`); of the files there, only the previous
    report's own are replaced (`outputs`)."""
    out_dir = Path(out_dir)
    dirs = ("figures", REPLAY_DIR)  # only the report's own files there are replaced
    with Store(out_dir, create=False) as store:
        view = SelectedStore(store, select) if select else store
        fig_dir = out_dir / "figures"
        users = outputs.remove_previous(out_dir, dirs)
        fig_dir.mkdir(exist_ok=True)
        doc, rows = build_document(view, out_dir, fig_dir)
    csv_path = write_csv(rows, out_dir / "results.csv")
    md = out_dir / "report.md"
    md.write_text(to_markdown(doc, out_dir))
    page = out_dir / "report.html"
    page.write_text(to_html(doc))
    outputs.record(out_dir, dirs, users, ["report.md", "report.html", "results.csv"])
    return [str(md), str(page), str(csv_path)]
