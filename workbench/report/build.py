"""Build the report of a stored study: report.md, report.html (self-contained), results.csv.

Everything comes from the study's SQLite store: the spec and the job list of the latest run, the
results, the artifacts (traces) and the machine the study ran on.
"""

from __future__ import annotations

import csv
import json
import re
import shutil
import time
from pathlib import Path

from workbench.report.document import Document, to_html, to_markdown
from workbench.report.figures import (
    cp_zmp_figure,
    finite,
    pareto_figure,
    push_boundary_figure,
    qp_solution_figure,
)
from workbench.study.store import Row, Store

REQUIRED = ["cp_err_rms_mm", "cp_err_max_mm", "zmp_violation_max_mm", "n_vars",
            "qp_solve_median_us", "infeasible_count"]
RANK_COLUMNS = ["cp_err_rms_mm", "cp_err_max_mm", "zmp_violation_max_mm", "zmp_rate_rms",
                "n_vars_per_axis", "horizon_s", "qp_solve_median_us", "infeasible_count",
                "fallback_count", "diverged", "fell"]
#: per stage, the columns of its ranked tables (the first that exist in the stage's rows)
STAGE_COLUMNS = {
    "dart": ["cp_err_rms_mm", "cp_err_max_mm", "zmp_track_rms_20ms_mm", "zmp_margin_min_mm",
             "foot_slip_max_mm", "steps_completed", "ended_standing", "fell", "fall_time_s",
             "qp_solve_median_us", "fallback_count", "rtf"],
    "codegen": ["solver", "test_passed", "test_failed", "max_zmp_diff_m", "c_step_median_us",
                "c_step_p99_us", "c_step_ok_p99_us", "c_unconstrained_median_us",
                "c_static_bytes", "c_heap_allocs_in_step", "closed_loop_same_metrics"],
}
RANK_METRIC = "cp_err_rms_mm"
SMALL_STUDY = 8
TRACE_KEYS = ("t", "xi", "xi_ref", "p", "p_ref", "support_lo", "support_hi")


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_")[:80]


def _schedule_label(value) -> str:
    if isinstance(value, dict):
        return str(value.get("name", "inline"))
    return str(value)


def c_solve_key(rows: list[Row]) -> str | None:
    """The metric holding the C solve time of the codegen stage, if the stage reported one."""
    keys = {k for r in rows if r.stage == "codegen" for k, v in r.metrics.items() if finite(v)}
    for k in ("c_step_median_us", "c_solve_median_us", "c_qp_solve_median_us", "c_solve_us"):
        if k in keys:
            return k
    cands = sorted(k for k in keys if re.match(r"c_.*solve.*us", k))
    return next((k for k in cands if "median" in k), cands[0] if cands else None)


def _survived(row: Row) -> bool:
    m = row.metrics
    return row.status == "ok" and not m.get("diverged") and not m.get("fell")


def push_magnitude(scenario: dict, mass: float) -> float:
    """Sum of the pushes' velocity changes [m/s] (a force counts as force * duration / mass)."""
    total = 0.0
    for p in scenario.get("pushes", []):
        if "dv" in p:
            total += float(sum(v * v for v in p["dv"]) ** 0.5)
        else:
            total += float(sum(v * v for v in p["force"]) ** 0.5) * p["duration"] / mass
    return total


def varying_params(rows: list[Row]) -> list[str]:
    """Design parameters that differ between the designs of the study."""
    seen: dict[str, set] = {}
    for r in rows:
        for k, v in r.params.items():
            if k != "name":
                seen.setdefault(k, set()).add(json.dumps(v, sort_keys=True))
    return sorted(k for k, vals in seen.items() if len(vals) > 1)


def _param_cell(value):
    if isinstance(value, dict):
        return _schedule_label(value) if "rows" in value else json.dumps(value, sort_keys=True)
    return value


