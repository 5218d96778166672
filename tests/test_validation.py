"""Validation up front (issue 11): plausible ranges, size limits, pushes inside the walk, files a
stage opens, and schedule families that refuse instead of substituting another table."""

import math

import pytest

from workbench.config import KEYS, Design
from workbench.config.design import MAX_STEPS, RANGES
from workbench.config.schedule import LIMITS, Schedule
from workbench.errors import SpecError
from workbench.study import families, load_study
from workbench.study.families import expand_family
from workbench.study.spec import MAX_POINTS, parse_study

SRC = "studies/my.toml"


def refused(fn, *args, **kw) -> str:
    with pytest.raises(SpecError) as e:
        fn(*args, **kw)
    msg = str(e.value)
    assert "\n" not in msg
    return msg


def design_error(d: dict) -> str:
    return refused(Design.from_dict, d, source=SRC)


STUDY = """
[study]
name = "v"
{stages}
[base]
{base}
[[scenarios]]
name = "p"
pushes = [{push}]
"""


def study_error(tmp_path, base="", push="{ t = 2.0, dv = [0.0, 0.1] }", stages="", extra=""):
    path = tmp_path / "v.toml"
    path.write_text(STUDY.format(base=base, push=push, stages=stages) + extra)
    msg = refused(load_study, path)
    assert msg.startswith(str(path) + ": ")
    return msg


# --- ranges ---------------------------------------------------------------------------------
@pytest.mark.parametrize("key,value,words", [
    ("walk.t_ss", 800.0, "(0, 5] [s]"),          # seconds meant as ms: ran until the timeout
    ("walk.t_init", 0.0, "[0.01, 60] [s]"),
    ("model.z_com", 80.0, "[0.1, 3] [m]"),       # cm meant as m
    ("sim.dt", 1.0, "(0, 0.1] [s]"),
    ("walk.stride", 20.0, "[0, 1.5] [m]"),
    ("mpc.solve_period", 40.0, "(0, 1] [s]"),
    ("walk.yaw_per_step", 90.0, "[-1.5708, 1.5708] [rad]"),  # degrees meant as rad
    ("sim.duration", 1e6, "(0, 1000] [s]"),
])
def test_implausible_value_refused_with_its_range(key, value, words):
    msg = design_error({key: value})
    assert f"{SRC}: {key}: expected" in msg and words in msg and repr(value) in msg


def test_every_range_is_a_number_key_and_its_default_inside():
    for key, (lo, hi, open_low) in RANGES.items():
        default, typ, _ = KEYS[key]
        assert typ == "number" and lo < hi
        if default is not None:
            assert lo <= default <= hi and not (open_low and default == lo), key
    # the ranges are documented where the study format is
    from pathlib import Path

    doc = (Path(__file__).parents[1] / "studies" / "README.md").read_text()
    for key in RANGES:
        assert f"`{key}`" in doc, key


def test_non_finite_numbers_refused_everywhere():
    for key in ("model.z_com", "walk.t_ss", "mpc.r"):
        for v in (math.nan, math.inf, -math.inf):
            assert f": {key}: expected a finite number" in design_error({key: v})
    msg = design_error({"walk.kind": "footprints",
                        "walk.footprints": [[0, 0.1, 0], [0, -0.1, 0], [math.nan, 0.1, 0]]})
    assert "walk.footprints[2]" in msg


@pytest.mark.parametrize("n", [MAX_STEPS + 1, 10**9])
def test_absurd_number_of_steps_refused_naming_the_limit(n):
    msg = design_error({"walk.n_steps": n})
    assert "walk.n_steps" in msg and f"[1, {MAX_STEPS}]" in msg and "limit" in msg


def row(tc, n, dt):
    return {"control_period": tc, "control_samples": n, "prediction_dt": dt}


