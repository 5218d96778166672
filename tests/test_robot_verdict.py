"""A study with a robot axis: the verdict ranks the designs of each robot and says in one line
whether the winner is the same on every robot (ties are ties); checked on rows with chosen
metrics and on a tiny real study of two robots against a ranking computed here from the
stored metrics."""

from __future__ import annotations

from workbench.report.robot_verdict import robot_recommendations, robot_verdict
from workbench.study import LocalExecutor, parse_study, run_study
from workbench.study.result import OK
from workbench.study.store import Row

ROBOTS = {"talos": (0.87, 0.2), "g1": (0.64, 0.15)}


def row(design, robot, scenario="nominal", pushes=(), **metrics):
    z, stride = ROBOTS[robot]
    name = f"{design}[model={robot},stride={stride:g}]"
    params = {"mpc.schedule": design, "robot.model": f"/m/{robot}.toml", "model.z_com": z,
              "walk.stride": stride, "model.mass": 60.0, "walk.n_steps": 3}
    return Row(design_hash=name, stage="nominal", scenario_hash=scenario, design=name,
               scenario=scenario, params=params,
               scenario_params={"name": scenario, "pushes": list(pushes)}, status=OK,
               metrics=metrics, error=None, artifacts={}, wall_s=1.0, started_at=0.0,
               finished_at=1.0, host="h", version="v")


def across(rows, question):
    return next(a for a in robot_verdict(rows) if a.question == question)


def test_a_tie_on_one_robot_and_a_win_on_the_other_is_the_same_winner():
    # talos: A 2.000 and C 2.005 mm tie (0.005 mm apart, within 0.01 mm); g1: C alone first
    rows = [row("A", "talos", cp_err_rms_mm=2.000), row("C", "talos", cp_err_rms_mm=2.005),
            row("D", "talos", cp_err_rms_mm=3.0), row("A", "g1", cp_err_rms_mm=3.0),
            row("C", "g1", cp_err_rms_mm=2.5), row("D", "g1", cp_err_rms_mm=2.9)]
    a = across(rows, "Best CP tracking (nominal, across robots)")
    assert a.winner == "C"
    assert a.short.startswith("Best CP tracking (nominal, across robots): first or tied first "
                              "on every robot: C")
    assert a.numbers == "talos: A 2 = C 2 < D 3 mm; g1: C 2.5 < D 2.9 < A 3 mm"
    # each robot's own verdict follows, and only the lines across robots lead
    qs = [x.question for x in robot_verdict(rows)]
    assert "Best CP tracking (nominal) on talos" in qs and "Best CP tracking (nominal) on g1" in qs
    lines = robot_recommendations(robot_verdict(rows), rows)
    assert lines[0].startswith("Does the best design change with the robot? On 2 robots "
                               "(talos, g1): the same in 1 of 1 questions: Best CP tracking")
    assert all("across robots" in ln for ln in lines[1:])


def test_the_winner_changes_with_the_robot():
    rows = [row("A", "talos", cp_err_rms_mm=2.0), row("C", "talos", cp_err_rms_mm=2.5),
            row("A", "g1", cp_err_rms_mm=3.0), row("C", "g1", cp_err_rms_mm=2.5)]
    a = across(rows, "Best CP tracking (nominal, across robots)")
    assert "the winner changes with the robot: talos A; g1 C" in a.short
    # push ladders: C survives 0.2 on talos (the top: ">= 0.2"), A and C both 0.1 on g1 (a tie)
    push = [((0.0, 0.1), True, True, True, True), ((0.0, 0.2), False, True, False, False)]
    for dv, a_talos, c_talos, a_g1, c_g1 in push:
        s = f"push_{dv[1]:g}"
        p = [{"t": 1.4, "dv": list(dv)}]
        for d, rb, ok in (("A", "talos", a_talos), ("C", "talos", c_talos), ("A", "g1", a_g1),
                          ("C", "g1", c_g1)):
            rows.append(row(d, rb, s, p, cp_err_rms_mm=3.0 if ok else 500.0, diverged=not ok))
    b = across(rows, "Largest push boundary (nominal, across robots)")
    assert b.short.startswith("Largest push boundary (nominal, across robots): first or tied "
                              "first on every robot: C (talos >= 0.2 m/s, g1 0.1 m/s)")
    head = robot_recommendations(robot_verdict(rows), rows)[0]
    assert head == ("Does the best design change with the robot? On 2 robots (talos, g1): the "
                    "same in 1 of 2 questions: Largest push boundary (nominal) C; it changes in "
                    "1: Best CP tracking (nominal)")