def write_csv(rows: list[Row], path: Path) -> Path:
    """Long format: one line per design x stage x scenario, metrics then varying parameters."""
    metric_keys = list(REQUIRED)
    for r in rows:
        for k in r.metrics:
            if k not in metric_keys:
                metric_keys.append(k)
    params = varying_params(rows)
    head = ["design", "stage", "scenario", "status", *metric_keys, *params,
            "error", "job_wall_s", "host", "version", "design_hash", "scenario_hash"]
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(head)
        for r in rows:
            w.writerow([r.design, r.stage, r.scenario, r.status,
                        *[r.metrics.get(k) for k in metric_keys],
                        *[_param_cell(r.params.get(k)) for k in params],
                        r.error or "", r.wall_s, r.host, r.version, r.design_hash,
                        r.scenario_hash])
    return path


def _first_line(text: str | None, limit: int = 160) -> str:
    line = (text or "").strip().splitlines()[0] if (text or "").strip() else ""
    return line if len(line) <= limit else line[: limit - 3] + "..."


def _groups(rows: list[Row]) -> dict[tuple[str, str], list[Row]]:
    out: dict[tuple[str, str], list[Row]] = {}
    for r in rows:
        out.setdefault((r.stage, r.scenario), []).append(r)
    return out


def _rank_key(r: Row):
    v = r.metrics.get(RANK_METRIC)
    lost = bool(r.metrics.get("diverged") or r.metrics.get("fell"))  # a lost walk ranks last
    return (r.status != "ok", lost, not finite(v), v if finite(v) else 0.0, r.design)


def ranked(rows: list[Row]) -> list[Row]:
    """ok rows by increasing CP tracking error (diverged or fallen runs after the others),
    then the failed ones."""
    return sorted(rows, key=_rank_key)


def _schedules(rows: list[Row]):
    from workbench.config import Design

    seen, out = set(), []
    for r in rows:
        if r.design_hash in seen:
            continue
        seen.add(r.design_hash)
        try:
            sched = Design.from_dict(r.params, "report").schedule
        except Exception as err:  # a design the core no longer accepts: say so, go on
            out.append((r, None, f"{type(err).__name__}: {err}"))
            continue
        out.append((r, sched, None))
    return out


def schedule_rows(entries) -> tuple[list[str], list[list]]:
    """The designs' schedule tables side by side: one line a design."""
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


def _figures(rows: list[Row], out_dir: Path, fig_dir: Path, doc: Document) -> None:
    from workbench.study.stages import load_trace

    by_stage: dict[str, list[Row]] = {}
    for r in rows:
        if "trace" in r.artifacts and r.status == "ok":
            by_stage.setdefault(r.stage, []).append(r)
    for stage, srows in by_stage.items():
        designs = list(dict.fromkeys(r.design for r in srows))
        if len(designs) > SMALL_STUDY:
            first = srows[0].scenario
            order = ranked([r for r in srows if r.scenario == first])
            designs = list(dict.fromkeys([order[0].design, order[-1].design]))
            doc.p(f"{len(srows)} traces; shown: the best and the worst design by "
                  f"{RANK_METRIC} in scenario '{first}'.")
        for r in srows:
            if r.design not in designs:
                continue
            path = out_dir / r.artifacts["trace"]
            try:
                trace = load_trace(path)
            except (OSError, ValueError) as err:
                doc.p(f"trace of {r.design} / {r.scenario} unreadable: {err}")
                continue
            if not all(k in trace for k in TRACE_KEYS):
                continue
            m = r.metrics
            title = (f"{r.design} / {stage} / {r.scenario}: CP error rms "
                     f"{m.get('cp_err_rms_mm', float('nan')):.2f} mm, max "
                     f"{m.get('cp_err_max_mm', float('nan')):.2f} mm")
            png = fig_dir / f"cpzmp_{_slug(stage)}_{_slug(r.design)}_{_slug(r.scenario)}.png"
            cp_zmp_figure(trace, title, png)
            doc.img(png, f"CP (left) and ZMP (right) of {r.design}, {stage}, {r.scenario}")
            if stage == "dart" and len(trace.get("solve_t", ())) > 1:
                png = fig_dir / f"qp_{_slug(stage)}_{_slug(r.design)}_{_slug(r.scenario)}.png"
                try:
                    from workbench.config import Design

                    horizon = Design.from_dict(r.params).schedule.horizon
                except Exception:  # noqa: BLE001 - the figure estimates it from the trace
                    horizon = None
                qp_solution_figure(trace, f"{r.design} / {stage} / {r.scenario}: QP solutions",
                                   png, horizon)
                doc.img(png, f"Solutions of the QP over time (Figs. 11-12) of {r.design}, "
                             f"{stage}, {r.scenario}")


