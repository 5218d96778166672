"""The verdict at the top of a report: for each question the study's results can answer, the
recommendation in one line, then the winner, its numbers and one sentence of why, all derived
from the stored rows.

Questions (each asked only when the rows can answer it, i.e. at least two designs have the
metric): best CP tracking (per stage, over its scenarios), smoothest ZMP, largest push
boundary, fastest C step, and the Pareto set over the axes that actually vary between the
designs. A stage with a single design has no comparison to make: its question is what
happened to each run (survived, or fell or diverged: when and why; `outcome_answers`).

"Why" says which metric separates the winner from the runner-up, by how much, and whether the
winner (and the whole ranking) holds in every scenario or flips. Two values within the
metric's resolution (`analysis.resolution`: e.g. 0.01 mm or 0.1 % for a CP error) are a tie,
and the verdict says so instead of naming a winner. A push boundary at the top of the ladder
tried is ">= top", one below its smallest push "< bottom". Flagged runs (diverged, fell or
left the support, `analysis.flags`) win nothing and are no points of a Pareto set.

With more than `FEW_SCENARIOS` scenarios compared, a question names the winner of the main
scenario (the first one without pushes, else the first) with its numbers, counts the scenarios
each design wins and says the flip in one sentence, instead of listing every scenario and every
ranking.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

from workbench.report import analysis as an
from workbench.study.store import Row

#: metric -> (question, lower is better, unit, short label)
METRICS = {
    an.RANK_METRIC: ("Best CP tracking", True, "mm", "CP error rms"),
    "zmp_rate_rms": ("Smoothest ZMP", True, "m/s", "ZMP rate rms"),
    an.C_STEP_METRIC: ("Fastest C step", True, "us", "C step median"),
}
#: Pareto axes: (name, lower is better, unit)
AXES = {an.RANK_METRIC: (True, "mm"), "zmp_rate_rms": (True, "m/s"),
        "push_boundary": (False, "m/s"), an.C_STEP_METRIC: (True, "us"),
        "n_vars_per_axis": (True, "")}
#: two values of an axis closer than this (relative) do not make it vary
TIE = 1e-9
#: up to this many scenarios compared, a verdict lists each scenario's winner and ranking
FEW_SCENARIOS = 4


@dataclass(frozen=True)
class Answer:
    """One question of the verdict: the winner, its numbers and why, and the recommendation
    in one line (``short``, the verdict's first block)."""

    question: str
    winner: str
    numbers: str
    why: str
    short: str = ""
    #: "" for a study without a robot axis; with one (`robot_verdict`): "across" for a
    #: question compared over the robots, else the robot the answer is about
    scope: str = ""


def _num(v: float, unit: str = "") -> str:
    s = f"{v:.3g}" if abs(v) < 1000 else f"{v:.0f}"
    return f"{s} {unit}".rstrip()


def _res(metric: str, unit: str) -> str:
    """The metric's resolution in words: "0.01 mm or 0.1 %"."""
    a, rel = an.resolution(metric)
    return _num(a, unit) + (f" or {rel * 100:g} %" if rel else "")


def _usable(r: Row, metric: str) -> bool:
    return an.clean(r, metric)


def _order(rows: list[Row], metric: str, lower: bool) -> list[Row]:
    sign = 1 if lower else -1
    return sorted((r for r in rows if _usable(r, metric)),
                  key=lambda r: (sign * r.metrics[metric], r.design))


def _tied(order: list[Row], metric: str) -> list[Row]:
    """The rows of an order that tie with its first (within the metric's resolution)."""
    v = order[0].metrics[metric]
    return [r for r in order if an.same(metric, r.metrics[metric], v)]


def _margin(best: float, second: float, unit: str) -> str:
    """``"0.654 mm (21 % of the runner-up)"``."""
    diff = abs(second - best)
    text = _num(diff, unit)
    return f"{text} ({diff / abs(second):.0%} of the runner-up)" if second else text


def _names(names: list[str], limit: int = 3) -> str:
    """"A, B and C" (at most `limit` named, then "and N more")."""
    if len(names) > limit:
        return ", ".join(names[:limit]) + f" and {len(names) - limit} more"
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def _pair(s: str, o: list[Row], metric: str, unit: str) -> str:
    """One scenario's first two: "nominal: B 3 mm against A 4 mm", or with a tie "nominal: A
    3.02 mm ties with B 3.02 mm (within 0.01 mm or 0.1 %)"."""
    a, b = o[0], o[1]
    tied = _tied(o, metric)
    if len(tied) > 1:
        more = f" and {len(tied) - 2} more" if len(tied) > 2 else ""
        return (f"{s}: {a.design} {_num(a.metrics[metric], unit)} ties with {b.design} "
                f"{_num(b.metrics[metric], unit)}{more} (within {_res(metric, unit)})")
    return (f"{s}: {a.design} {_num(a.metrics[metric], unit)} against {b.design} "
            f"{_num(b.metrics[metric], unit)}")


def _separates(s: str, o: list[Row], metric: str) -> str:
    """Why in one scenario: the margin to the runner-up, or the tie and the next design."""
    _, _, unit, label = METRICS[metric]
    a, b = o[0], o[1]
    tied = _tied(o, metric)
    if len(tied) == 1:
        return (f"{label} separates {a.design} from the runner-up {b.design} by "
                f"{_margin(a.metrics[metric], b.metrics[metric], unit)} in '{s}'")
    diff = abs(tied[-1].metrics[metric] - a.metrics[metric])
    out = (f"{label} does not separate {_names([r.design for r in tied])} in '{s}': "
           f"{_num(diff, unit)} apart, within the resolution ({_res(metric, unit)}), a tie")
    if len(o) > len(tied):
        c = o[len(tied)]
        out += (f"; the next, {c.design}, is "
                f"{_num(abs(c.metrics[metric] - a.metrics[metric]), unit)} behind")
    return out


def _main_scenario(by_scen: dict[str, list[Row]], names) -> str:
    """The first scenario of `names` without pushes, else the first of them."""
    names = list(names)
    return next((s for s in names if not by_scen[s][0].scenario_params.get("pushes")), names[0])


def _short(question: str, metric: str, orders: dict[str, list[Row]], main: str,
           common: list[str]) -> str:
    """The recommendation of a metric's question in one line."""
    _, _, unit, label = METRICS[metric]
    o = orders[main]
    tied = _tied(o, metric)
    n = len(orders)
    if len(tied) > 1:
        diff = abs(tied[-1].metrics[metric] - o[0].metrics[metric])
        where = f" in '{main}'" if n > 1 else ""
        return (f"{question}: a tie{where} between {_names([r.design for r in tied])} "
                f"({_num(diff, unit)} apart, within {_res(metric, unit)}); choose on another "
                "question")
    a, b = o[0], o[1]
    text = (f"{question}: {a.design} ({label} {_num(a.metrics[metric], unit)} against "
            f"{b.design} {_num(b.metrics[metric], unit)}" + (f" in '{main}'" if n > 1 else "")
            + ")")
    if n > 1:
        sole = all(len(_tied(x, metric)) == 1 and x[0].design == a.design
                   for x in orders.values())
        text += ("; best in every scenario" if sole else
                 "; first or tied first in every scenario" if a.design in common else
                 "; the winner changes with the scenario")
    return text


def _many_scenarios(question: str, metric: str, by_scen: dict[str, list[Row]],
                    orders: dict[str, list[Row]]) -> tuple[str, str, str, str]:
    """(winner, numbers, why, short) of a metric's question over many scenarios: the main
    scenario's winner and runner-up with their numbers, how many scenarios each design wins,
    and whether the winner holds or flips, in a sentence each."""
    _, _, unit, label = METRICS[metric]
    main = _main_scenario(by_scen, orders)
    o = orders[main]
    a = o[0]
    tops = {s: [r.design for r in _tied(x, metric)] for s, x in orders.items()}
    winners = {s: t[0] for s, t in tops.items() if len(t) == 1}
    ties = Counter(d for t in tops.values() if len(t) > 1 for d in t)
    wins = Counter(winners.values())
    n = len(orders)
    numbers = (_pair(main, o, metric, unit) + f"; {a.design} wins {wins[a.design]} of the {n} "
               "scenarios compared")
    if n < len(by_scen):
        numbers += (f" (of {len(by_scen)}: the others have fewer than two designs that kept "
                    "their walk)")
    if ties[a.design]:
        numbers += f" and ties for first in {ties[a.design]}"
    others = [s for s in orders if s != main]
    kind = "pushed" if all(by_scen[s][0].scenario_params.get("pushes") for s in others) \
        else "other"
    by_other = Counter(winners[s] for s in others if s in winners).most_common()
    n_tie = sum(1 for s in others if s not in winners)
    if by_other:
        numbers += (f"; in the {len(others)} {kind} scenarios the winner is mostly "
                    f"{by_other[0][0]} ({by_other[0][1]} of {len(others)})")
        if len(by_other) > 1:
            numbers += ", then " + ", ".join(f"{d} ({k})" for d, k in by_other[1:3]) \
                + (f" and {len(by_other) - 3} more" if len(by_other) > 3 else "")
    if n_tie:
        numbers += (f"; {n_tie} of the {len(others)} {kind} scenarios are ties for first "
                    "(within the resolution)")
    why = _separates(main, o, metric) + "; "
    common = [d for d in tops[main] if all(d in t for t in tops.values())]
    if len(wins) <= 1 and common:
        why += (f"{a.design} wins in every scenario." if not ties and len(common) == 1 else
                f"{_names(common)} {'is' if len(common) == 1 else 'are'} first or tied first "
                "in every scenario.")
    else:
        designs = len({r.design for x in orders.values() for r in x})
        why += (f"the winner flips between scenarios: {len(wins)} of the {designs} designs win "
                f"at least one, and {a.design} is beaten in "
                f"{sum(1 for t in tops.values() if a.design not in t)}.")
    winner = ", ".join(tops[main])
    return winner, numbers, why, _short(question, metric, orders, main, common)


def _scenario_answer(stage: str, metric: str, by_scen: dict[str, list[Row]]) -> Answer | None:
    """The metric's question in one stage: the winner of each scenario and whether it holds
    (with many scenarios: `_many_scenarios`)."""
    question, lower, unit, label = METRICS[metric]
    orders = {s: o for s, rs in by_scen.items() if len(o := _order(rs, metric, lower)) >= 2}
    if not orders:
        return None
    q = f"{question} ({stage})"
    if len(orders) > FEW_SCENARIOS:
        return Answer(q, *_many_scenarios(q, metric, by_scen, orders))
    tops = {s: [r.design for r in _tied(o, metric)] for s, o in orders.items()}
    first = next(iter(orders))
    parts = [_pair(s, o, metric, unit) for s, o in orders.items()]
    why = [_separates(first, orders[first], metric)]
    common = [d for d in tops[first] if all(d in t for t in tops.values())]
    if len(orders) > 1:
        rankings = {s: [r.design for r in o] for s, o in orders.items()}
        if common:
            same = len({tuple(v) for v in rankings.values()}) == 1
            sole = len(common) == 1 and all(len(t) == 1 for t in tops.values())
            who = _names(common)
            why.append(f"{who} wins in every scenario" if sole else
                       f"{who} {'is' if len(common) == 1 else 'are'} first or tied first in "
                       "every scenario")
            why[-1] += (" and the whole ranking holds" if same else
                        ", the places behind it change")
        else:
            flips = "; ".join(f"{s}: " + " < ".join(v[:4]) + (" ..." if len(v) > 4 else "")
                              for s, v in rankings.items())
            why.append(f"the ranking flips between scenarios ({flips})")
    names = list(dict.fromkeys(d for t in tops.values() for d in t))
    if common:
        names = common
    return Answer(q, ", ".join(names), "; ".join(parts), "; ".join(why) + ".",
                  _short(q, metric, orders, first, common))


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


def _fails_at(e: an.Boundary) -> str:
    if e.first_fail is None:
        return "every push tried survived"
    mag, r = e.first_fail
    what, _ = an.outcome(r)
    return f"{_num(mag, 'm/s')} fails ({what})"


def push_answers(rows: list[Row]) -> list[Answer]:
    """Largest push boundary, per stage (and direction, and push time); with one design, that
    design's boundary. Boundaries are rungs of the ladder tried: equal rungs tie, and a
    boundary at the ladder's top is ">= top" (a larger push would separate them)."""
    by_key: dict[str, list[an.Boundary]] = {}
    for e in an.boundary_entries(rows):
        by_key.setdefault(e.key, []).append(e)
    out = []
    for key, entries in by_key.items():
        if len(entries) == 1:
            e = entries[0]
            out.append(Answer(f"Push boundary ({key})", e.design, f"{e.text} m/s",
                              f"{_fails_at(e)}.", f"Push boundary ({key}): {e.design} "
                              f"{e.text} m/s ({_fails_at(e)})"))
            continue
        order = sorted(entries, key=lambda e: (-e.boundary, not e.at_top, e.at_bottom, e.design))
        top = order[0]
        best = [e for e in order if abs(e.boundary - top.boundary) <= TIE * max(1.0, top.boundary)
                and e.at_top == top.at_top and e.at_bottom == top.at_bottom]
        rest = [e for e in order if e not in best]
        q = f"Largest push boundary ({key})"
        names = ", ".join(e.design for e in best)
        if rest:
            numbers = f"{top.text} m/s against {rest[0].design} {rest[0].text} m/s"
            why = (f"the boundary separates them by "
                   f"{_num(top.boundary - rest[0].boundary, 'm/s')}"
                   + (" or more (the top of the ladder)" if top.at_top else "")
                   + f"; {len(best)} of {len(order)} designs reach it.")
        else:
            numbers = f"{top.text} m/s for every design"
            why = "the push boundary does not separate the designs: every one reaches it" + \
                (" (the top of the ladder: a larger push would be needed)." if top.at_top
                 else ".")
        if len(best) > 1:
            short = (f"{q}: a tie between {_names([e.design for e in best])} at {top.text} m/s"
                     + (" (the top of the ladder)" if top.at_top else "")
                     + (f", ahead of {rest[0].design} {rest[0].text} m/s" if rest else ""))
        else:
            short = f"{q}: {names} ({numbers})"
        out.append(Answer(q, names, numbers, why, short))
    return out


def _push_summary(answers: list[Answer], rows: list[Row]) -> list[str]:
    """The recommendation lines of the push questions: one per answer, or with more than
    `FEW_SCENARIOS` push groups in a stage, one per stage that counts the groups each design
    is first (or tied first) in."""
    by_stage: dict[str, list[Answer]] = {}
    for a in answers:
        by_stage.setdefault(a.question.split("(")[1].split()[0].rstrip(")"), []).append(a)
    out = []
    for stage, ans in by_stage.items():
        if len(ans) <= FEW_SCENARIOS:
            out += [a.short for a in ans]
            continue
        firsts = Counter(d for a in ans for d in a.winner.split(", "))
        sole = Counter(a.winner for a in ans if ", " not in a.winner)
        top = firsts.most_common()
        text = (f"Largest push boundary ({stage}, {len(ans)} push groups): {top[0][0]} is first "
                f"or tied first in {top[0][1]} of {len(ans)}"
                + (f" (alone in {sole[top[0][0]]})" if sole[top[0][0]] != top[0][1] else ""))
        if len(top) > 1:
            text += ", then " + ", ".join(f"{d} ({k})" for d, k in top[1:3])
        out.append(text + "; per group below")
    return out


def design_axes(rows: list[Row]) -> dict[str, dict[str, float]]:
    """Per design, its value on each Pareto axis: the mean over the scenarios of the first
    stage with a CP error (tracking, ZMP rate, variables; over its unpushed scenarios when it
    has some, since a pushed walk counts only for the designs that survive it), its best push
    boundary and its C step time; designs missing an axis are left out of that axis. Flagged
    runs (`analysis.flags`) count for no axis."""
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
    """The Pareto axes every design has and on which the designs differ (by more than the
    axis' resolution)."""
    designs = list(axes)
    out = []
    for a in AXES:
        vals = [axes[d].get(a) for d in designs]
        if len(vals) < 2 or any(v is None for v in vals):
            continue
        if not an.same(a, min(vals), max(vals)):
            out.append(a)
    return out


def _better(a: str, x: float, y: float) -> bool:
    """x is better than y on axis a by more than its resolution."""
    if an.same(a, x, y):
        return False
    return x < y if AXES[a][0] else x > y


def pareto_set(axes: dict[str, dict[str, float]], names: list[str]) -> list[str]:
    """The designs no other design dominates on the axes `names` (each minimised or
    maximised as `AXES` says): e dominates d when e is nowhere worse than d by more than the
    axis' resolution, and better by more than it on one axis at least."""
    designs = list(axes)
    out = []
    for d in designs:
        dominated = any(
            all(not _better(a, axes[d][a], axes[e][a]) for a in names)
            and any(_better(a, axes[e][a], axes[d][a]) for a in names)
            for e in designs if e != d)
        if not dominated:
            out.append(d)
    return out


def _groups(front: list[str], axes: dict[str, dict[str, float]], names: list[str]) \
        -> list[list[str]]:
    """The designs of a front grouped by equal values (within resolution) on every axis."""
    groups: list[list[str]] = []
    for d in front:
        for g in groups:
            if all(an.same(a, axes[d][a], axes[g[0]][a]) for a in names):
                g.append(d)
                break
        else:
            groups.append([d])
    return groups


def pareto_answer(rows: list[Row]) -> Answer | None:
    """The Pareto set over the axes that vary (None with fewer than two axes or designs)."""
    every = {d: v for d, v in design_axes(rows).items() if v}
    # the axes two designs or more have; the designs that lack one of them (no clean run that
    # measures it: e.g. every unpushed walk of theirs left the support) are left out, and said
    present = [a for a in AXES if sum(a in v for v in every.values()) >= 2]
    axes = {d: v for d, v in every.items() if all(a in v for a in present)}
    if len(axes) < 2:
        axes = every
    left = {d: [a for a in present if a not in v] for d, v in every.items() if d not in axes}
    names = varying_axes(axes)
    if len(names) < 2:
        return None
    front = pareto_set(axes, names)
    groups = _groups(front, axes, names)

    def entry(g):
        same = f" (= {_names(g[1:])}: equal within resolution)" if len(g) > 1 else ""
        return f"{g[0]}{same}: " + ", ".join(f"{a} {_num(axes[g[0]][a], AXES[a][1])}"
                                             for a in names)

    numbers = "; ".join(entry(g) for g in groups)
    why = (f"over {', '.join(names)} (the axes on which the designs differ; means over the "
           f"unpushed scenarios, when there are some; flagged runs left out), {len(front)} of "
           f"{len(axes)} designs are not beaten on every axis at once by another one (by more "
           "than the resolution)")
    if left:
        why += ("; left out for want of a clean run: " + "; ".join(
            f"{d} (no {', '.join(a)})" for d, a in left.items()))
    best = {}
    if len(front) > 1:
        best = {a: min(front, key=lambda d, a=a: axes[d][a] * (1 if AXES[a][0] else -1))
                for a in names}
        why += "; " + ", ".join(f"{d} is best in {a}" for a, d in best.items())
    if len(groups) == 1:
        short = (f"Pareto set: {front[0]}" + (f" (and {len(front) - 1} equal designs)"
                                              if len(front) > 1 else "")
                 + f" is not beaten on {', '.join(names)}")
    else:
        distinct = (f" ({len(groups)} distinct within the resolution)"
                    if len(groups) < len(front) else "")
        short = (f"Pareto set: {len(front)} of {len(axes)} designs{distinct} not beaten on "
                 f"{', '.join(names)} at once; the best in each: "
                 + ", ".join(f"{a} {d}" for a, d in best.items()))
    return Answer("Pareto set", ", ".join(front), numbers, why + ".", short)


def outcome_answers(rows: list[Row]) -> list[Answer]:
    """For each design alone in every scenario it ran in a stage (nothing to compare it with:
    a stage with a single design, or a stage's scenarios only that design runs): what happened
    to each of its runs, survived or fell / diverged / left the support, when and why
    (`analysis.outcome`); with more than `FEW_SCENARIOS` runs, how many survived and the first
    few that did not."""
    out = []
    for stage, srows in an.by_stage(rows).items():
        n_designs = Counter(r.scenario for r in srows)
        alone = [d for d in dict.fromkeys(r.design for r in srows)
                 if all(n_designs[r.scenario] == 1 for r in srows if r.design == d)]
        for d in alone:
            out.append(_outcome(d, stage, [r for r in srows if r.design == d]))
    return out


def _outcome(d: str, stage: str, srows: list[Row]) -> Answer:
    """What happened to the runs of design `d` in `stage` (`outcome_answers`)."""
    res = [(r, *an.outcome(r)) for r in srows]
    lost = [(r, w, why) for r, w, why in res if w != "survived"]
    if len(res) == 1:
        r, what, why = res[0]
        cp = r.metrics.get(an.RANK_METRIC)
        numbers = (f"CP error rms {_num(cp, 'mm')}" if an.finite(cp) else "no CP error")
        done, n = r.metrics.get("steps_completed"), r.metrics.get("n_steps")
        if an.finite(done) and an.finite(n):
            numbers += f", {int(done)} of {int(n)} steps walked"
        q = f"Outcome ({d}, {stage}, {r.scenario})"
        return Answer(q, what, numbers, why + ".", f"{q}: {what}: {why}")
    q = f"Outcome ({d}, {stage})"
    n_ok = len(res) - len(lost)
    parts = [f"{r.scenario}: {w} ({why})" for r, w, why in lost[:FEW_SCENARIOS]]
    if len(lost) > FEW_SCENARIOS:
        parts.append(f"and {len(lost) - FEW_SCENARIOS} more")
    numbers = f"survived {n_ok} of {len(res)} runs"
    why = ("; ".join(parts) if parts else "every run survived") + "."
    short = f"{q}: survived {n_ok} of {len(res)}" + (
        f"; {lost[0][0].scenario}: {lost[0][1]} ({lost[0][2]})"
        + (f" and {len(lost) - 1} more" if len(lost) > 1 else "") if lost else "")
    return Answer(q, f"{n_ok} of {len(res)} survived", numbers, why, short)


def verdict(rows: list[Row]) -> list[Answer]:
    """Every question the rows can answer, in the order of the module docstring, then the
    outcome of the stages with a single design."""
    out = metric_answers(rows, an.RANK_METRIC) + metric_answers(rows, "zmp_rate_rms")
    out += push_answers(rows)
    out += [a for a in metric_answers(rows, an.C_STEP_METRIC) if a.question.endswith("(codegen)")]
    p = pareto_answer(rows)
    return out + ([p] if p else []) + outcome_answers(rows)


def recommendations(answers: list[Answer], rows: list[Row]) -> list[str]:
    """The verdict's first block: one line per question (`Answer.short`), the push questions
    of a stage with many push groups in one line (`_push_summary`)."""
    push = [a for a in answers if a.question.startswith(("Largest push boundary",
                                                          "Push boundary"))]
    out, done = [], False
    for a in answers:
        if a in push:
            if not done:
                out += _push_summary(push, rows)
                done = True
            continue
        out.append(a.short or f"{a.question}: {a.winner}")
    return out