@pytest.mark.parametrize("rows,key,words", [
    ([row(40, 20, 40)], "rows[0].control_period", "(0, 1] [s]"),  # 40 ms written as 40
    ([row(0.001, 10**8, 0.001)], "rows[0].control_samples", "[1, 500]"),
    ([row(0.01, 300, 0.001)], "rows[0].control_samples", "2000 prediction samples"),
    ([row(0.1, 300, 0.1), row(0.1, 300, 0.1)], "rows", "500 control samples"),
    ([row(1.0, 11, 1.0)], "rows", "10 s"),
    ([{**row(0.1, 2, 0.1), "q": 1e12}], "rows[0].q", "1e+09"),
])
def test_schedule_sizes_and_periods_limited(rows, key, words):
    msg = refused(Schedule, rows, "s", "sched.toml")
    assert f"sched.toml: {key}: expected" in msg and words in msg
    # sizes at the limits themselves are accepted (and what they claim)
    s = Schedule([row(0.005, LIMITS["control_samples"], 0.005)])
    assert s.n_vars_per_axis == 500 and s.n_pred == 500


@pytest.mark.parametrize("push,key,words", [
    ("{ t = 2.0, dv = [0.0, 100.0] }", "pushes[0].dv", "[-3, 3] [m/s]"),
    ("{ t = 2.0, force = [1e6, 0.0], duration = 0.1 }", "pushes[0].force", "[-10000, 10000]"),
    ("{ t = 2.0, force = [90.0, 0.0], duration = 50.0 }", "pushes[0].duration", "(0, 5] [s]"),
    ("{ t = nan, dv = [0.0, 0.1] }", "pushes[0].t", "finite"),
    ("{ t = inf, dv = [0.0, 0.1] }", "pushes[0].t", "finite"),
    ("{ t = 2.0, dv = [nan, 0.1] }", "pushes[0].dv", "finite"),
    ("{ t = 2.0, dv = [0.0, 0.1], duration = 0.1 }", "pushes[0].duration", "dv push"),
])
def test_implausible_push_refused(tmp_path, push, key, words):
    msg = study_error(tmp_path, push=push)
    assert f"scenario p.{key}: expected" in msg and words in msg


def test_push_outside_the_walk_refused_with_the_walks_time(tmp_path):
    # the default walk: t_init + (n_steps + 1) (t_ds + t_ss) + t_final = 0.9 + 9 x 0.9 + 2
    duration = 0.9 + 9 * (0.1 + 0.8) + 2.0
    assert Design.from_dict({}).duration == pytest.approx(duration)
    msg = study_error(tmp_path, push="{ t = 2000.0, dv = [0.0, 0.1] }")
    assert "scenario p.pushes[0].t" in msg and f"[0, {duration:g}) s" in msg
    # a force whose end lies beyond the walk, and a push beyond a sim.duration
    msg = study_error(tmp_path, push="{ t = 10.95, force = [90.0, 0.0], duration = 0.1 }")
    assert "pushes[0].t" in msg
    msg = study_error(tmp_path, base="sim.duration = 1.5")
    assert "pushes[0].t" in msg and "[0, 1.5) s" in msg
    # the same push inside the walk is fine
    path = tmp_path / "ok.toml"
    path.write_text(STUDY.format(base="", stages="", push="{ t = 10.5, dv = [0.0, 0.1] }"))
    assert [s.name for s in load_study(path).scenarios] == ["p"]


def test_sweep_size_limited_before_expansion(tmp_path):
    n = int(math.isqrt(MAX_POINTS)) + 1
    values = "[" + ", ".join(f"{0.1 + 0.001 * i:.3f}" for i in range(n)) + "]"
    msg = study_error(tmp_path, extra=f'[sweep]\naxes."mpc.r" = {values}\n'
                                      f'axes."mpc.q" = {values}\n')
    assert "sweep.axes" in msg and str(MAX_POINTS) in msg and str(n * n) in msg
    msg = study_error(tmp_path, extra='[sweep]\nkind = "random"\nsamples = 1000000000\n'
                                      'axes."mpc.r" = { low = 0.1, high = 1.0 }\n')
    assert "sweep.samples" in msg and str(MAX_POINTS) in msg