def _pareto(rows: list[Row], fig_dir: Path, doc: Document) -> None:
    nominal = [r for r in rows if r.status == "ok" and finite(r.metrics.get(RANK_METRIC))]
    series: dict[str, list] = {}
    for r in nominal:
        nv = r.metrics.get("n_vars_per_axis", r.metrics.get("n_vars"))
        if finite(nv):
            series.setdefault(f"{r.stage}/{r.scenario}", []).append(
                (nv, r.metrics[RANK_METRIC], r.design))
    if series:
        png = pareto_figure(series, "decision variables per axis", "CP error rms [mm]",
                            fig_dir / "pareto_nvars.png")
        doc.img(png, "CP tracking error against the number of decision variables per axis "
                     "(lines: Pareto fronts)")
    key = c_solve_key(rows)
    if key:
        c_time = {r.design_hash: r.metrics[key] for r in rows
                  if r.stage == "codegen" and r.status == "ok" and finite(r.metrics.get(key))}
        series = {}
        for r in nominal:
            if r.stage != "codegen" and r.design_hash in c_time:
                series.setdefault(f"{r.stage}/{r.scenario}", []).append(
                    (c_time[r.design_hash], r.metrics[RANK_METRIC], r.design))
        if series:
            png = pareto_figure(series, f"C solve time [us] ({key})", "CP error rms [mm]",
                                fig_dir / "pareto_c_time.png", logx=True)
            doc.img(png, "CP tracking error against the C solve time of the generated code")


def push_direction(scenario_params: dict) -> str:
    """The direction of a scenario's first push: "+y", "-y", "+x" or "-x" (dominant axis)."""
    p = scenario_params["pushes"][0]
    v = p.get("dv") or p.get("force")
    ax = 1 if abs(v[1]) >= abs(v[0]) else 0
    return ("+" if v[ax] >= 0 else "-") + "xy"[ax]


def push_boundaries(rows: list[Row]) -> dict[str, dict[str, tuple]]:
    """Per stage (with >= 2 pushed scenarios) and design: (boundary [m/s], first failure or None).

    The boundary is the largest push survived together with every smaller push tried. Pushes in
    several directions give one entry per stage and direction, keyed "stage +y", "stage +x"...
    """
    out: dict[str, dict[str, tuple]] = {}
    for stage, srows in _groups_by_stage(rows).items():
        pushed = [r for r in srows if r.scenario_params.get("pushes")]
        directions = sorted({push_direction(r.scenario_params) for r in pushed})
        for direction in directions:
            drows_all = [r for r in pushed if push_direction(r.scenario_params) == direction]
            if len({r.scenario for r in drows_all}) < 2:
                continue
            key = stage if len(directions) == 1 else f"{stage} {direction}"
            out[key] = {}
            for design in dict.fromkeys(r.design for r in drows_all):
                drows = [r for r in drows_all if r.design == design]
                mass = float(drows[0].params.get("model.mass") or 60.0)
                tried = sorted(((push_magnitude(r.scenario_params, mass), _survived(r), r)
                                for r in drows), key=lambda x: x[0])
                boundary, first_fail = 0.0, None
                for mag, ok, r in tried:
                    if not ok:
                        first_fail = (mag, r)
                        break
                    boundary = mag
                out[key][design] = (boundary, first_fail)
    return out


