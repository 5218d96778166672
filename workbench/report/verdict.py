"""The verdict at the top of a report: for each question the study's results can answer, the
winner, its numbers and one sentence of why, all derived from the stored rows.

Questions (each asked only when the rows can answer it, i.e. at least two designs have the
metric): best CP tracking (per stage, over its scenarios), smoothest ZMP, largest push
boundary, fastest C step, and the Pareto set over the axes that actually vary between the
designs. "Why" says which metric separates the winner from the runner-up, by how much, and
whether the winner (and the whole ranking) holds in every scenario or flips. With more than
`FEW_SCENARIOS` scenarios compared, a question names the winner of the main scenario (the first
one without pushes, else the first) with its numbers, counts the scenarios each design wins and
says the flip in one sentence, instead of listing every scenario and every ranking.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

from workbench.report import analysis as an
from workbench.study.store import Row

#: metric -> (question, lower is better, unit, short label)
METRICS = {
    an.RANK_METRIC: ("Best CP tracking", True, "mm", "CP error rms"),
    "zmp_rate_rms": ("Smoothest ZMP", True, "", "ZMP rate rms"),
    an.C_STEP_METRIC: ("Fastest C step", True, "us", "C step median"),
}
#: Pareto axes: (name, lower is better, unit)
AXES = {an.RANK_METRIC: (True, "mm"), "zmp_rate_rms": (True, ""), "push_boundary": (False, "m/s"),
        an.C_STEP_METRIC: (True, "us"), "n_vars_per_axis": (True, "")}
#: two values closer than this (relative) are a tie
TIE = 1e-9
#: up to this many scenarios compared, a verdict lists each scenario's winner and ranking
FEW_SCENARIOS = 4


@dataclass(frozen=True)
class Answer:
    """One question of the verdict: the winner, its numbers and why."""

    question: str
    winner: str
    numbers: str
    why: str


def _num(v: float, unit: str = "") -> str:
    s = f"{v:.3g}" if abs(v) < 1000 else f"{v:.0f}"
    return f"{s} {unit}".rstrip()


def _usable(r: Row, metric: str) -> bool:
    lost = bool(r.metrics.get("diverged") or r.metrics.get("fell"))
    return r.ok and not lost and an.finite(r.metrics.get(metric))


def _order(rows: list[Row], metric: str, lower: bool) -> list[Row]:
    sign = 1 if lower else -1
    return sorted((r for r in rows if _usable(r, metric)),
                  key=lambda r: (sign * r.metrics[metric], r.design))


def _margin(best: float, second: float, unit: str) -> str:
    """``"0.654 mm (21 % of the runner-up)"``."""
    diff = abs(second - best)
    text = _num(diff, unit)
    return f"{text} ({diff / abs(second):.0%} of the runner-up)" if second else text


def _main_scenario(by_scen: dict[str, list[Row]], names) -> str:
    """The first scenario of `names` without pushes, else the first of them."""
    names = list(names)
    return next((s for s in names if not by_scen[s][0].scenario_params.get("pushes")), names[0])


def _many_scenarios(metric: str, by_scen: dict[str, list[Row]],
                    orders: dict[str, list[Row]]) -> tuple[str, str, str]:
    """(winner, numbers, why) of a metric's question over many scenarios: the main scenario's
    winner and runner-up with their numbers, how many scenarios each design wins, and whether
    the winner holds or flips, in a sentence each."""
    _, _, unit, label = METRICS[metric]
    main = _main_scenario(by_scen, orders)
    a, b = orders[main][0], orders[main][1]
    winners = {s: o[0].design for s, o in orders.items()}
    wins = Counter(winners.values())
    n = len(orders)
    numbers = (f"{main}: {a.design} {_num(a.metrics[metric], unit)} against {b.design} "
               f"{_num(b.metrics[metric], unit)}; {a.design} wins {wins[a.design]} of the {n} "
               "scenarios compared")
    if n < len(by_scen):
        numbers += (f" (of {len(by_scen)}: the others have fewer than two designs that kept "
                    "their walk)")
    others = [s for s in orders if s != main]
    kind = "pushed" if all(by_scen[s][0].scenario_params.get("pushes") for s in others) \
        else "other"
    by_other = Counter(winners[s] for s in others).most_common()
    numbers += (f"; in the {len(others)} {kind} scenarios the winner is mostly "
                f"{by_other[0][0]} ({by_other[0][1]} of {len(others)})")
    if len(by_other) > 1:
        numbers += ", then " + ", ".join(f"{d} ({k})" for d, k in by_other[1:3]) \
            + (f" and {len(by_other) - 3} more" if len(by_other) > 3 else "")
    why = (f"{label} separates {a.design} from the runner-up {b.design} by "
           f"{_margin(a.metrics[metric], b.metrics[metric], unit)} in '{main}'; ")
    if len(wins) == 1:
        why += f"{a.design} wins in every scenario."
    else:
        designs = len({r.design for o in orders.values() for r in o})
        why += (f"the winner flips between scenarios: {len(wins)} of the {designs} designs win "
                f"at least one, and {a.design} is beaten in {n - wins[a.design]}.")
    return a.design, numbers, why


def _scenario_answer(stage: str, metric: str, by_scen: dict[str, list[Row]]) -> Answer | None:
    """The metric's question in one stage: the winner of each scenario and whether it holds
    (with many scenarios: `_many_scenarios`)."""
    question, lower, unit, label = METRICS[metric]
    orders = {s: o for s, rs in by_scen.items() if len(o := _order(rs, metric, lower)) >= 2}
    if not orders:
        return None
    if len(orders) > FEW_SCENARIOS:
        return Answer(f"{question} ({stage})", *_many_scenarios(metric, by_scen, orders))
    winners = {s: o[0].design for s, o in orders.items()}
    first = next(iter(orders))
    parts, why = [], []
    for s, o in orders.items():
        a, b = o[0], o[1]
        parts.append(f"{s}: {a.design} {_num(a.metrics[metric], unit)} against "
                     f"{b.design} {_num(b.metrics[metric], unit)}")
    a, b = orders[first][0], orders[first][1]
    why.append(f"{label} separates {a.design} from the runner-up {b.design} by "
               f"{_margin(a.metrics[metric], b.metrics[metric], unit)} in '{first}'")
    if len(orders) > 1:
        rankings = {s: [r.design for r in o] for s, o in orders.items()}
        if len(set(winners.values())) == 1:
            same = len({tuple(v) for v in rankings.values()}) == 1
            why.append(f"{a.design} wins in every scenario"
                       + (" and the whole ranking holds" if same else
                          ", the places behind it change"))
        else:
            flips = "; ".join(f"{s}: " + " < ".join(v[:4]) + (" ..." if len(v) > 4 else "")
                              for s, v in rankings.items())
            why.append(f"the ranking flips between scenarios ({flips})")
    names = sorted(set(winners.values()), key=list(winners.values()).index)
    return Answer(f"{question} ({stage})", ", ".join(names), "; ".join(parts),
                  "; ".join(why) + ".")


def metric_answers(rows: list[Row], metric: str) -> list[Answer]:
    """The metric's question in every stage that has it for two designs or more."""
    out = []
    for stage, srows in an.by_stage(rows).items():
        by_scen: dict[str, list[Row]] = {}
        for r in srows:
            by_scen.setdefault(r.scenario, []).append(r)
        ans = _scenario_answer(stage, metric, by_scen)
        if ans is not None:
            out.append(ans)
    return out


