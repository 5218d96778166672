"""What a report says about a study, as pure functions of its stored rows (`workbench.study.Row`).

Rankings, the parameters that vary, push boundaries, the schedule-search winners, Pareto
series and fronts, and which traces to draw. No files, no figures, no formatting: `build`
assembles the document from these, `figures` draws them.
"""

from __future__ import annotations

import json
import logging
import math
import re
from dataclasses import dataclass, replace
from pathlib import Path

from workbench.config import KEYS, Design, Schedule, load_schedule
from workbench.errors import WorkbenchError
from workbench.study.store import Row

log = logging.getLogger(__name__)

#: the metric the ranked tables and the figure selection order designs by (lower is better)
RANK_METRIC = "cp_err_rms_mm"
#: the codegen stage's C time per step [us] (median of `make bench`, see docs/results.md),
#: the x axis of the C-time Pareto figure
C_STEP_METRIC = "c_step_median_us"
#: columns of the ranked tables of a stage not listed in STAGE_COLUMNS
RANK_COLUMNS = ["cp_err_rms_mm", "cp_err_max_mm", "zmp_violation_max_mm", "zmp_rate_rms",
                "n_vars_per_axis", "horizon_s", "qp_solve_median_us", "infeasible_count",
                "fallback_count", "diverged", "fell"]
#: per stage, the columns of its ranked tables (those present in the stage's rows)
STAGE_COLUMNS = {
    "dart": ["cp_err_rms_mm", "cp_err_max_mm", "zmp_track_rms_20ms_mm", "zmp_margin_min_mm",
             "foot_slip_max_mm", "steps_completed", "ended_standing", "fell", "fall_time_s",
             "qp_solve_median_us", "fallback_count", "rtf"],
    "codegen": ["solver", "test_passed", "test_failed", "max_zmp_diff_m", C_STEP_METRIC,
                "c_step_p99_us", "c_step_ok_p99_us", "c_unconstrained_median_us",
                "c_static_bytes", "c_heap_allocs_in_step", "closed_loop_same_metrics"],
}
#: above this many designs with traces in a stage, only the best and the worst are drawn
SMALL_STUDY = 8
#: the mass [kg] that converts a push force when a design does not give model.mass
DEFAULT_MASS = KEYS["model.mass"][0]


