"""The step-adaptation sections of a report: the push boundary against the push time per adapt
mode, and top views of the footprints planned against executed for the largest push each
design survives.

What to draw comes from `analysis` (`boundary_over_time`, `footprint_views`); this module reads
the traces those name and turns them into figure panels (`footprint_panel`). A design that
adapts its steps stores the footprints it planned and executed in its trace (`feet_plan`,
`feet_exec`, `touchdown_plan`, `touchdown_exec`, see `workbench.mpc.adapt_controller`); a fixed
design executes its planned walk, rebuilt here from the row's parameters.
"""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path

import numpy as np

from workbench.config import Design
from workbench.report import analysis as an
from workbench.report.document import Document
from workbench.report.figures import DIRECTIONS, boundary_time_figure, footprints_figure
from workbench.study.store import Row
from workbench.study.traces import TRACE_ARTIFACT, load_trace


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_")[:80]


def _file_direction(direction: str) -> str:
    """"+y" -> "py", "-x" -> "mx" (file names)."""
    return direction.replace("+", "p").replace("-", "m")


def boundary_time(rows: list[Row], fig_dir: Path, doc: Document) -> list[Path]:
    """The boundary-against-push-time figure of each stage with boundaries at >= 2 push times,
    with a paragraph saying how to read it; nothing for the other studies."""
    data = an.boundary_over_time(rows)
    if not data:
        return []
    styles = an.design_styles(rows)
    out = []
    doc.h(2, "Push boundary against push time")
    coloured = ("the designs' mpc.adapt (colour; line style and marker: the other parameters "
                "that vary)") if any(v for v, _ in styles.values()) else "design"
    doc.p(f"The push boundary of each design at each push time, one panel per push direction, "
          f"by {coloured}; a triangle marked >= is a boundary at the top of the pushes tried "
          "(every push of that group survived: the true boundary is at least this), a triangle "
          "down marked < x one below the smallest push x tried (it already failed). A push "
          "counts as survived when physics allowed it: no divergence on the CP model (its "
          "plant applies only a ZMP on the soles in contact), no fall in DART; a run whose "
          "commanded ZMP left the support keeps its flag in the tables.")
    for stage, by_dir in data.items():
        png = boundary_time_figure(by_dir, styles, f"push boundary against push time ({stage})",
                                   fig_dir / f"boundary_time_{_slug(stage)}.png")
        doc.img(png, f"Push boundary [m/s] against push time [s] per direction ({stage})")
        out.append(png)
    return out


def _push_jump(row: Row, design: Design) -> tuple[float, np.ndarray]:
    """The first push's time [s] and the CP jump it causes [m] (velocity change / omega)."""
    p = row.scenario_params["pushes"][0]
    if "dv" in p:
        dv = np.asarray(p["dv"], float)
    else:
        dv = np.asarray(p["force"], float)[:2] * p["duration"] / design.model.mass
    return float(p["t"]), dv[:2] / design.omega


def footprint_panel(e: an.Boundary, trace: dict) -> dict:
    """The top-view panel (`figures.footprints_figure`) of a push boundary's largest push
    survived: footprints planned and executed (from the trace of an adapting design, else the
    design's walk, executed as planned), their rectangles, the CP and ZMP paths and the push."""
    r = e.largest
    design = Design.from_dict(r.params, "report")
    walk = design.make_walk()
    plan = np.asarray(trace.get("feet_plan", walk.centers()), float)
    exe = np.asarray(trace.get("feet_exec", plan), float)
    n = len(walk.footprints)
    td_walk = np.array([walk.touchdown(f) for f in range(n)])
    td_plan = np.asarray(trace.get("touchdown_plan", td_walk), float)
    td_exec = np.asarray(trace.get("touchdown_exec", td_plan), float)

    def corners(centres):
        return np.array([replace(fp, x=float(c[0]), y=float(c[1]))
                         .corners(walk.foot_length, walk.foot_width)
                         for c, fp in zip(centres, walk.footprints)])

    t_push, jump = _push_jump(r, design)
    t = np.asarray(trace["t"])
    i = max(int(np.searchsorted(t, t_push - 1e-9)) - 1, 0)  # the last sample before the push
    top = ">= " if e.at_top else ""
    return {"title": f"{e.design}, push at {e.t:g} s: {top}{e.boundary:g} m/s",
            "plan": plan, "exec": exe, "corners_plan": corners(plan), "corners_exec": corners(exe),
            "sides": [fp.side for fp in walk.footprints], "td_plan": td_plan, "td_exec": td_exec,
            "xi": np.asarray(trace["xi"]), "p": np.asarray(trace["p"]),
            "push": (np.asarray(trace["xi"])[i], jump),
            "note": f"{r.scenario}" + ("" if "feet_exec" in trace else " (fixed footprints)")}


def footprint_views(rows: list[Row], out_dir: Path, fig_dir: Path, doc: Document) -> list[Path]:
    """One top-view figure per stage and push direction of the studies where some design adapts
    its steps: a row of panels a design, a column a push time."""
    views = an.footprint_views(rows, TRACE_ARTIFACT)
    if not views:
        return []
    doc.h(2, "Footprints, planned against executed")
    doc.p("Top view of the walk of each design for the largest push it survives at each push "
          "time (with every smaller push of that group): planned footprints dashed, executed "
          "ones filled (left foot blue, right red; a moved footprint is labelled with its "
          "distance from the plan and the change of its touchdown time), the CP path (green), "
          "the ZMP (grey) and the push as the CP jump it causes (magenta, dv / omega).")
    out = []
    for (stage, direction), entries in views.items():
        designs = list(dict.fromkeys(e.design for e in entries))
        times = sorted({e.t for e in entries})
        grid: list[list[dict | None]] = [[None] * len(times) for _ in designs]
        for e in entries:
            cell = {"title": f"{e.design}, push at {e.t:g} s", "note": "no push survived"
                    + (f" ({e.text} m/s)" if e.at_bottom else "")}
            if e.largest is not None:
                try:
                    trace = load_trace(out_dir / e.largest.artifacts[TRACE_ARTIFACT])
                    cell = footprint_panel(e, trace)
                except (OSError, ValueError, KeyError) as err:
                    cell["note"] = f"trace unreadable: {err}"
            grid[designs.index(e.design)][times.index(e.t)] = cell
        name = DIRECTIONS.get(direction, direction)
        if not any(c is not None and "plan" in c for r in grid for c in r):
            doc.p(f"Push {name} ({stage}): no trace to draw ("
                  + "; ".join(f"{c['title']}: {c['note']}" for r in grid for c in r if c) + ").")
            continue
        file = f"footprints_{_slug(stage)}_{_file_direction(direction)}.png"
        png = footprints_figure(grid, f"footprints for the largest push survived, push {name} "
                                      f"({stage})", fig_dir / file)
        doc.img(png, f"Footprints planned (dashed) against executed (filled), push {name}, "
                     f"{stage}: the largest push each design survives at each push time")
        out.append(png)
    return out
