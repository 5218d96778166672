"""Property-based tests (issue 11): arbitrary schedules, walks, designs and study files, valid
and invalid, in the TOML forms users write.

Whatever the input, `Design.from_dict`, `Schedule` and `parse_study` raise nothing but a
one-line `SpecError`; a valid design runs (a short walk on the CP model); and the invariants
hold: a schedule's horizon is the sum of its blocks, every support polygon contains its feet
centres, and the CP reference ends at the midpoint of the final feet. The examples are bounded
and derandomized (a fixed profile, the same examples on every run and in CI).
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from workbench.config import Design, Scenario
from workbench.config.schedule import Schedule, schedule_from_dict
from workbench.errors import SpecError
from workbench.model.polygons import distance_outside
from workbench.model.reference import CPReference
from workbench.sim.nominal import simulate_nominal
from workbench.study.spec import parse_study

PROFILE = dict(deadline=None, derandomize=True, database=None,
               suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
SRC = "studies/prop.toml"


def only_spec_error(fn, *args, **kw):
    """Call fn; return its result, or None after a one-line `SpecError` naming SRC."""
    try:
        return fn(*args, **kw)
    except SpecError as e:
        msg = str(e)
        assert "\n" not in msg and msg.startswith(SRC + ": "), msg
        return None


# --- values users write ---------------------------------------------------------------------
weird_numbers = st.sampled_from([math.nan, math.inf, -math.inf, 0, -1, 0.0, -0.0, 1e308, -1e308,
                                 10**30, 2**63, 40, 800.0, 1e-300, 5e-324])
garbage = st.one_of(
    st.booleans(), st.text(max_size=8), weird_numbers,
    st.lists(st.integers(-3, 3), max_size=3), st.dictionaries(st.text(max_size=4),
                                                              st.integers(), max_size=2))
anything = st.one_of(garbage, st.floats(allow_nan=True, allow_infinity=True),
                     st.integers(-10**6, 10**6))
periods = st.sampled_from([0.005, 0.01, 0.02, 0.04, 0.08])


@st.composite
def valid_rows(draw):
    """Rows of a valid schedule: control_period a multiple of prediction_dt, within limits."""
    rows = []
    for _ in range(draw(st.integers(1, 3))):
        dt = draw(periods)
        m = draw(st.integers(1, 4))
        rows.append({"control_period": dt * m, "control_samples": draw(st.integers(1, 8)),
                     "prediction_dt": dt, "q": draw(st.floats(0.0, 10.0)),
                     "r": draw(st.floats(1e-3, 10.0))})
    return rows


@st.composite
def any_rows(draw):
    """Valid rows with, sometimes, one key replaced, dropped or added."""
    rows = draw(valid_rows())
    how = draw(st.sampled_from(["keep", "replace", "drop", "add", "not_a_table"]))
    i = draw(st.integers(0, len(rows) - 1))
    key = draw(st.sampled_from(sorted(rows[i])))
    if how == "replace":
        rows[i][key] = draw(anything)
    elif how == "drop":
        del rows[i][key]
    elif how == "add":
        rows[i][draw(st.sampled_from(["controlperiod", "Q", "n"]))] = 1
    elif how == "not_a_table":
        rows[i] = draw(garbage)
    return rows


# --- schedules ------------------------------------------------------------------------------
@settings(max_examples=150, **PROFILE)
@given(any_rows())
def test_schedule_never_raises_but_spec_error_and_horizon_is_sum_of_blocks(rows):
    sched = only_spec_error(Schedule, rows, "prop", SRC)
    if sched is None:
        return
    durations = [r.control_period * r.control_samples for r in sched.rows]
    assert math.isclose(sched.horizon, sum(durations), rel_tol=1e-12)
    assert sched.n_vars_per_axis == sum(r.control_samples for r in sched.rows)
    assert sched.n_pred == sum(r.control_samples * r.pred_per_control for r in sched.rows)
    starts, times = sched.control_starts(), sched.prediction_times()
    assert len(starts) == sched.n_vars_per_axis and starts[0] == 0.0
    assert len(times) == sched.n_pred and math.isclose(times[-1], sched.horizon, rel_tol=1e-12)
    assert np.all(np.diff(starts) > 0) and np.all(np.diff(times) > 0)
    # the control samples start on the prediction grid, in order
    assert all(np.isclose(times, s).any() or s == 0.0 for s in starts)


@settings(max_examples=60, **PROFILE)
@given(st.dictionaries(st.sampled_from(["name", "description", "rows", "row", "Rows"]),
                       st.one_of(garbage, any_rows()), max_size=3))
def test_schedule_file_tables_never_raise_but_spec_error(data):
    only_spec_error(schedule_from_dict, data, SRC)


# --- designs and walks ----------------------------------------------------------------------
PLAUSIBLE = {
    "walk.kind": st.sampled_from(["straight", "turning"]),
    "walk.n_steps": st.integers(1, 3),
    "walk.stride": st.floats(0.0, 0.35),
    "walk.lateral": st.floats(0.16, 0.3),
    "walk.yaw_per_step": st.floats(-0.4, 0.4),
    "walk.first": st.sampled_from(["left", "right"]),
    "walk.t_init": st.floats(0.3, 1.5),
    "walk.t_ds": st.floats(0.0, 0.3),
    "walk.t_ss": st.floats(0.3, 1.0),
    "walk.t_final": st.floats(0.0, 0.5),
    "model.z_com": st.floats(0.5, 1.2),
    "model.foot_length": st.floats(0.1, 0.25),
    "model.foot_width": st.floats(0.05, 0.14),
    "mpc.schedule": st.one_of(st.sampled_from(["table1", "uniform_80ms_x20"]),
                              valid_rows().map(lambda rows: {"rows": rows})),
    "mpc.terminal": st.sampled_from(["none", "weight"]),
    "mpc.ds_polygon": st.sampled_from(["box", "hull"]),
    "mpc.preview": st.one_of(st.integers(1, 4), st.just("all")),
}
ALL_KEYS = sorted(PLAUSIBLE) + ["name", "model.g", "model.mass", "mpc.q", "mpc.r", "sim.dt",
                                "sim.duration", "mpc.solve_period", "walk.footprints",
                                "mpc.solver", "mpc.solver_options", "nosuch", "walk.nosuch",
                                "mpc.sched", "dart", "codegen"]


def nest(flat: dict) -> dict:
    """Dotted keys -> nested tables, as users write ``[base.walk] n_steps = ...``."""
    out: dict = {}
    for k, v in flat.items():
        *head, last = k.split(".")
        d = out
        for h in head:
            nxt = d.setdefault(h, {})
            if not isinstance(nxt, dict):  # a garbage value took the section's place
                break
            d = nxt
        else:
            d[last] = v
    return out


@st.composite
def plausible_design(draw):
    return {k: draw(s) for k, s in PLAUSIBLE.items() if draw(st.booleans())}


@st.composite
def any_design(draw):
    d = draw(plausible_design())
    for k in draw(st.lists(st.sampled_from(ALL_KEYS), max_size=3)):
        d[k] = draw(anything)
    if draw(st.booleans()):
        d["walk.kind"] = "footprints"
        d["walk.footprints"] = draw(st.lists(
            st.one_of(st.lists(st.floats(-2, 2), min_size=3, max_size=3),
                      st.lists(anything, max_size=4)), max_size=5))
    return nest(d) if draw(st.booleans()) else d


def check_walk_invariants(design: Design) -> None:
    walk = design.make_walk()
    n = walk.n_steps
    for index in range(2 * n + 2):
        centres = np.array([f.center for f in walk.phase_feet(index)])
        for mode in ("box", "hull"):
            verts = walk.polygon_of_phase(index, mode)
            assert np.all(distance_outside(centres, verts) <= 1e-12), (index, mode)
    f = walk.footprints
    mid = 0.5 * (f[n].center + f[n + 1].center)
    ref = CPReference(walk, design.omega, design.mpc.preview)
    for t_end in (walk.duration, walk.duration + 5.0):
        np.testing.assert_allclose(ref.xi([t_end], t_now=t_end)[0], mid, rtol=0, atol=1e-12)
    # the reference starts at the midpoint of the initial feet
    np.testing.assert_allclose(ref.xi([0.0], t_now=0.0)[0], 0.5 * (f[0].center + f[1].center),
                               rtol=0, atol=1e-12)


@settings(max_examples=300, **PROFILE)
@given(any_design())
def test_design_never_raises_but_spec_error(d):
    design = only_spec_error(Design.from_dict, d, source=SRC)
    if design is not None:
        check_walk_invariants(design)


@settings(max_examples=60, **PROFILE)
@given(plausible_design())
def test_plausible_walk_invariants(d):
    design = only_spec_error(Design.from_dict, d, source=SRC)
    if design is not None:  # footprints may overlap (a refusal naming the walk)
        check_walk_invariants(design)


@settings(max_examples=20, **PROFILE)
@given(plausible_design(), st.floats(0.0, 0.1), st.booleans())
def test_valid_design_runs_a_short_walk(d, dv, push):
    d.update({"walk.n_steps": 1, "walk.t_final": 0.2, "walk.t_init": 0.3,
              "mpc.backend": "python"})
    design = only_spec_error(Design.from_dict, d, source=SRC)
    if design is None:
        return
    scen = Scenario.from_dict({"name": "p", "pushes": [{"t": 0.2, "dv": [0.0, dv]}]}
                              if push else None, SRC)
    m = simulate_nominal(design, scen).metrics
    assert m["n_solves"] > 0 and m["failed_count"] == 0
    if not m["diverged"]:  # ran the whole walk, every number finite
        assert math.isclose(m["sim_time_s"], design.duration, abs_tol=2 * design.sim.dt)
        assert all(math.isfinite(v) for v in m.values() if isinstance(v, float))
    sched = design.schedule
    if not push and 0 < sched.r.max() <= sched.q.max() and sched.horizon >= 0.2:
        # a valid design that weighs its CP over a horizon of some length, at least as much as
        # its ZMP changes, does not lose its own nominal walk (preview 1 or t_ds = 0 track it
        # loosely: 16 mm at the end has been seen; q = 0 everywhere tracks nothing, a 5 ms
        # horizon with r = q diverges, and r = 4 q over 0.24 s lets the CP run off: 199 mm in
        # 2.3 s, growing)
        assert not m["diverged"] and m["cp_err_final_mm"] < 50.0, m


# --- study files ----------------------------------------------------------------------------
def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) \
            else repr(v)
    if isinstance(v, str):
        return '"' + v.encode("unicode_escape").decode().replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f'"{k}" = {toml_value(x)}' for k, x in v.items()) + "}"
    raise TypeError(v)


@st.composite
def study_text(draw):
    base = draw(any_design())
    lines = ["[study]", f'name = {toml_value(draw(st.sampled_from(["s", "", "a b", "x"])))}']
    if draw(st.booleans()):
        stages = draw(st.sampled_from([["nominal"], ["nope"], [], 3]))
        lines.append(f"stages = {toml_value(stages)}")
    if draw(st.booleans()):
        lines.append(f"timeout_s = {toml_value(draw(st.one_of(weird_numbers, st.just(60))))}")
    lines.append("[base]")
    lines += [f'"{k}" = {toml_value(v)}' for k, v in base.items()]
    if draw(st.booleans()):
        key = draw(st.sampled_from(["walk.stride", "mpc.schedule", "walk.t_ss", "bogus"]))
        vals = draw(st.lists(anything, min_size=0, max_size=3))
        lines += ["[sweep]", f'kind = {toml_value(draw(st.sampled_from(["grid", "zip", "x"])))}',
                  "[sweep.axes]", f'"{key}" = {toml_value(vals)}']
    for _ in range(draw(st.integers(0, 2))):
        push = {"t": draw(st.one_of(st.floats(0, 20), weird_numbers)),
                "dv": draw(st.one_of(st.lists(st.floats(-0.3, 0.3), min_size=2, max_size=2),
                                     anything))}
        if draw(st.booleans()):
            push[draw(st.sampled_from(["force", "duration", "when"]))] = draw(anything)
        lines += ["[[scenarios]]", f'name = {toml_value(draw(st.sampled_from(["p", "q"])))}',
                  f"pushes = [{toml_value(push)}]"]
    text = "\n".join(lines) + "\n"
    how = draw(st.sampled_from(["keep", "keep", "truncate", "bytes"]))
    if how == "truncate":
        text = text[: draw(st.integers(0, len(text)))]
    elif how == "bytes":
        text = draw(st.binary(max_size=40)).decode("latin-1") + text
    return text


@settings(max_examples=300, **PROFILE)
@given(study_text())
def test_study_file_never_raises_but_spec_error(text):
    study = only_spec_error(parse_study, text, SRC)
    if study is not None:
        for point in study.designs:
            check_walk_invariants(Design.from_dict(point.params, source=SRC))