def push_answers(rows: list[Row]) -> list[Answer]:
    """Largest push boundary, per stage (and direction)."""
    out = []
    for key, by_design in an.push_boundaries(rows).items():
        if len(by_design) < 2:
            continue
        order = sorted(by_design.items(), key=lambda kv: (-kv[1][0], kv[0]))
        top = order[0][1][0]
        best = [d for d, (b, _) in order if abs(b - top) <= TIE * max(1.0, top)]
        rest = [(d, b) for d, (b, _) in order if d not in best]
        if rest:
            numbers = (f"{_num(top, 'm/s')} against {rest[0][0]} {_num(rest[0][1], 'm/s')}")
            why = (f"the boundary separates them by {_num(top - rest[0][1], 'm/s')}; "
                   f"{len(best)} of {len(order)} designs reach it.")
        else:
            numbers = f"{_num(top, 'm/s')} for every design"
            why = "the push boundary does not separate the designs: every one reaches it."
        out.append(Answer(f"Largest push boundary ({key})", ", ".join(best), numbers, why))
    return out


def design_axes(rows: list[Row]) -> dict[str, dict[str, float]]:
    """Per design, its value on each Pareto axis: the mean over the scenarios of the first
    stage with a CP error (tracking, ZMP rate, variables; over its unpushed scenarios when it
    has some, since a pushed walk counts only for the designs that survive it), its best push
    boundary and its C step time; designs missing an axis are left out of that axis."""
    values: dict[str, dict[str, list]] = {}
    mpc_stage = next((s for s, rs in an.by_stage(rows).items()
                      if any(_usable(r, an.RANK_METRIC) for r in rs)), None)
    calm = any(not r.scenario_params.get("pushes") for r in rows if r.stage == mpc_stage)
    for r in rows:
        per = values.setdefault(r.design, {})
        if r.stage == mpc_stage and not (calm and r.scenario_params.get("pushes")):
            for m in (an.RANK_METRIC, "zmp_rate_rms", "n_vars_per_axis"):
                if _usable(r, m):
                    per.setdefault(m, []).append(r.metrics[m])
        if r.stage == "codegen" and _usable(r, an.C_STEP_METRIC):
            per.setdefault(an.C_STEP_METRIC, []).append(r.metrics[an.C_STEP_METRIC])
    for by_design in an.push_boundaries(rows).values():
        for d, (b, _) in by_design.items():
            values.setdefault(d, {}).setdefault("push_boundary", []).append(b)
    return {d: {k: (max(v) if k == "push_boundary" else sum(v) / len(v)) for k, v in per.items()}
            for d, per in values.items()}