# --- files a stage opens ----------------------------------------------------------------------
def test_dart_stage_robot_model_checked_before_any_job(tmp_path):
    msg = study_error(tmp_path, base='robot.model = "no_such_robot.toml"',
                      stages='stages = ["dart"]')
    assert "robot.model" in msg and "no_such_robot" in msg
    # the same study without the dart stage needs the file too: a design that names a robot is
    # resolved against it (its COM height, feet, lateral distance, mass) for every stage
    path = tmp_path / "nominal.toml"
    path.write_text(STUDY.format(base='robot.model = "no_such_robot.toml"', stages="",
                                 push="{ t = 2.0, dv = [0.0, 0.1] }"))
    with pytest.raises(SpecError) as err:
        load_study(path)
    assert err.value.key == "base.robot.model" and "no_such_robot" in str(err.value)


def test_dart_default_robot_is_the_fullbody_default():
    from workbench.sim.fullbody.preparation import DEFAULT_ROBOT
    from workbench.study import spec

    assert spec.DEFAULT_ROBOT == DEFAULT_ROBOT


def test_codegen_stage_without_compiler_refused_up_front(tmp_path, monkeypatch):
    monkeypatch.setenv("CC", "/nonexistent/cc")
    msg = study_error(tmp_path, stages='stages = ["codegen"]')
    assert "study.stages" in msg and "C compiler" in msg


# --- schedule families: refuse, never substitute ---------------------------------------------
def family_error(**spec) -> str:
    return refused(expand_family, spec, SRC, "sweep.axes.mpc.schedule[0]")


def test_geometric_first_period_that_cannot_fit_is_refused():
    # 9 blocks of at least 0.2 s are 1.8 s > 0.89 s: once silently the uniform table
    msg = family_error(family="geometric", n_vars=9, horizon=0.89, first_period=0.2)
    assert "sweep.axes.mpc.schedule[0]" in msg and "exceed the horizon" in msg


def test_geometric_growth_that_cannot_reach_the_horizon_is_refused():
    # 10 ms then 990 ms needs a ratio of 99
    msg = family_error(family="geometric", n_vars=2, horizon=1.0, first_period=0.01)
    assert "ratio" in msg and "cannot reach" in msg


@pytest.mark.parametrize("family,extra", [("uniform", {}), ("geometric", {"first_period": 0.01}),
                                          ("first_block", {"first_period": 0.01,
                                                           "first_count": 2})])
def test_horizon_off_the_grid_is_refused_not_rounded(family, extra):
    msg = family_error(family=family, n_vars=9, horizon=0.895, **extra)
    assert ".horizon: expected a multiple of dt = 0.01 s" in msg and "0.9 s" in msg


def test_first_period_off_the_grid_and_non_finite_parameters_refused():
    msg = family_error(family="geometric", n_vars=9, horizon=0.89, first_period=0.015)
    assert ".first_period: expected a multiple of dt" in msg
    assert "finite" in family_error(family="uniform", n_vars=9, horizon=math.nan)
    msg = family_error(family="uniform", n_vars=9, horizon=1e6)
    assert ".horizon" in msg and "limit" in msg


def test_family_tables_are_what_their_names_say():
    """Every geometric and first_block table of schedule_sweep's families starts with its
    first_period and covers exactly its horizon (summed here from the rows)."""
    for first in (0.01, 0.02, 0.04):
        for n in (6, 9, 12):
            for h in (0.89, 1.2):
                for spec in ({"family": "geometric", "first_period": first},
                             {"family": "first_block", "first_period": first,
                              "first_count": 1}):
                    (av,) = expand_family({**spec, "n_vars": n, "horizon": h}, SRC, "k")
                    rows = av.value["rows"]
                    assert rows[0]["control_period"] == pytest.approx(first)
                    assert sum(r["control_period"] * r["control_samples"]
                               for r in rows) == pytest.approx(h)
                    assert sum(r["control_samples"] for r in rows) == n