def _push_boundary(rows: list[Row], fig_dir: Path, doc: Document) -> None:
    bounds = push_boundaries(rows)
    for stage, by_design in bounds.items():
        lines = []
        for design, (boundary, first_fail) in by_design.items():
            lines.append([design, round(boundary, 4),
                          round(first_fail[0], 4) if first_fail else "none tried",
                          (_first_line(first_fail[1].error) or "diverged or fell")
                          if first_fail else ""])
        lines.sort(key=lambda x: -x[1])
        doc.h(2, f"Push boundary ({stage})")
        doc.p("Largest push (velocity change [m/s]) survived together with every smaller push "
              "tried (ok, not diverged, not fallen).")
        doc.table(["design", "boundary [m/s]", "first failure [m/s]", "reason"], lines)
    if bounds:
        png = push_boundary_figure({k: {d: b[0] for d, b in v.items()} for k, v in bounds.items()},
                                   fig_dir / "push_boundary.png")
        doc.img(png, "Push boundary of each design, per stage and push direction")


def _search(rows: list[Row], search: dict, doc: Document) -> None:
    """Schedule search: the winner of each variable budget, next to the reference tables."""
    from workbench.config.schedule import load_schedule

    doc.h(2, "Schedule search")
    metric, scenario = search["minimise"], search["scenario"]
    nominal = [r for r in rows if r.stage == "nominal"]
    budgets: dict[int, list[Row]] = {}
    for r in nominal:
        if r.scenario == scenario and r.status == "ok" and finite(r.metrics.get(metric)):
            budgets.setdefault(int(r.metrics.get("n_vars_per_axis", 0)), []).append(r)
    bounds = push_boundaries(nominal).get("nominal", {}) if search["push_boundary"] else {}
    winners, lines = [], []
    for n, brows in sorted(budgets.items()):
        best = min(brows, key=lambda r: r.metrics[metric])
        winners.append(best)
        line = [n, len(brows), best.design, best.metrics[metric]]
        if bounds:
            cands = [r for r in brows if r.design in bounds]
            top = max(cands, key=lambda r: (bounds[r.design][0], -r.metrics[metric]))
            line += [top.design, bounds[top.design][0]]
            if top not in winners:
                winners.append(top)
        lines.append(line)
    doc.p(f"Every candidate of the study is a point of the search; the winner of each budget "
          f"(decision variables per axis) minimises {metric} in scenario '{scenario}'"
          + (", and the push-boundary winner maximises the push boundary" if bounds else "")
          + ".")
    head = ["vars/axis", "candidates", f"best by {metric}", metric]
    if bounds:
        head += ["best by push boundary", "boundary [m/s]"]
    doc.table(head, lines)
    refs = []
    by_rows = {}
    for r, sched, _ in _schedules([r for r in nominal if r.scenario == scenario]):
        if sched is not None:
            by_rows.setdefault(repr(sched.to_dict()["rows"]), r)
    for ref in search["references"]:
        rows_key = repr(load_schedule(ref, "report").to_dict()["rows"])
        match = [by_rows[rows_key]] if rows_key in by_rows else []
        refs.append(match[0] if match else None)
        if not match:
            doc.p(f"Reference {ref} was not run in this study.")
    shown = winners + [r for r in refs if r is not None and r not in winners]
    doc.p("The winners' tables next to the references (" + ", ".join(
        f"{ref} = {r.design}" for ref, r in zip(search["references"], refs) if r is not None)
          + "), with their metrics:")
    headers, table = schedule_rows(_schedules(shown))
    extra = [metric] + (["push boundary [m/s]"] if bounds else [])
    for line, r in zip(table, shown):
        line.append(r.metrics.get(metric))
        if bounds:
            line.append(bounds.get(r.design, (None,))[0])
    doc.table(headers + extra, table)


def _groups_by_stage(rows: list[Row]) -> dict[str, list[Row]]:
    out: dict[str, list[Row]] = {}
    for r in rows:
        out.setdefault(r.stage, []).append(r)
    return out


def _rank_tables(rows: list[Row], doc: Document) -> None:
    for (stage, scenario), grows in _groups(rows).items():
        cols = [c for c in STAGE_COLUMNS.get(stage, RANK_COLUMNS)
                if any(c in r.metrics for r in grows)]
        if not cols:
            cols = sorted({k for r in grows for k, v in r.metrics.items() if finite(v)})[:10]
        doc.h(3, f"stage {stage}, scenario {scenario}")
        lines = []
        for i, r in enumerate(ranked(grows), 1):
            lines.append([i if r.status == "ok" else "-", r.design, r.status,
                          *[r.metrics.get(c) for c in cols]])
        doc.table(["rank", "design", "status", *cols], lines)