def finite(v) -> bool:
    """Whether v is a finite number (not a bool, not None, not NaN)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


# --- flags: runs that are not a clean result ---------------------------------------------------
#: a run whose commanded ZMP left the true support polygon by more than this [mm] "left the
#: support" (`zmp_violation_max_mm`; docs/results.md, "Flags")
SUPPORT_TOL_MM = 1.0
#: the flags a run can carry, in the order they are shown
FLAGS = ("diverged", "fell", "left support")
#: what a dart run's `fall_reason` means (`workbench.sim.fullbody.monitor`)
FALL_REASONS = {
    "torso_tilt": "the torso or the base tilted past the fall limit",
    "lost_contact": "the support feet carried too little of the weight for too long",
    "com_height": "the COM dropped below the fall height",
    "blowup": "the state blew up (joint or COM speed)",
    "nan": "the simulation state became NaN",
}


def flags(row: Row) -> list[str]:
    """The flags of a run (`FLAGS`): the CP diverged (CP model), the robot fell (DART), or the
    commanded ZMP left the true support by more than `SUPPORT_TOL_MM`. A run with a flag is
    not a survival (push boundaries), ranks after the others and is left out of the Pareto
    sets and figures. A failed job has no flags (it has no result)."""
    if not row.ok:
        return []
    m = row.metrics
    out = []
    if m.get("diverged"):
        out.append("diverged")
    if m.get("fell"):
        out.append("fell")
    if finite(m.get("zmp_violation_max_mm")) and m["zmp_violation_max_mm"] > SUPPORT_TOL_MM:
        out.append("left support")
    return out


def flagged(row: Row) -> bool:
    """Whether a run carries a flag (`flags`)."""
    return bool(flags(row))


def clean(row: Row, metric: str | None = None) -> bool:
    """The job ran, the run carries no flag and (given) `metric` is a finite number: a point
    of a Pareto set or figure, a candidate of a ranking question."""
    return row.ok and not flagged(row) and (metric is None or finite(row.metrics.get(metric)))


def _s(v) -> str:
    return f"{v:.3g}"


def outcome(row: Row) -> tuple[str, str]:
    """(what happened, why) of one run, in words: ("survived", "walked to its end and stands")
    / ("fell at 1.43 s", "torso_tilt: the torso ...") / ("diverged at 2.31 s", ...) / ("left
    the support", "the commanded ZMP was 151 mm outside ...") / ("failed", the error)."""
    m = row.metrics
    if not row.ok:
        line = (row.error or "").strip().splitlines()
        return "failed", (line[0] if line else "the job failed")[:160]
    f = flags(row)
    notes = []
    if "left support" in f:
        sat = m.get("zmp_saturated_s")
        notes.append(f"the commanded ZMP left the true support by {_s(m['zmp_violation_max_mm'])} "
                     f"mm (more than {SUPPORT_TOL_MM:g} mm)"
                     + (f", the applied ZMP was saturated for {_s(sat)} s" if finite(sat)
                        and sat > 0 else ""))
    if "fell" in f:
        t, reason = m.get("fall_time_s"), str(m.get("fall_reason") or "")
        what = f"fell at {t:.2f} s" if finite(t) else "fell"
        why = (f"{reason}: {FALL_REASONS[reason]}" if reason in FALL_REASONS
               else reason or "fall reason not stored")
        return what, "; ".join([why] + notes)
    if "diverged" in f:
        t = m.get("sim_time_s")
        what = f"diverged at {t:.2f} s" if finite(t) else "diverged"
        err = m.get("cp_err_max_mm")
        why = ("the CP left its reference by more than sim.diverge_m"
               + (f" ({_s(err)} mm)" if finite(err) else ""))
        return what, "; ".join([why] + notes)
    if notes:
        return "left the support", "; ".join(notes)
    if m.get("ended_standing") is False:
        done, n = m.get("steps_completed"), m.get("n_steps")
        return "survived", ("did not fall, but did not end standing"
                            + (f" ({done} of {n} steps)" if finite(done) and finite(n) else ""))
    t = m.get("sim_time_s")
    return "survived", ("no divergence, no fall" + (f" over {t:.2f} s" if finite(t) else "")
                        + (", ends standing" if m.get("ended_standing") else ""))


def flag_text(row: Row) -> str:
    """The flags of a run as a table cell: "" (none), "diverged at 2.31 s", "fell at 1.43 s
    (torso_tilt)", "left support (151 mm)", joined by "; "."""
    m, out = row.metrics, []
    for f in flags(row):
        if f == "diverged":
            t = m.get("sim_time_s")
            out.append(f"diverged at {t:.2f} s" if finite(t) else "diverged")
        elif f == "fell":
            t, reason = m.get("fall_time_s"), m.get("fall_reason")
            out.append((f"fell at {t:.2f} s" if finite(t) else "fell")
                       + (f" ({reason})" if reason else ""))
        else:
            out.append(f"left support ({_s(m['zmp_violation_max_mm'])} mm)")
    return "; ".join(out)


# --- resolution: differences that are ties ----------------------------------------------------
#: unit -> (absolute, relative) resolution of a metric: two values are a tie when they differ by
#: no more than the larger of the two (docs/results.md, "Ties"). Millimetres: the 0.01 mm the
#: report shows, or 0.1 %; m/s (ZMP rate, push): 0.001 m/s or 0.1 %; timings (us): 0.1 us or
#: 5 % (wall-clock medians on a shared machine vary by a few percent between runs); counts:
#: exact
RESOLUTION = {"mm": (0.01, 1e-3), "m/s": (1e-3, 1e-3), "us": (0.1, 0.05), "s": (1e-3, 1e-3),
              "m": (1e-6, 1e-3), "count": (0.5, 0.0), "": (1e-9, 1e-3)}
#: metrics whose resolution is not their unit's
METRIC_RESOLUTION = {"push_boundary": (1e-9, 1e-9)}  # rungs of a ladder: equal or not


def resolution(metric: str) -> tuple[float, float]:
    """(absolute, relative) resolution of a metric (`RESOLUTION` by its unit)."""
    from workbench.report.units import column

    if metric in METRIC_RESOLUTION:
        return METRIC_RESOLUTION[metric]
    return RESOLUTION.get(column(metric).unit, RESOLUTION[""])


def tol(metric: str, a: float, b: float) -> float:
    """The largest difference of a and b that is a tie for `metric`."""
    absolute, rel = resolution(metric)
    return max(absolute, rel * max(abs(a), abs(b)))


def same(metric: str, a: float, b: float) -> bool:
    """Whether a and b are equal within the metric's resolution (a tie)."""
    return abs(a - b) <= tol(metric, a, b)


# --- robots: a study with a robot axis ---------------------------------------------------------
def robot_of(row: Row) -> str | None:
    """The robot of a row's design: the stem of its ``robot.model`` ("talos" for
    "models/talos.toml"), None for a design that names none."""
    model = row.params.get("robot.model")
    return Path(str(model)).stem if model else None


def robots(rows: list[Row]) -> list[str]:
    """The robots the rows' designs name, in order of first appearance (a study has a robot
    axis when there are two or more)."""
    return list(dict.fromkeys(rb for r in rows if (rb := robot_of(r)) is not None))


def robot_keys(rows: list[Row]) -> set[str]:
    """The design parameters the robot fixes: one value among the rows of each robot, and not
    the same value for every robot (``robot.model``, the robot's numbers, and any axis zipped
    with the robot, like a stride per robot). Empty without a robot axis."""
    per: dict[str, dict[str, set]] = {}
    for r in rows:
        rb = robot_of(r)
        if rb is None:
            continue
        for k, v in r.params.items():
            if k != "name":
                per.setdefault(k, {}).setdefault(rb, set()).add(json.dumps(v, sort_keys=True))
    n = len(robots(rows))
    if n < 2:
        return set()
    return {k for k, by in per.items() if len(by) == n and all(len(v) == 1 for v in by.values())
            and len(set().union(*by.values())) > 1}


def across_robots(row: Row, keys: set[str]) -> tuple[str, str]:
    """(identity, label) of a row's design with the robot taken out: the identity is its
    parameters but the robot's `keys` (the same design on another robot has the same), the
    label its name without the sweep labels of those keys ("C[model=talos,stride=0.2]" ->
    "C")."""
    ident = json.dumps({k: v for k, v in row.params.items() if k != "name" and k not in keys},
                       sort_keys=True)
    short = {k.split(".")[-1] for k in keys}
    label = row.design
    m = re.fullmatch(r"(.*?)\[(.*)\]", row.design)
    if m:
        kept = [p for p in m.group(2).split(",") if p.split("=", 1)[0] not in short]
        label = m.group(1) + (f"[{','.join(kept)}]" if kept else "") if m.group(1) else \
            ",".join(kept) or row.design
    return ident, label


# --- rankings and tables ----------------------------------------------------------------------
def groups(rows: list[Row]) -> dict[tuple[str, str], list[Row]]:
    """Rows by (stage, scenario), in order of first appearance."""
    out: dict[tuple[str, str], list[Row]] = {}
    for r in rows:
        out.setdefault((r.stage, r.scenario), []).append(r)
    return out


def by_stage(rows: list[Row]) -> dict[str, list[Row]]:
    """Rows by stage, in order of first appearance."""
    out: dict[str, list[Row]] = {}
    for r in rows:
        out.setdefault(r.stage, []).append(r)
    return out


def _rank_key(r: Row):
    v = r.metrics.get(RANK_METRIC)
    lost = flagged(r)  # a lost walk (or one that left the support) ranks last
    return (not r.ok, lost, not finite(v), v if finite(v) else 0.0, r.design)


def ranked(rows: list[Row]) -> list[Row]:
    """ok rows by increasing CP tracking error (flagged runs, `flags`, after the others), then
    the failed ones."""
    return sorted(rows, key=_rank_key)


def rank_columns(stage: str, rows: list[Row]) -> list[str]:
    """The metric columns of a stage's ranked table: the stage's list, those present; else the
    first ten finite metrics by name."""
    cols = [c for c in STAGE_COLUMNS.get(stage, RANK_COLUMNS) if any(c in r.metrics for r in rows)]
    return cols or sorted({k for r in rows for k, v in r.metrics.items() if finite(v)})[:10]


def varying_params(rows: list[Row]) -> list[str]:
    """Design parameters that differ between the designs of the study."""
    seen: dict[str, set] = {}
    for r in rows:
        for k, v in r.params.items():
            if k != "name":
                seen.setdefault(k, set()).add(json.dumps(v, sort_keys=True))
    return sorted(k for k, vals in seen.items() if len(vals) > 1)


def schedules(rows: list[Row]) -> list[tuple[Row, Schedule | None, str | None]]:
    """One entry a design (first row of each): (row, its resolved schedule, None), or
    (row, None, reason) for a design the current code no longer accepts."""
    seen, out = set(), []
    for r in rows:
        if r.design_hash in seen:
            continue
        seen.add(r.design_hash)
        try:
            sched = Design.from_dict(r.params, "report").schedule
        except WorkbenchError as err:  # a design the core no longer accepts: the table says so
            out.append((r, None, f"{type(err).__name__}: {err}"))
            continue
        out.append((r, sched, None))
    return out


# --- push boundaries --------------------------------------------------------------------------
def physical_plant(row: Row) -> bool:
    """Whether the run's plant applied only a ZMP physics allows: DART (contact forces), or the
    CP model that projects the commanded ZMP onto the true support (its rows carry
    ``zmp_saturated_s``). Rows of the older CP-model plant applied the commanded ZMP as it was."""
    return row.stage != "nominal" or "zmp_saturated_s" in row.metrics


def survived(row: Row) -> bool:
    """Physics allowed the run: it neither diverged nor fell. On a physical plant
    (`physical_plant`) a commanded ZMP off the support was applied on the support's edge, so the
    run is a recovery with its "left support" flag (it still wins no ranking and is no Pareto
    point); on the older CP-model plant that applied it as it was, it is no survival."""
    if not row.ok:
        return False
    f = flags(row)
    if "diverged" in f or "fell" in f:
        return False
    return physical_plant(row) or "left support" not in f


def push_magnitude(scenario: dict, mass: float) -> float:
    """Sum of the pushes' velocity changes [m/s] (a force counts as force * duration / mass)."""
    total = 0.0
    for p in scenario.get("pushes", []):
        if "dv" in p:
            total += float(sum(v * v for v in p["dv"]) ** 0.5)
        else:
            total += float(sum(v * v for v in p["force"]) ** 0.5) * p["duration"] / mass
    return total


def push_direction(scenario_params: dict) -> str:
    """The direction of a scenario's first push: "+y", "-y", "+x" or "-x" (dominant axis)."""
    p = scenario_params["pushes"][0]
    v = p.get("dv") or p.get("force")
    ax = 1 if abs(v[1]) >= abs(v[0]) else 0
    return ("+" if v[ax] >= 0 else "-") + "xy"[ax]


def push_time(scenario_params: dict) -> float:
    """The time of a scenario's first push [s]."""
    return float(scenario_params["pushes"][0]["t"])


def _boundary_rows(rows: list[Row]) -> tuple[float, tuple[float, Row] | None, Row | None]:
    """Largest push [m/s] survived with every smaller one, the first failure (size, row) and
    the row of that largest push survived (None when the smallest push already failed)."""
    mass = float(rows[0].params.get("model.mass") or DEFAULT_MASS)
    tried = sorted(((push_magnitude(r.scenario_params, mass), survived(r), r) for r in rows),
                   key=lambda x: x[0])
    boundary, last = 0.0, None
    for mag, ok, r in tried:
        if not ok:
            return boundary, (mag, r), last
        boundary, last = mag, r
    return boundary, None, last


@dataclass(frozen=True)
class Boundary:
    """The push boundary of one design in one push group (stage, direction, push time)."""

    key: str  # the group's key in `push_boundaries` ("stage +y at 2.3 s")
    stage: str
    direction: str  # "+y", "-y", "+x" or "-x"
    t: float  # push time [s]
    design: str
    boundary: float  # [m/s]
    first_fail: tuple[float, Row] | None  # (push [m/s], row) of the first failure
    largest: Row | None  # the row of the largest push survived (None: none survived)

    @property
    def at_top(self) -> bool:
        """The design survived every push tried: the boundary is at least this (">=")."""
        return self.first_fail is None and self.largest is not None

    @property
    def at_bottom(self) -> bool:
        """The smallest push tried already failed: the boundary is below it ("<")."""
        return self.largest is None and self.first_fail is not None

    @property
    def text(self) -> str:
        """The boundary as the ladder bounds it [m/s]: ">= 1.2" at its top, "< 0.1" at its
        bottom (the smallest push tried), else the largest push survived ("0.4")."""
        return ladder_text(self.boundary, self.at_top, self.first_fail[0] if self.at_bottom
                           else None)


def boundary_text(bound: tuple | None) -> str | None:
    """`ladder_text` of a `push_boundaries` value (boundary, first failure or None); None for
    None. Every push tried survived: ">= boundary"; the smallest failed (boundary 0): "< it"."""
    if bound is None:
        return None
    b, fail = bound
    return ladder_text(b, fail is None, fail[0] if fail is not None and b == 0.0 else None)


def ladder_text(boundary: float, at_top: bool, bottom: float | None = None,
                unit: str = "") -> str:
    """">= top", "< bottom" or the boundary, to 3 significant digits (`Boundary.text`)."""
    u = f" {unit}" if unit else ""
    if bottom is not None:
        return f"< {bottom:.3g}{u}"
    return (">= " if at_top else "") + f"{boundary:.3g}{u}"


def boundary_entries(rows: list[Row]) -> list[Boundary]:
    """Every push boundary of the study, one entry per stage, push direction, push time and
    design (stages with >= 2 pushed scenarios in a group), in the order of `push_boundaries`."""
    out = []
    for stage, srows in by_stage(rows).items():
        pushed = [r for r in srows if r.scenario_params.get("pushes")]
        groups = sorted({(push_direction(r.scenario_params), push_time(r.scenario_params))
                         for r in pushed}, key=lambda g: (g[1], g[0]))
        directions = {g[0] for g in groups}
        several_times = len({g[1] for g in groups}) > 1
        for direction, t in groups:
            drows = [r for r in pushed if push_direction(r.scenario_params) == direction
                     and push_time(r.scenario_params) == t]
            if len({r.scenario for r in drows}) < 2:
                continue
            key = stage if len(directions) == 1 else f"{stage} {direction}"
            if several_times:  # pushes at several times of the step cycle: one entry each
                key += f" at {t:g} s"
            for design in dict.fromkeys(r.design for r in drows):
                b, fail, last = _boundary_rows([r for r in drows if r.design == design])
                out.append(Boundary(key, stage, direction, t, design, b, fail, last))
    return out


def push_boundaries(rows: list[Row]) -> dict[str, dict[str, tuple]]:
    """Per stage (with >= 2 pushed scenarios) and design: (boundary [m/s], first failure or None).

    The boundary is the largest push survived together with every smaller push tried; the first
    failure is (push [m/s], row). Pushes in several directions give one entry per stage and
    direction, keyed "stage +y", "stage +x"...; pushes at several times one per time too
    ("stage +y at 2.3 s"). `boundary_entries` has the same with the stage, direction and time
    as fields.
    """
    out: dict[str, dict[str, tuple]] = {}
    for e in boundary_entries(rows):
        out.setdefault(e.key, {})[e.design] = (e.boundary, e.first_fail)
    return out


def boundary_over_time(rows: list[Row]) -> dict[str, dict[str, dict[str, list[Boundary]]]]:
    """Per stage whose push boundaries exist at >= 2 push times: per direction, per design,
    its boundaries by increasing push time (the data of the boundary-against-time figure)."""
    out: dict[str, dict[str, dict[str, list[Boundary]]]] = {}
    entries = boundary_entries(rows)
    for stage in dict.fromkeys(e.stage for e in entries):
        se = [e for e in entries if e.stage == stage]
        if len({e.t for e in se}) < 2:
            continue
        for e in sorted(se, key=lambda e: e.t):
            out.setdefault(stage, {}).setdefault(e.direction, {}).setdefault(e.design, []).append(e)
    return out


#: the design parameter the step-adaptation figures colour by
ADAPT_KEY = "mpc.adapt"


def design_styles(rows: list[Row], key: str = ADAPT_KEY) -> dict[str, tuple[str, str]]:
    """Per design: (its value of `key` as text, the label of the rest of its varying
    parameters), so that figures colour the designs by `key` and tell the rest apart by line
    style; `key`'s value is "" when it does not vary between the designs."""
    varying = varying_params(rows)
    rest = [k for k in varying if k != key]
    out = {}
    for r in rows:
        if r.design not in out:
            value = str(r.params.get(key, KEYS.get(key, ("",))[0])) if key in varying else ""
            out[r.design] = (value, ", ".join(f"{k}={r.params.get(k)}" for k in rest))
    return out


def adapts(row: Row) -> bool:
    """Whether the row's design chooses its footprints (``mpc.adapt`` other than "none")."""
    return str(row.params.get(ADAPT_KEY) or "none") != "none"


def footprint_views(rows: list[Row], artifact: str) -> dict[tuple[str, str], list[Boundary]]:
    """Per (stage, push direction) of the stages where some design adapts its steps: the push
    boundaries of the first `SMALL_STUDY` designs, whose `largest` row (the largest push each
    survives, with a trace `artifact`) the footprint top view draws, by design then push time."""
    stages = {r.stage for r in rows if adapts(r)}
    out: dict[tuple[str, str], list[Boundary]] = {}
    entries = [e for e in boundary_entries(rows) if e.stage in stages]
    designs = list(dict.fromkeys(e.design for e in entries))[:SMALL_STUDY]
    for e in sorted(entries, key=lambda e: (designs.index(e.design) if e.design in designs
                                            else len(designs), e.t)):
        if e.design in designs and (e.largest is None or artifact in e.largest.artifacts):
            out.setdefault((e.stage, e.direction), []).append(e)
    return {k: v for k, v in out.items() if any(e.largest is not None for e in v)}


# --- schedule search --------------------------------------------------------------------------
@dataclass(frozen=True)
class Budget:
    """The candidates of one budget (decision variables per axis) and its winners."""

    n_vars: int
    candidates: int
    best: Row  # minimises the search metric
    top: Row | None  # maximises the push boundary (None without boundaries)


@dataclass(frozen=True)
class Search:
    """The outcome of a schedule search (the study's [search] table) over the nominal rows."""

    metric: str
    scenario: str
    budgets: list[Budget]
    bounds: dict[str, tuple]  # design -> (boundary [m/s], first failure), when asked for
    winners: list[Row]  # the budgets' winners, each once
    references: list[tuple[str, Row | None]]  # reference table -> the design that ran it

    @property
    def shown(self) -> list[Row]:
        """The winners, then the references' designs that are not winners."""
        return self.winners + [r for _, r in self.references
                               if r is not None and r not in self.winners]


def _reference_designs(rows: list[Row], references: list[str]) -> list[tuple[str, Row | None]]:
    """Each reference schedule table and the first design whose schedule has its rows."""
    by_rows: dict[str, Row] = {}
    for r, sched, _ in schedules(rows):
        if sched is not None:
            by_rows.setdefault(repr(sched.to_dict()["rows"]), r)
    return [(ref, by_rows.get(repr(load_schedule(ref, "report").to_dict()["rows"])))
            for ref in references]


def search(rows: list[Row], spec: dict) -> Search:
    """Winners of each budget: by ``spec["minimise"]`` in scenario ``spec["scenario"]`` and, if
    ``spec["push_boundary"]``, by the nominal push boundary (ties: the lower metric)."""
    metric, scenario = spec["minimise"], spec["scenario"]
    nominal = [r for r in rows if r.stage == "nominal"]
    budgets: dict[int, list[Row]] = {}
    for r in nominal:
        if r.scenario == scenario and clean(r, metric):  # a flagged run wins nothing
            budgets.setdefault(int(r.metrics.get("n_vars_per_axis", 0)), []).append(r)
    bounds = push_boundaries(nominal).get("nominal", {}) if spec["push_boundary"] else {}
    out, winners = [], []
    for n, brows in sorted(budgets.items()):
        best = min(brows, key=lambda r: r.metrics[metric])
        winners.append(best)
        cands = [r for r in brows if r.design in bounds]
        top = max(cands, key=lambda r: (bounds[r.design][0], -r.metrics[metric])) \
            if cands else None
        if top is not None and top not in winners:
            winners.append(top)
        out.append(Budget(n, len(brows), best, top))
    refs = _reference_designs([r for r in nominal if r.scenario == scenario], spec["references"])
    return Search(metric, scenario, out, bounds, winners, refs)


# --- Pareto -----------------------------------------------------------------------------------
def pareto_front(points: list[tuple[float, float]], maximise_x: bool = False) -> list[int]:
    """Indices of the non-dominated points (both coordinates minimised, or x maximised), by
    increasing x (by decreasing x when it is maximised)."""
    sx = -1.0 if maximise_x else 1.0
    order = sorted(range(len(points)), key=lambda i: (sx * points[i][0], points[i][1]))
    front, best = [], float("inf")
    for i in order:
        if points[i][1] < best:
            front.append(i)
            best = points[i][1]
    return front


Series = dict[str, list[tuple[float, float, str]]]


def _ranked_ok(rows: list[Row]) -> list[Row]:
    """The points of a Pareto figure: unflagged runs with a CP error (`clean`)."""
    return [r for r in rows if clean(r, RANK_METRIC)]


def nvars_series(rows: list[Row]) -> Series:
    """Per "stage/scenario": (decision variables per axis, RANK_METRIC, design)."""
    series: Series = {}
    for r in _ranked_ok(rows):
        nv = r.metrics.get("n_vars_per_axis", r.metrics.get("n_vars"))
        if finite(nv):
            series.setdefault(f"{r.stage}/{r.scenario}", []).append(
                (nv, r.metrics[RANK_METRIC], r.design))
    return series


def c_time_series(rows: list[Row]) -> Series:
    """Per "stage/scenario" of the other stages: (the design's C_STEP_METRIC from its codegen
    row, RANK_METRIC, design); empty without codegen results."""
    c_time = {r.design_hash: r.metrics[C_STEP_METRIC] for r in rows
              if r.stage == "codegen" and r.ok and finite(r.metrics.get(C_STEP_METRIC))}
    series: Series = {}
    for r in _ranked_ok(rows):
        if r.stage != "codegen" and r.design_hash in c_time:
            series.setdefault(f"{r.stage}/{r.scenario}", []).append(
                (c_time[r.design_hash], r.metrics[RANK_METRIC], r.design))
    return series


def smoothness_series(rows: list[Row]) -> Series:
    """Per "stage/scenario": (zmp_rate_rms, RANK_METRIC, design)."""
    series: Series = {}
    for r in _ranked_ok(rows):
        if finite(r.metrics.get("zmp_rate_rms")):
            series.setdefault(f"{r.stage}/{r.scenario}", []).append(
                (r.metrics["zmp_rate_rms"], r.metrics[RANK_METRIC], r.design))
    return series


def push_series(rows: list[Row]) -> Series:
    """Per push-boundary key ("stage" or "stage +y", `push_boundaries`): (the design's push
    boundary [m/s], its mean RANK_METRIC over the stage's unpushed, unflagged runs, label);
    designs without such a run are left out. The label is the design, with the ladder's end
    when the boundary is at one ("A (>= 0.3)", "B (< 0.1)")."""
    series: Series = {}
    for e in boundary_entries(rows):
        track = [r.metrics[RANK_METRIC] for r in _ranked_ok(rows) if r.stage == e.stage
                 and r.design == e.design and not r.scenario_params.get("pushes")]
        if track:
            label = e.design + (f" ({e.text})" if e.at_top or e.at_bottom else "")
            series.setdefault(e.key, []).append((e.boundary, sum(track) / len(track), label))
    return series


@dataclass(frozen=True)
class ParetoPlot:
    """One Pareto figure: CP tracking (y) against `axis` (x), one series a stage/scenario."""

    axis: str  # the metric on x
    xlabel: str
    series: Series
    maximise_x: bool  # the better end of x is its largest value (the push boundary)
    logx: bool
    name: str  # file stem
    caption: str


def varies(series: Series, axis: str | None = None) -> bool:
    """Whether the x values of the series' points differ (by more than the resolution of the
    metric `axis`, `same`; else by more than 1e-9 relative)."""
    xs = [x for pts in series.values() for x, _, _ in pts]
    if len(xs) < 2:
        return False
    if axis is None:
        return max(xs) - min(xs) > 1e-9 * max(1.0, abs(max(xs)))
    return not same(axis, min(xs), max(xs))


#: at most this many series (stage/scenario, or push groups) in one Pareto figure
MAX_SERIES = 4


def _few_series(series: Series, rows: list[Row]) -> tuple[Series, int]:
    """The series a Pareto figure draws, and how many it leaves out: of "stage/scenario"
    series, those of unpushed scenarios when a stage has some (a pushed walk is compared in
    the push-boundary figure); at most `MAX_SERIES`, in order."""
    pushed = {(r.stage, r.scenario) for r in rows if r.scenario_params.get("pushes")}
    calm_stages = {k.split("/")[0] for k in series
                   if "/" in k and tuple(k.split("/", 1)) not in pushed}
    keep = {k: v for k, v in series.items()
            if "/" not in k or k.split("/")[0] not in calm_stages
            or tuple(k.split("/", 1)) not in pushed}
    few = dict(list(keep.items())[:MAX_SERIES])
    return few, len(series) - len(few)


def pareto_plots(rows: list[Row]) -> list[ParetoPlot]:
    """The Pareto figures over the axes that vary in the study: CP tracking against
    smoothness (ZMP rate), push boundary, C step time and decision variables, each only when
    its x values differ between the points (no figure for an axis the study holds fixed).
    Flagged runs (`flags`) are no points; a figure draws the series `_few_series` keeps and
    its caption says how many it left out. None with several robots (`robots`): the verdict
    gives each robot's Pareto set."""
    out = []
    if len(robots(rows)) > 1:   # designs on different robots are no points of one front
        return out
    for p in _pareto_candidates(rows):
        few, left = _few_series(p.series, rows)
        if not varies(few, p.axis):
            continue
        caption = p.caption + (f"; {left} more series (pushed scenarios or push groups) left "
                               "out, see the tables" if left else "")
        out.append(replace(p, series=few, caption=caption))
    return out


def _pareto_candidates(rows: list[Row]) -> list[ParetoPlot]:
    candidates = [
        ParetoPlot("zmp_rate_rms", "ZMP rate rms [m/s] (zmp_rate_rms)", smoothness_series(rows),
                   False, False, "pareto_smoothness",
                   "CP tracking error against ZMP smoothness (lines: Pareto fronts)"),
        ParetoPlot("push_boundary", "push boundary [m/s] (larger is better)", push_series(rows),
                   True, False, "pareto_push_boundary",
                   "CP tracking error (unpushed scenarios, mean) against the push boundary "
                   "(>=: every push tried survived; <: the smallest already failed; lines: "
                   "Pareto fronts)"),
        ParetoPlot(C_STEP_METRIC, f"C solve time [us] ({C_STEP_METRIC})", c_time_series(rows),
                   False, True, "pareto_c_time",
                   "CP tracking error against the C solve time of the generated code"),
        ParetoPlot("n_vars_per_axis", "decision variables per axis", nvars_series(rows),
                   False, False, "pareto_nvars",
                   "CP tracking error against the number of decision variables per axis "
                   "(lines: Pareto fronts)"),
    ]
    return candidates


# --- traces and timings -----------------------------------------------------------------------
@dataclass(frozen=True)
class TraceSelection:
    """The traced rows of one stage to draw; ``scenario`` names the scenario that picked the
    best and the worst design when the stage has more than SMALL_STUDY designs (else None)."""

    stage: str
    rows: list[Row]
    total: int
    scenario: str | None


#: at most this many traces of a stage are drawn before only its first scenario's are
MAX_TRACES = 12


def traces_to_draw(rows: list[Row], artifact: str) -> list[TraceSelection]:
    """Per stage, the ok rows with a trace artifact: all of them for a small study, else those
    of the best and the worst design by RANK_METRIC in the stage's first scenario; past
    `MAX_TRACES` of them, those of the first scenario only. With several robots (`robots`):
    only the full-body stage, and with more than `SMALL_STUDY` designs there, per robot its
    best design in the stage's first scenario, so that each robot's own walk (its filmstrip) is
    drawn and no figure sets a design on one robot against a design on another."""
    out = []
    several = len(robots(rows)) > 1
    for stage, srows in by_stage([r for r in rows if artifact in r.artifacts
                                  and r.ok]).items():
        designs = list(dict.fromkeys(r.design for r in srows))
        first = None
        if several and stage != "dart":
            continue
        if several and len(designs) > SMALL_STUDY:
            first = srows[0].scenario
            order = ranked([r for r in srows if r.scenario == first])
            designs = list(dict.fromkeys(
                next(r.design for r in order if robot_of(r) == rb) for rb in robots(order)))
        elif len(designs) > SMALL_STUDY:
            first = srows[0].scenario
            order = ranked([r for r in srows if r.scenario == first])
            designs = list(dict.fromkeys([order[0].design, order[-1].design]))
        chosen = [r for r in srows if r.design in designs]
        if len(chosen) > MAX_TRACES:  # many scenarios: the first one's traces only
            first = first or srows[0].scenario
            chosen = [r for r in chosen if r.scenario == first]
        out.append(TraceSelection(stage, chosen, len(srows), first))
    return out


@dataclass(frozen=True)
class ErrorPanel:
    """One panel of a stage's CP-error-over-time figure: its title and its runs, each (row,
    whether it is drawn as a failure: dashed)."""

    stage: str
    title: str
    runs: list[tuple[Row, bool]]


#: at most this many panels in a stage's CP-error-over-time figure
MAX_ERROR_PANELS = 6


def cp_error_panels(rows: list[Row], artifact: str) -> dict[str, list[ErrorPanel]]:
    """Per stage with traces (`artifact`), the panels of its CP error over time: with push
    ladders, one panel per push group (direction, time) with each design's largest push
    survived and its first failure; else one panel per pushed scenario (every scenario when
    none has a push) with each design's run; at most `SMALL_STUDY` designs and
    `MAX_ERROR_PANELS` panels. None with several robots (`robots`)."""
    out: dict[str, list[ErrorPanel]] = {}
    if len(robots(rows)) > 1:   # no panel overlays designs of several robots
        return out
    entries = boundary_entries(rows)
    traced = [r for r in rows if r.ok and artifact in r.artifacts]
    for stage, srows in by_stage(traced).items():
        se = [e for e in entries if e.stage == stage]
        panels = []
        if se:
            designs = list(dict.fromkeys(e.design for e in se))[:SMALL_STUDY]
            for direction, t in dict.fromkeys((e.direction, e.t) for e in se):
                runs = []
                for e in se:
                    if e.design not in designs or (e.direction, e.t) != (direction, t):
                        continue
                    if e.largest is not None and artifact in e.largest.artifacts:
                        runs.append((e.largest, False))
                    if e.first_fail and e.first_fail[1].ok and \
                            artifact in e.first_fail[1].artifacts:
                        runs.append((e.first_fail[1], True))
                if runs:
                    panels.append(ErrorPanel(stage, f"push {direction} at {t:g} s: the largest "
                                             "push survived (solid), the first failure (dashed)",
                                             runs))
        else:
            pushed = [r for r in srows if r.scenario_params.get("pushes")]
            pool = pushed or srows
            designs = list(dict.fromkeys(r.design for r in pool))[:SMALL_STUDY]
            for scen in dict.fromkeys(r.scenario for r in pool):
                panels.append(ErrorPanel(stage, f"scenario {scen}", [
                    (r, flagged(r)) for r in pool if r.scenario == scen and r.design in designs]))
        if panels:
            out[stage] = panels
    return out


def timings(rows: list[Row]) -> dict:
    """Where and how long the jobs ran: hosts, sum of wall times [s], first start to last
    finish [s] (when known)."""
    out = {"result hosts": ", ".join(sorted({r.host for r in rows if r.host})),
           "design compute, sum of wall times [s]":
               round(sum(r.wall_s for r in rows if finite(r.wall_s)), 2)}
    starts = [r.started_at for r in rows if finite(r.started_at)]
    ends = [r.finished_at for r in rows if finite(r.finished_at)]
    if starts and ends:
        out["first start .. last finish [s]"] = round(max(ends) - min(starts), 2)
    return out


def horizon_of(row: Row) -> float | None:
    """The horizon [s] of a row's design schedule, or None if the design no longer loads (the
    caller estimates it otherwise; the schedule table of the report gives the reason)."""
    try:
        return Design.from_dict(row.params).schedule.horizon
    except WorkbenchError as err:
        log.debug("design %s no longer loads (%s): its horizon is estimated from its trace",
                  row.design, " ".join(str(err).split()))
        return None
