"""Schedule tables: the paper's tables and their derived figures; validation errors."""

import numpy as np
import pytest

from workbench.config.schedule import (
    Schedule,
    blocked,
    geometric,
    load_schedule,
    named_tables,
    uniform,
)
from workbench.errors import SpecError


def test_named_tables_ship():
    assert {"uniform_40ms_x40", "uniform_80ms_x20", "table1", "table2_3"} <= set(named_tables())


def test_uniform_designs_a_and_b():
    a, b = load_schedule("uniform_40ms_x40"), load_schedule("uniform_80ms_x20")
    assert (a.n_vars_per_axis, a.n_pred, a.horizon) == (40, 40, 1.6)
    assert (b.n_vars_per_axis, b.n_pred, b.horizon) == (20, 20, 1.6)
    assert np.all(a.q == 1) and np.all(a.r == 0.1)


def test_table1_fits_the_paper():
    s = load_schedule("table1")
    # 10 x1, 40 x2, 80 x4, 160 x1, 320 x1 = 890 ms = 89 samples of 10 ms, 9 variables per axis
    np.testing.assert_allclose(s.control_periods * 1e3, [10, 40, 40, 80, 80, 80, 80, 160, 320])
    assert (s.n_vars_per_axis, s.n_pred, s.horizon) == (9, 89, 0.89)
    assert np.allclose(s.prediction_dts, 0.01)
    # each control sample owns period / 10 ms prediction samples
    counts = np.bincount(s.control_of_pred)
    np.testing.assert_array_equal(counts, [1, 4, 4, 8, 8, 8, 8, 16, 32])


def test_tables_2_and_3_fit_the_paper():
    s = load_schedule("table2_3")
    np.testing.assert_allclose(s.control_periods * 1e3, [5, 5, 40, 40, 160, 160, 160, 320])
    assert (s.n_vars_per_axis, s.n_vars, s.n_pred, s.horizon) == (8, 16, 90, 0.89)
    np.testing.assert_allclose(s.prediction_dts, [0.005] * 2 + [0.01] * 88)
    # Table 3: groups of 1, 1, 8, 16, 16, 16, 32 prediction samples
    groups = [(1, 1.0), (1, 1.0), (8, 2.0), (16, 4.0), (16, 6.0), (16, 8.0), (32, 100.0)]
    expected_q = np.concatenate([np.full(n, q) for n, q in groups])
    np.testing.assert_array_equal(s.q, expected_q)
    np.testing.assert_array_equal(s.r, [0.2, 0.5, 10, 10, 10, 10, 10, 10])


def _same_schedule(a, b):
    """a and b: Schedules with the same rows and derived arrays (names may differ)."""
    assert type(a) is Schedule and type(b) is Schedule
    assert a.to_dict()["rows"] == b.to_dict()["rows"]
    for k in ("control_periods", "prediction_dts", "control_of_pred", "q", "r"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)


def test_constructors_return_schedules_equal_to_the_shipped_tables():
    _same_schedule(uniform(0.04, 40), load_schedule("uniform_40ms_x40"))
    _same_schedule(uniform(0.08, 20), load_schedule("uniform_80ms_x20"))
    _same_schedule(blocked([0.01, 0.04, 0.08, 0.16, 0.32], [1, 2, 4, 1, 1], 0.01),
                   load_schedule("table1"))
    g = geometric(0.01, 2.0, 6, 0.01)
    _same_schedule(g, blocked([0.01, 0.02, 0.04, 0.08, 0.16, 0.32], [1] * 6, 0.01))
    np.testing.assert_allclose(g.control_periods, [0.01, 0.02, 0.04, 0.08, 0.16, 0.32])
    assert (g.n_pred, g.horizon) == (63, 0.63)


def test_weight_overrides_and_terminal_weight():
    s = load_schedule("table1").with_weights(q=2.0, r=0.5, q_terminal=50.0)
    assert np.all(s.q[:-1] == 2.0) and s.q[-1] == 50.0 and np.all(s.r == 0.5)


ROW = {"control_period": 0.04, "control_samples": 2, "prediction_dt": 0.01, "q": 1.0, "r": 0.1}


@pytest.mark.parametrize("change, key, words", [
    ({"control_period": 0.0}, "rows[0].control_period", "positive duration"),
    ({"control_period": -0.04}, "rows[0].control_period", "positive duration"),
    ({"prediction_dt": 0.0}, "rows[0].prediction_dt", "positive duration"),
    ({"control_period": 0.035}, "rows[0].control_period", "multiple of prediction_dt"),
    ({"control_samples": 0}, "rows[0].control_samples", "positive integer"),
    ({"control_samples": 1.5}, "rows[0].control_samples", "positive integer"),
    ({"q": [1.0, 2.0, 3.0]}, "rows[0].q", "list of 8"),
    ({"r": [0.1, 0.1, 0.1]}, "rows[0].r", "list of 2"),
    ({"r": 0.0}, "rows[0].r", "positive weights"),
    ({"bogus": 1}, "rows[0].bogus", "row keys"),
])
def test_schedule_validation_names_key_and_expectation(change, key, words):
    with pytest.raises(SpecError) as e:
        Schedule([{**ROW, **change}], source="my_table.toml")
    msg = str(e.value)
    assert msg.startswith("my_table.toml: " + key + ": expected")
    assert words in msg


def test_q_per_control_sample_expands_to_prediction_samples():
    s = Schedule([{**ROW, "q": [3.0, 5.0]}])
    np.testing.assert_array_equal(s.q, [3, 3, 3, 3, 5, 5, 5, 5])


def test_unknown_table_name_lists_the_known_ones():
    with pytest.raises(SpecError, match="table1"):
        load_schedule("table9", "study.toml")