def varying_axes(axes: dict[str, dict[str, float]]) -> list[str]:
    """The Pareto axes every design has and on which the designs differ."""
    designs = list(axes)
    out = []
    for a in AXES:
        vals = [axes[d].get(a) for d in designs]
        if len(vals) < 2 or any(v is None for v in vals):
            continue
        lo, hi = min(vals), max(vals)
        if hi - lo > TIE * max(1.0, abs(hi)):
            out.append(a)
    return out


def pareto_set(axes: dict[str, dict[str, float]], names: list[str]) -> list[str]:
    """The designs no other design dominates on the axes `names` (each minimised or
    maximised as `AXES` says)."""
    def key(d):
        return [axes[d][a] if AXES[a][0] else -axes[d][a] for a in names]

    designs = list(axes)
    out = []
    for d in designs:
        kd = key(d)
        dominated = any(all(x <= y for x, y in zip(key(e), kd)) and key(e) != kd
                        for e in designs if e != d)
        if not dominated:
            out.append(d)
    return out


def pareto_answer(rows: list[Row]) -> Answer | None:
    """The Pareto set over the axes that vary (None with fewer than two axes or designs)."""
    axes = design_axes(rows)
    axes = {d: v for d, v in axes.items() if v}
    names = varying_axes(axes)
    if len(names) < 2:
        return None
    front = pareto_set(axes, names)
    numbers = "; ".join(f"{d}: " + ", ".join(f"{a} {_num(axes[d][a], AXES[a][1])}"
                                              for a in names) for d in front)
    why = (f"over {', '.join(names)} (the axes on which the designs differ; means over the "
           f"unpushed scenarios, when there are some), {len(front)} of {len(axes)} designs are "
           "not beaten on every axis at once by another one")
    if len(front) > 1:
        best = {a: min(front, key=lambda d, a=a: axes[d][a] * (1 if AXES[a][0] else -1))
                for a in names}
        why += "; " + ", ".join(f"{d} is best in {a}" for a, d in best.items())
    return Answer("Pareto set", ", ".join(front), numbers, why + ".")


def verdict(rows: list[Row]) -> list[Answer]:
    """Every question the rows can answer, in the order of the module docstring."""
    out = metric_answers(rows, an.RANK_METRIC) + metric_answers(rows, "zmp_rate_rms")
    out += push_answers(rows)
    out += [a for a in metric_answers(rows, an.C_STEP_METRIC) if a.question.endswith("(codegen)")]
    p = pareto_answer(rows)
    return out + ([p] if p else [])