def build_document(store: Store, out_dir: Path, fig_dir: Path) -> tuple[Document, list[Row]]:
    """The report document and the rows it covers (those of the latest run's job list)."""
    meta = {k: store.get_meta(k) for k in ("study_name", "study_path", "study_text", "jobs",
                                           "machine", "executor", "version", "timeout_s",
                                           "search")}
    jobs = meta["jobs"] or []
    rows = store.rows([tuple(j[:3]) for j in jobs]) if jobs else store.rows()
    doc = Document(f"Study {meta['study_name']}")
    ok = sum(r.status == "ok" for r in rows)
    missing = len(jobs) - len(rows)
    n_designs = len({r.design_hash for r in rows})
    doc.p(f"{len(rows)} results ({ok} ok, {len(rows) - ok} failed"
          + (f", {missing} not run yet" if missing > 0 else "")
          + f") of {n_designs} designs; generated {time.strftime('%Y-%m-%d %H:%M:%S')} "
          f"from {store.path.name}.")

    doc.h(2, "Ranked metrics")
    doc.p(f"Ranked by {RANK_METRIC} (RMS CP tracking error); lengths in mm, times in us.")
    _rank_tables(rows, doc)

    failures = [r for r in rows if r.status != "ok"]
    doc.h(2, "Failures")
    if failures:
        doc.table(["design", "stage", "scenario", "reason"],
                  [[r.design, r.stage, r.scenario, _first_line(r.error)] for r in failures])
    else:
        doc.p("None.")

    doc.h(2, "Schedule tables")
    headers, lines = schedule_rows(_schedules(rows))
    doc.table(headers, lines)
    _push_boundary(rows, fig_dir, doc)
    if meta["search"]:
        _search(rows, meta["search"], doc)

    doc.h(2, "Pareto figures")
    _pareto(rows, fig_dir, doc)
    doc.h(2, "CP and ZMP")
    _figures(rows, out_dir, fig_dir, doc)

    doc.h(2, "Study spec")
    doc.p(f"File: {meta['study_path']}")
    doc.code(meta["study_text"] or "")

    doc.h(2, "Machine")
    machine = dict(meta["machine"] or {})
    machine["executor"] = meta["executor"]
    machine["project version"] = meta["version"]
    machine["per-design timeout [s]"] = meta["timeout_s"]
    hosts = sorted({r.host for r in rows if r.host})
    machine["result hosts"] = ", ".join(hosts)
    walls = [r.wall_s for r in rows if finite(r.wall_s)]
    machine["design compute, sum of wall times [s]"] = round(sum(walls), 2)
    starts = [r.started_at for r in rows if finite(r.started_at)]
    ends = [r.finished_at for r in rows if finite(r.finished_at)]
    if starts and ends:
        machine["first start .. last finish [s]"] = round(max(ends) - min(starts), 2)
    doc.table(["item", "value"], [[k, v] for k, v in machine.items()])
    doc.p("Timings (QP solve times, wall times) were measured on this machine while it may "
          "have been shared; compare them within one report, not across reports.")
    return doc, rows


def write_report(out_dir: str | Path) -> list[str]:
    """Write report.md, report.html, results.csv and figures/ in a study output directory."""
    out_dir = Path(out_dir)
    with Store(out_dir, create=False) as store:
        fig_dir = out_dir / "figures"
        if fig_dir.exists():
            shutil.rmtree(fig_dir)
        fig_dir.mkdir()
        doc, rows = build_document(store, out_dir, fig_dir)
    csv_path = write_csv(rows, out_dir / "results.csv")
    md = out_dir / "report.md"
    md.write_text(to_markdown(doc, out_dir))
    page = out_dir / "report.html"
    page.write_text(to_html(doc))
    return [str(md), str(page), str(csv_path)]