def test_blocks_family_counted_before_listing():
    sizes = [1, 2, 4, 8, 16, 32]
    for n, total in ((8, 89), (9, 89), (12, 89), (5, 20)):
        assert families._count_compositions(n, total, sizes) == len(
            families._compositions(n, total, sizes))
    msg = family_error(family="blocks", n_vars=200, horizon=4.0)
    assert "tables" in msg and str(families.MAX_TABLES) in msg


#: the shipped studies: file -> (designs, scenarios, jobs) as they expand today (update with an
#: intended change of a study; anything else changing these is the expansion going wrong)
SHIPPED = {"codegen.toml": (4, 2, 12), "paper_experiment.toml": (2, 4, 8),
           "paper_nominal.toml": (4, 2, 8), "push_recovery.toml": (6, 10, 120),
           "schedule_search.toml": (763, 6, 4578), "schedule_sweep.toml": (40, 2, 80),
           "step_adaptation.toml": (6, 73, 666), "terminal.toml": (9, 8, 72),
           "weights_sweep.toml": (30, 2, 60), "robots.toml": (24, 34, 679)}


def test_shipped_studies_still_load(tmp_path):
    from pathlib import Path

    paths = sorted((Path(__file__).parents[1] / "studies").glob("*.toml"))
    assert sorted(p.name for p in paths) == sorted(SHIPPED)
    for path in paths:
        st = load_study(path)
        got = (len(st.designs), len(st.scenarios), len(st.jobs(tmp_path)))
        assert got == SHIPPED[path.name], path.name
        # each design point distinct, and (the small studies) its params a valid design that
        # gives back the same params
        assert len({d.name for d in st.designs}) == len({d.hash for d in st.designs}) == got[0]
        for d in st.designs[:12]:
            again = Design.from_dict(d.params, str(path), path.parent).to_dict()
            assert again == d.params, (path.name, d.name)


def test_parse_study_refuses_unknown_key_at_depth():
    msg = refused(parse_study, '[study]\nname = "x"\n[base.mpc]\nschedul = "table1"\n', SRC)
    assert "base.mpc.schedul" in msg


def test_random_sweep_of_the_readme_loads(tmp_path):
    """The documented random sweep: distribution tables {low, high, log} are axes, not keys."""
    path = tmp_path / "r.toml"
    path.write_text('[study]\nname = "r"\n[sweep]\nkind = "random"\nsamples = 20\nseed = 3\n'
                    '[sweep.axes]\n"mpc.r" = { low = 0.01, high = 10.0, log = true }\n'
                    '"mpc.terminal" = ["none", "weight"]\n')
    designs = load_study(path).designs
    assert len(designs) == 20
    rs = [d.params["mpc.r"] for d in designs]
    assert all(0.01 <= r <= 10.0 for r in rs) and len(set(rs)) == 20
    assert {d.params["mpc.terminal"] for d in designs} == {"none", "weight"}


@pytest.mark.parametrize("value", ["nan", "inf", "-1.0", "1e9"])
def test_job_timeout_finite_and_bounded(value):
    msg = refused(parse_study, f'[study]\nname = "x"\ntimeout_s = {value}\n', SRC)
    assert "study.timeout_s" in msg and "a week" in msg


# --- unit mistakes between keys, the full-body options (issue 19) ----------------------------
def test_a_single_support_shorter_than_two_control_periods_is_refused():
    # 0.8 ms meant as 0.8 s: ran with a 73 mm ZMP violation and status ok
    msg = design_error({"walk.t_ss": 0.0008, "mpc.schedule": "table1"})
    first = Design.from_dict({"mpc.schedule": "table1"}).schedule.first_period
    assert "walk.t_ss" in msg and "two control periods" in msg and f"{2 * first:g} s" in msg
    msg = design_error({"walk.t_ss": 0.15, "mpc.schedule": "uniform_80ms_x20"})
    assert "walk.t_ss" in msg and "0.16 s" in msg
    assert Design.from_dict({"walk.t_ss": 0.16, "mpc.schedule": "uniform_80ms_x20"})