STUDY = """
[study]
name = "two_robots"
stages = ["nominal"]
[base]
walk.n_steps = 2
walk.t_final = 0.5
mpc.terminal = "none"
[[designs]]
name = "A"
mpc.schedule = "uniform_40ms_x40"
[[designs]]
name = "C"
mpc.schedule = "table1"
[sweep]
kind = "zip"
[sweep.axes]
"robot.model" = ["talos", "g1"]
"walk.stride" = [0.2, 0.15]
[[scenarios]]
name = "nominal"
"""


def _tie(a: float, b: float) -> bool:
    """docs/results.md: CP errors within 0.01 mm or 0.1 % are a tie."""
    return abs(a - b) <= max(0.01, 1e-3 * max(abs(a), abs(b)))


def test_tiny_study_of_two_robots_names_each_robots_winner(tmp_path):
    from workbench.study.store import Store

    out = tmp_path / "out"
    run_study(parse_study(STUDY, "two_robots.toml"), out, LocalExecutor(2), progress=False)
    with Store(out, create=False) as store:
        rows = store.rows()
    assert len(rows) == 4 and all(r.ok for r in rows)
    # by hand: per robot (the sweep label in the name), the designs by CP error, the first and
    # its ties
    firsts, ranking = {}, {}
    for rb in ("talos", "g1"):
        mine = sorted((r for r in rows if f"[model={rb}," in r.design),
                      key=lambda r: r.metrics["cp_err_rms_mm"])
        ranking[rb] = [r.design.split("[")[0] for r in mine]
        best = mine[0].metrics["cp_err_rms_mm"]
        firsts[rb] = {r.design.split("[")[0] for r in mine
                      if _tie(r.metrics["cp_err_rms_mm"], best)}
    a = across(rows, "Best CP tracking (nominal, across robots)")
    for rb, order in ranking.items():
        assert f"{rb}: {order[0]} " in a.numbers
    common = firsts["talos"] & firsts["g1"]
    if common:
        assert ("the same winner on every robot" in a.short
                or "first or tied first on every robot" in a.short)
        assert set(a.winner.split(", ")) == common
    else:
        assert (f"the winner changes with the robot: talos {', '.join(sorted(firsts['talos']))}"
                in a.short)


def test_robot_axis_example_of_studies_readme_loads():
    """studies/README.md's robot-axis example: 4 designs, each with its robot's numbers, the
    nominal stage on all, the dart stage on C only; a stage repeating another's jobs is
    refused."""
    import re
    from pathlib import Path

    import pytest

    from workbench.errors import SpecError

    root = Path(__file__).resolve().parents[1]
    text = (root / "studies" / "README.md").read_text()
    example = next(b for b in re.findall(r"```toml\n(.*?)```", text, re.DOTALL)
                   if 'name = "two_robots"' in b)
    study = parse_study(example, "studies/README.md", root / "studies")
    assert [d.name for d in study.designs] == [
        "A[model=talos,stride=0.2]", "A[model=g1,stride=0.15]", "C[model=talos,stride=0.2]",
        "C[model=g1,stride=0.15]"]
    assert {d.params["model.z_com"] for d in study.designs} == {0.87, 0.64}   # models/*.toml
    jobs = study.jobs("out")
    assert sum(j.stage == "nominal" for j in jobs) == 8
    assert sorted(j.design for j in jobs if j.stage == "dart") == [
        "C[model=g1,stride=0.15]", "C[model=talos,stride=0.2]"]
    twice = example.replace('designs = ["C*"], scenarios = ["nominal"]',
                            'scenarios = ["nominal"] }, { name = "dart", designs = ["C*"]')
    with pytest.raises(SpecError, match="study.stages"):
        parse_study(twice, "studies/README.md", root / "studies")
    with pytest.raises(SpecError, match=r"study.stages\[1\].designs"):
        parse_study(example.replace('["C*"]', '["E*"]'), "studies/README.md", root / "studies")


def test_ranked_tables_rank_each_robots_designs_among_themselves():
    from workbench.report.build import _rank_tables
    from workbench.report.document import Document

    rows = [row("A", "talos", cp_err_rms_mm=2.0), row("C", "talos", cp_err_rms_mm=2.5),
            row("A", "g1", cp_err_rms_mm=3.0), row("C", "g1", cp_err_rms_mm=1.5)]
    doc = Document("t")
    _rank_tables(rows, doc)
    (_, headers, lines), = [b for b in doc.blocks if b[0] == "table"]
    assert [getattr(h, "label", h) for h in headers[:3]] == ["rank", "robot", "design"]
    # talos: A before C; g1: C (1.5 mm, better than any talos run) first of its own robot only
    assert [ln[:3] for ln in lines] == [[1, "talos", "A[model=talos,stride=0.2]"],
                                        [2, "talos", "C[model=talos,stride=0.2]"],
                                        [1, "g1", "C[model=g1,stride=0.15]"],
                                        [2, "g1", "A[model=g1,stride=0.15]"]]
