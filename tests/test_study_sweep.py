"""Sweep expansion: grid, zip, seeded random, schedule families; the README example loads."""

import re
from pathlib import Path

import pytest

from workbench.config.schedule import schedule_from_dict
from workbench.errors import SpecError
from workbench.study import parse_study
from workbench.study.families import expand_family
from workbench.study.sweep import expand_sweep

ROOT = Path(__file__).resolve().parents[1]


def values(points, key):
    return [p[key].value for p in points]


def test_grid_is_the_cartesian_product_first_axis_slowest():
    pts = expand_sweep({"kind": "grid", "axes": {"a": [1, 2], "b": ["x", "y", "z"]}}, "s.toml")
    assert len(pts) == 6
    assert values(pts, "a") == [1, 1, 1, 2, 2, 2]
    assert values(pts, "b") == ["x", "y", "z"] * 2


def test_zip_pairs_the_ith_values_and_rejects_unequal_lengths():
    pts = expand_sweep({"kind": "zip", "axes": {"a": [1, 2, 3], "b": [4, 5, 6]}}, "s.toml")
    assert [(p["a"].value, p["b"].value) for p in pts] == [(1, 4), (2, 5), (3, 6)]
    with pytest.raises(SpecError, match="sweep.axes"):
        expand_sweep({"kind": "zip", "axes": {"a": [1, 2], "b": [4]}}, "s.toml")


def test_random_is_reproducible_by_seed_and_respects_bounds():
    spec = {"kind": "random", "samples": 50, "seed": 7,
            "axes": {"r": {"low": 0.01, "high": 10.0, "log": True},
                     "n": {"low": 2, "high": 4, "integer": True},
                     "t": ["none", "weight"]}}
    a, b = expand_sweep(spec, "s.toml"), expand_sweep(spec, "s.toml")
    c = expand_sweep({**spec, "seed": 8}, "s.toml")
    assert values(a, "r") == values(b, "r")
    assert values(a, "r") != values(c, "r")
    assert all(0.01 <= r <= 10.0 for r in values(a, "r"))
    # log-uniform: about half of the draws below the geometric mean 0.316
    assert 10 < sum(r < 0.316 for r in values(a, "r")) < 40
    assert set(values(a, "n")) == {2, 3, 4}
    assert set(values(a, "t")) == {"none", "weight"}


def test_families_meet_budget_and_horizon_exactly():
    tables = expand_family({"family": "geometric", "n_vars": 9, "horizon": 0.89,
                            "first_period": [0.01, 0.02, 0.04]}, "s.toml", "k")
    tables += expand_family({"family": "first_block", "n_vars": 8, "horizon": 1.2,
                             "first_period": 0.01, "first_count": [1, 2, 3]}, "s.toml", "k")
    assert len(tables) == 6
    for t in tables:
        sched = schedule_from_dict(t.value, "s.toml")
        periods = sched.control_periods
        assert sched.n_vars_per_axis == (9 if "n9" in t.label else 8)
        assert sched.horizon == pytest.approx(0.89 if "n9" in t.label else 1.2, abs=1e-9)
        assert all(b >= a - 1e-12 for a, b in zip(periods, periods[1:])), t.label


def test_design_names_and_hashes_follow_the_axes():
    text = """
[study]
name = "s"
[base]
walk.n_steps = 1
[[designs]]
name = "C"
mpc.schedule = "table1"
[sweep]
axes."mpc.r" = [0.1, 1.0]
"""
    study = parse_study(text, "s.toml")
    assert [d.name for d in study.designs] == ["C[r=0.1]", "C[r=1]"]
    again = parse_study(text.replace("[0.1, 1.0]", "[0.1, 2.0]"), "s.toml")
    assert study.designs[0].hash == again.designs[0].hash
    assert study.designs[1].hash != again.designs[1].hash
    renamed = parse_study(text.replace('name = "C"', 'name = "X"'), "s.toml")
    assert [d.hash for d in renamed.designs] == [d.hash for d in study.designs]


def test_annotated_example_in_studies_readme_loads():
    text = (ROOT / "studies" / "README.md").read_text()
    example = re.findall(r"```toml\n(.*?)```", text, re.DOTALL)[0]
    study = parse_study(example, "studies/README.md", ROOT / "studies")
    assert [d.name for d in study.designs] == ["C[r=0.05]", "C[r=0.5]", "custom[r=0.05]",
                                               "custom[r=0.5]"]
    assert len(study.jobs("out")) == 8
    assert study.designs[2].params["mpc.schedule"]["rows"][0]["control_samples"] == 3


@pytest.mark.parametrize("name", sorted(p.name for p in (ROOT / "studies").glob("*.toml")))
def test_shipped_studies_load(name):
    from workbench.study import load_study

    study = load_study(ROOT / "studies" / name)
    assert study.designs and study.scenarios
    if name == "schedule_sweep.toml":
        assert len(study.designs) >= 30


def test_blocks_family_is_the_exhaustive_search_space_and_contains_table1():
    from workbench.config.schedule import load_schedule

    tables = expand_family({"family": "blocks", "n_vars": 9, "horizon": 0.89}, "s.toml", "k")
    assert len(tables) == 15
    table1 = load_schedule("table1").to_dict()["rows"]
    assert sum(schedule_from_dict(t.value, "s").to_dict()["rows"] == table1 for t in tables) == 1
    for t in tables:
        sched = schedule_from_dict(t.value, "s.toml")
        assert sched.n_vars_per_axis == 9
        assert sched.horizon == pytest.approx(0.89, abs=1e-9)