def test_a_simulation_step_above_the_control_period_is_refused():
    # was a ZeroDivisionError in every job (exit 1)
    msg = design_error({"sim.dt": 0.05, "mpc.schedule": "table1"})
    assert "sim.dt" in msg and "at most the control period 0.01 s" in msg and "0.05" in msg
    msg = design_error({"sim.dt": 0.004, "mpc.solve_period": 0.002})
    assert "sim.dt" in msg and "0.002 s (mpc.solve_period" in msg


@pytest.mark.parametrize("base,key,words", [
    ("dart.push_duration = 100", "dart.push_duration", "(0, 2] [s]"),
    ("dart.zmp_delay_ms = 5000", "dart.zmp_delay_ms", "[0, 1000] [ms]"),
    ("dart.fall_tilt_deg = 0.5236", None, None),   # radians meant as degrees: plausible
    ("dart.mismatch_z_com = 105", "dart.mismatch_z_com", "[0.5, 2]"),  # percent
    ("dart.ik_iters = 2.5", "dart.ik_iters", "whole number"),
    ("dart.zmp_gain = nan", "dart.zmp_gain", "finite"),
])
def test_full_body_options_refused_out_of_range_before_any_job(tmp_path, base, key, words):
    if key is None:
        path = tmp_path / "ok.toml"
        path.write_text(STUDY.format(base=base, stages='stages = ["dart"]',
                                     push="{ t = 2.0, dv = [0.0, 0.1] }"))
        assert load_study(path).designs
        return
    msg = study_error(tmp_path, base=base, stages='stages = ["dart"]')
    assert f": {key}: expected" in msg and words in msg and "design v" in msg


def test_a_scenario_option_out_of_range_names_the_scenario(tmp_path):
    msg = study_error(tmp_path, stages='stages = ["dart"]', extra="zmp_noise_mm = 2000.0\n")
    assert "scenario p.zmp_noise_mm: expected" in msg and "[0, 100] [mm]" in msg


def test_a_full_body_push_must_end_within_the_walk(tmp_path):
    # a dv push is a force over dart.push_duration in DART: 10.5 + 0.1 s ends in the 11 s walk
    duration = Design.from_dict({}).duration
    path = tmp_path / "ok.toml"
    path.write_text(STUDY.format(base="", stages='stages = ["dart"]',
                                 push="{ t = 10.5, dv = [0.0, 0.1] }"))
    assert load_study(path).designs
    msg = study_error(tmp_path, base="dart.push_duration = 1.0", stages='stages = ["dart"]',
                      push="{ t = 10.5, dv = [0.0, 0.1] }")
    assert "scenario p.pushes[0]" in msg and f"{duration:g} s" in msg and "11.5" in msg
    # the nominal stage applies a dv push at once: the same study without dart is fine
    path.write_text(STUDY.format(base="dart.push_duration = 1.0", stages="",
                                 push="{ t = 10.5, dv = [0.0, 0.1] }"))
    assert load_study(path).designs


def test_every_range_is_documented_as_the_code_has_it():
    """studies/README.md's table row of each key is the range the code checks."""
    from pathlib import Path

    from workbench.config.design import range_text
    from workbench.sim.fullbody import options

    doc = (Path(__file__).parents[1] / "studies" / "README.md").read_text()
    for key in RANGES:
        text = range_text(key)
        assert f"| `{key}` | {text[text.index(' in ') + 4:]} |" in doc, key
    assert set(options.RANGES) <= set(options.OPTIONS)
    numeric = {k for k, (d, _) in options.OPTIONS.items()
               if k not in options.CHOICES and k not in options.FLAGS}
    assert numeric == set(options.RANGES)  # every number option has a range
    for k, (lo, hi, open_low) in options.RANGES.items():
        assert f"| `dart.{k}` | {options.range_text(k)} |" in doc, k
        default = options.OPTIONS[k][0]
        if default is not None:
            assert lo <= default <= hi and not (open_low and default == lo), k
