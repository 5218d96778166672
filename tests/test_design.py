"""Design and scenario validation: one clear error naming the file, the key, the expectation."""

import numpy as np
import pytest

from workbench.config import KEYS, Design, Scenario
from workbench.errors import SpecError


def test_defaults_are_the_paper_forward_walk():
    d = Design.from_dict({})
    assert d.make_walk().duration == pytest.approx(11.0)
    assert d.omega == pytest.approx((9.81 / 0.8) ** 0.5)
    assert d.mpc.solve_period == pytest.approx(0.01)  # first control period of Table 1
    assert set(d.to_dict()) >= set(KEYS)


def test_nested_and_dotted_forms_are_the_same_design():
    a = Design.from_dict({"mpc": {"schedule": "table2_3", "r": 0.3}, "walk": {"n_steps": 3}})
    b = Design.from_dict({"mpc.schedule": "table2_3", "mpc.r": 0.3, "walk.n_steps": 3})
    assert a.to_dict() == b.to_dict()


@pytest.mark.parametrize("d, key, words", [
    ({"mpc.shedule": "table1"}, "mpc.shedule", "did you mean 'mpc.schedule'"),
    ({"mpc.solver": "cplex"}, "mpc.solver", "one of daqp"),
    ({"mpc.terminal": "soft"}, "mpc.terminal", "one of none, weight, hard"),
    ({"model.z_com": -0.8}, "model.z_com", "positive"),
    ({"model.z_com": "high"}, "model.z_com", "finite number"),
    ({"walk.n_steps": 2.5}, "walk.n_steps", "integer"),
    ({"walk.t_ds": -0.1}, "walk.t_ds", "non-negative"),
    ({"walk.lateral": 0.05}, "walk.lateral", "feet would overlap"),
    ({"mpc.solve_period": 0.02}, "mpc.solve_period", "at most the first control period"),
    ({"mpc.solve_period": 0.0025}, "mpc.solve_period", "multiple of sim.dt"),
    ({"mpc.schedule": "table7"}, "mpc.schedule", "named table"),
    ({"mpc.schedule": {"rows": [{"control_period": 0.03, "control_samples": 2,
                                 "prediction_dt": 0.02}]}}, "rows[0].control_period",
     "multiple of prediction_dt"),
    ({"mpc.preview": 0}, "mpc.preview", "positive integer or 'all'"),
])
def test_bad_design_input(d, key, words):
    with pytest.raises(SpecError) as e:
        Design.from_dict(d, source="studies/my.toml")
    msg = str(e.value)
    assert msg.startswith("studies/my.toml") and f": {key}: expected" in msg and words in msg
    assert "\n" not in msg


@pytest.mark.parametrize("sc, words", [
    ({"pushes": [{"t": 1.0}]}, "exactly one of dv"),
    ({"pushes": [{"t": 1.0, "dv": [0.1]}]}, "list [x, y]"),
    ({"pushes": [{"t": -1.0, "dv": [0.1, 0]}]}, "time >= 0"),
    ({"pushes": [{"t": 1.0, "force": [10, 0]}]}, "positive duration"),
    ({"pushes": [{"t": 1.0, "dv": [0, 0.1], "when": 2}]}, "one of t, dv"),
])
def test_bad_scenario_input(sc, words):
    with pytest.raises(SpecError, match="my.toml") as e:
        Scenario.from_dict({"name": "s", **sc}, source="my.toml")
    assert words in str(e.value)


def test_scenario_round_trip():
    d = {"name": "push", "pushes": [{"t": 2.0, "dv": [0.0, 0.1]},
                                    {"t": 3.0, "force": [50.0, 0.0], "duration": 0.1}]}
    assert Scenario.from_dict(d).to_dict() == d


def test_walk_with_overlapping_footprints_is_refused_with_the_key():
    with pytest.raises(SpecError, match=r"study.toml: walk: expected a consistent walk .*overlap"):
        Design.from_dict({"walk.kind": "footprints", "walk.footprints": [
            [0, -0.095, 0], [0, 0.095, 0], [0.05, 0.03, 0]]}, source="study.toml")


def test_an_initial_double_support_too_short_for_the_reference_is_refused():
    # the CP reference's initial ZMP divides by 1 - exp(-omega t_init): at 1e-300 s that is 0
    # (found by tests/test_properties.py); 10 ms is the shortest accepted
    from workbench.model.reference import CPReference

    with pytest.raises(SpecError, match=r"walk.t_init: expected a positive number in \[0.01"):
        Design.from_dict({"walk.t_init": 1e-300})
    d = Design.from_dict({"walk.t_init": 0.01})
    ref = CPReference(d.make_walk(), d.omega, d.mpc.preview)
    assert np.all(np.isfinite(ref.xi(np.linspace(0.0, 0.05, 11), t_now=0.0)))
