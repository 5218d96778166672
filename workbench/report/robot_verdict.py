"""The verdict of a study with a robot axis: does the best design change with the robot?

A study whose designs name two robots or more (`analysis.robots`) compares designs on each
robot, never a design on one robot against a design on another (their CP errors and push
boundaries are in the units of different bodies). The same design on another robot is the
one with the same parameters but those the robot fixes (`analysis.robot_keys`: the robot
model, its numbers, an axis zipped with it such as a stride per robot); its label is its
name without the robot's sweep labels ("C[model=talos,stride=0.2]" -> "C").

Questions, each asked in every stage where each robot has two designs or more to compare:

* best CP tracking and smoothest ZMP, in the stage's main scenario (the first without
  pushes that every robot ran with two designs or more): the ranking per robot, and one line
  saying whether the winner is the same on every robot. Ties are ties (the metric's
  resolution, `analysis.resolution`): the winner is the same when one design is first or tied
  first on every robot;
* the largest push boundary, per push group (stage, direction, push time), the same way;
* the real-time factor of each robot's full-body runs (median and range; no question).

The first line counts the questions whose winner is the same on every robot and names those
where it changes. Then every question of the ordinary verdict (`verdict.verdict`) asked on
each robot's rows alone (its "on <robot>" answers: the details, and the outcome of designs
run alone, such as one experiment per robot).
"""

from __future__ import annotations

import statistics

from workbench.report import analysis as an
from workbench.report.verdict import (
    METRICS,
    Answer,
    _names,
    _num,
    _order,
    _res,
    _tied,
    recommendations,
    verdict,
)
from workbench.study.stages import STAGES
from workbench.study.store import Row

#: what a line across robots says when no design is first (or tied first) on every robot
CHANGES = "the winner changes with the robot"


def _stages(rows: list[Row]) -> list[str]:
    """The rows' stages in the order of `STAGES` (nominal, codegen, dart)."""
    order = list(STAGES)
    return sorted(an.by_stage(rows), key=lambda s: order.index(s) if s in order else len(order))


def _by_robot(rows: list[Row]) -> dict[str, list[Row]]:
    out: dict[str, list[Row]] = {}
    for r in rows:
        rb = an.robot_of(r)
        if rb is not None:
            out.setdefault(rb, []).append(r)
    return out


class _Names:
    """Identity and label of each design across robots (`analysis.across_robots`); the label
    shown is the one of the design's first row."""

    def __init__(self, rows: list[Row]):
        keys = an.robot_keys(rows)
        self.ident: dict[str, str] = {}
        self.label: dict[str, str] = {}
        for r in rows:
            if r.design not in self.ident:
                i, lab = an.across_robots(r, keys)
                self.ident[r.design] = i
                self.label.setdefault(i, lab)

    def of(self, design: str) -> str:
        return self.label[self.ident[design]]


def _ranking(o: list[Row], metric: str, unit: str, names: _Names) -> str:
    """"C 2.79 < D 2.81 = search_best 2.81 < A 3.1 mm": ties (within the resolution of the
    first of their group) joined by "="."""
    parts, first = [], None
    for r in o:
        v = r.metrics[metric]
        sep = "" if first is None else (" = " if an.same(metric, v, first) else " < ")
        if sep != " = ":
            first = v
        parts.append(f"{sep}{names.of(r.design)} {_num(v)}")
    return "".join(parts) + (f" {unit}" if unit else "")


def _same_line(q: str, per: dict[str, list[str]], names: _Names, detail: str) -> tuple[str, str]:
    """(winner, short) of a question across robots from each robot's first (or tied first)
    designs: the same on every robot when one design is in every robot's set."""
    idents = {rb: [names.ident[d] for d in ds] for rb, ds in per.items()}
    common = [i for i in next(iter(idents.values())) if all(i in v for v in idents.values())]
    if common:
        labels = [names.label[i] for i in common]
        alone = len(common) == 1 and all(len(v) == 1 for v in idents.values())
        how = "the same winner on every robot" if alone else "first or tied first on every robot"
        return ", ".join(labels), f"{q}: {how}: {_names(labels)} ({detail})"
    tops = "; ".join(f"{rb} {_names([names.of(d) for d in ds])}" for rb, ds in per.items())
    return tops, f"{q}: {CHANGES}: {tops} ({detail})"


def _main(per_robot: dict[str, dict[str, list[Row]]]) -> str | None:
    """The first scenario every robot has an order in, preferring one without pushes."""
    robots = list(per_robot)
    common = [s for s in per_robot[robots[0]] if all(s in per_robot[rb] for rb in robots)]
    if not common:
        return None
    return next((s for s in common if not per_robot[robots[0]][s][0].scenario_params.get(
        "pushes")), common[0])


def metric_across(rows: list[Row], metric: str) -> list[Answer]:
    """The metric's question across robots in each stage (module docstring)."""
    question, lower, unit, label = METRICS[metric]
    names = _Names(rows)
    robots = _by_robot(rows)
    out = []
    for stage in _stages(rows):
        per_robot: dict[str, dict[str, list[Row]]] = {}
        for rb, rrows in robots.items():
            by_scen: dict[str, list[Row]] = {}
            for r in rrows:
                if r.stage == stage:
                    by_scen.setdefault(r.scenario, []).append(r)
            orders = {s: o for s, rs in by_scen.items() if len(o := _order(rs, metric, lower)) >= 2}
            per_robot[rb] = orders
        if any(not o for o in per_robot.values()):
            continue
        main = _main(per_robot)
        if main is None:
            continue
        orders = {rb: per_robot[rb][main] for rb in robots}
        tops = {rb: [r.design for r in _tied(o, metric)] for rb, o in orders.items()}
        q = f"{question} ({stage}, across robots)"
        detail = f"'{main}': " + ", ".join(
            f"{rb} {_num(o[0].metrics[metric], unit)}" for rb, o in orders.items())
        winner, short = _same_line(q, tops, names, detail)
        numbers = "; ".join(f"{rb}: {_ranking(o, metric, unit, names)}"
                            for rb, o in orders.items())
        why = (f"{label} ranks the designs of each robot in '{main}' (ties within "
               f"{_res(metric, unit)} share a place); the winner is the same when one design "
               "is first or tied first on every robot.")
        out.append(Answer(q, winner, numbers, why, short, "across"))
    return out


def _best(entries: list[an.Boundary]) -> list[an.Boundary]:
    """The entries at the largest boundary (equal rungs, the same ladder end: a tie)."""
    order = sorted(entries, key=lambda e: (-e.boundary, not e.at_top, e.at_bottom, e.design))
    top = order[0]
    return [e for e in order if e.boundary == top.boundary and e.at_top == top.at_top
            and e.at_bottom == top.at_bottom]


def push_across(rows: list[Row]) -> list[Answer]:
    """The largest push boundary across robots, per push group every robot has."""
    names = _Names(rows)
    groups: dict[str, dict[str, list[an.Boundary]]] = {}
    robots = _by_robot(rows)
    for rb, rrows in robots.items():
        for e in an.boundary_entries(rrows):
            groups.setdefault(e.key, {}).setdefault(rb, []).append(e)
    out = []
    for key, per in sorted(groups.items(), key=lambda kv: _stages(rows).index(
            next(iter(kv[1].values()))[0].stage)):
        if len(per) < len(robots) or any(len(v) < 2 for v in per.values()):
            continue
        best = {rb: _best(v) for rb, v in per.items()}
        q = f"Largest push boundary ({key}, across robots)"
        detail = ", ".join(f"{rb} {b[0].text} m/s" for rb, b in best.items())
        winner, short = _same_line(q, {rb: [e.design for e in b] for rb, b in best.items()},
                                   names, detail)
        numbers = "; ".join(
            f"{rb}: " + ", ".join(f"{names.of(e.design)} {e.text}" for e in sorted(
                per[rb], key=lambda e: (-e.boundary, e.design))) + " m/s" for rb in per)
        why = ("the boundary is a rung of the ladder tried (the largest push survived with "
               "every smaller one); equal rungs tie, so the winner is the same when one design "
               "reaches the largest rung of every robot.")
        out.append(Answer(q, winner, numbers, why, short, "across"))
    return out


def rtf_across(rows: list[Row]) -> list[Answer]:
    """The real-time factor of each robot's full-body runs (median, range): no question."""
    per = {rb: [r.metrics["rtf"] for r in rr if r.ok and an.finite(r.metrics.get("rtf"))]
           for rb, rr in _by_robot(rows).items()}
    per = {rb: v for rb, v in per.items() if v}
    if len(per) < 2:
        return []
    text = ", ".join(f"{rb} {statistics.median(v):.2f} ({min(v):.2f}-{max(v):.2f}, {len(v)} "
                     "runs)" for rb, v in per.items())
    q = "Real-time factor (dart, across robots)"
    return [Answer(q, "", text, "simulated time over the loop's wall time (median, range); "
                   "on a shared machine the wall clock is the machine's load too.",
                   f"{q}: median (range) per robot: {text}", "across")]


def _headline(answers: list[Answer], rows: list[Row]) -> Answer | None:
    """"Does the best design change with the robot?" in one line: the questions across robots
    whose winner is the same on every robot (first or tied first), and those where it changes."""
    if not answers:
        return None
    same = [a for a in answers if CHANGES not in a.short]
    moved = [a for a in answers if a not in same]

    def short(a: Answer) -> str:
        return a.question.replace(", across robots", "")

    q = "Does the best design change with the robot?"
    robots = an.robots(rows)
    text = (f"{q} On {len(robots)} robots ({', '.join(robots)}): the same in {len(same)} of "
            f"{len(answers)} questions" + (": " + "; ".join(f"{short(a)} {a.winner}"
                                                          for a in same) if same else ""))
    if moved:
        text += f"; it changes in {len(moved)}: " + ", ".join(short(a) for a in moved)
    return Answer(q, "", text, "the lines below, one a question, with each robot's ranking.",
                  text, "across")


def _on(a: Answer, robot: str) -> Answer:
    q = f"{a.question} on {robot}"
    return Answer(q, a.winner, a.numbers, a.why, a.short.replace(a.question, q, 1), robot)


def robot_verdict(rows: list[Row]) -> list[Answer]:
    """The verdict of the rows: with a robot axis the questions across robots, then each
    robot's own verdict (`_on`); without one, `verdict.verdict`."""
    if len(an.robots(rows)) < 2:
        return verdict(rows)
    out = metric_across(rows, an.RANK_METRIC) + metric_across(rows, "zmp_rate_rms")
    out += push_across(rows)
    out = [a for a in [_headline(out, rows)] if a] + out + rtf_across(rows)
    for rb, rrows in _by_robot(rows).items():
        out += [_on(a, rb) for a in verdict(rrows)]
    return out


def robot_recommendations(answers: list[Answer], rows: list[Row]) -> list[str]:
    """The verdict's first block: with a robot axis, one line per question across robots and
    the outcome of each robot's designs run alone; else `verdict.recommendations`."""
    if not any(a.scope for a in answers):
        return recommendations(answers, rows)
    return [a.short for a in answers if a.scope == "across"] + [
        a.short for a in answers if a.scope not in ("", "across")
        and a.question.startswith("Outcome")]


__all__ = ["metric_across", "push_across", "robot_recommendations", "robot_verdict",
           "rtf_across"]
