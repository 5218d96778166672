"""Controller and simulation options of a full-body run: ``dart.<name>`` in a design,
``<name>`` in a scenario's extra keys (the scenario wins)."""

from __future__ import annotations

import math
import re

from workbench.config import Design, Scenario
from workbench.errors import SpecError

#: option -> (default, description). Set as ``dart.<name>`` in a design or ``<name>`` in a
#: scenario's extra keys (the scenario wins).
OPTIONS = {
    "zmp_gain": (5e-3, ("k_f of eq. (24): K = k_f m omega^2 [1/s or 1/s^2, see zmp_law]; "
                        "'velocity' law: stable for k_f m < 1, ZMP error x 1/(1 + k_f m)")),
    "zmp_leak": (1.0, "time constant [s] pulling the ZMP-control offset back to 0 (0 = none)"),
    "com_ref": ("lipm", ("COM reference: 'lipm' (LIPM state synced to the measured COM) | "
                         "'feedforward' (open-loop LIPM + eq. (24) offset)")),
    "zmp_law": ("velocity", ("com_ref = 'lipm': where eq. (24)'s k_f m omega^2 (p - p_d) acts: "
                             "'velocity' (v_d' += ..., rigid-robot form) | "
                             "'position' (x_d' += ...)")),
    "com_sync_tau": (0.05, ("com_ref = 'lipm': time constant [s] pulling the reference COM to "
                            "the model COM of the measured configuration (0 = none)")),
    "com_vsync_tau": (0.05, "same for the reference COM velocity [s] (0 = none)"),
    "zmp_offset_max": (0.05, "bound on the ZMP-control COM offset [m]"),
    "zmp_filter_hz": (10.0, "first-order low-pass of the measured ZMP [Hz] (0 = none)"),
    "zmp_noise_mm": (0.0, "ZMP sensor noise, std per axis [mm]"),
    "zmp_delay_ms": (0.0, "ZMP sensor delay [ms]"),
    "zmp_period_ms": (1.0, "ZMP sensor sampling period [ms] (sample and hold)"),
    "mismatch_z_com": (1.0, "MPC COM height = true COM height x this"),
    "payload_kg": (0.0, "mass added to the torso in DART only (unknown to IK and MPC) [kg]"),
    "ankle_stiffness": (0.0, "compliant ankles: joint spring [N m/rad] (0 = rigid servo)"),
    "ankle_damping": (None, "ankle damping [N m s/rad] (default 5 % of the stiffness)"),
    "push_duration": (0.1, "duration [s] over which a dv push is applied as a force"),
    "ik_iters": (1, "Gauss-Newton iterations of the IK per tick"),
    "seed": (0, "random seed of the sensor noise"),
    "fall_com_drop": (0.25, "fall when the COM height drops by this much [m]"),
    "fall_tilt_deg": (30.0, "fall when the torso tilts more than this [deg]"),
    "fall_contact_ms": (100.0, "fall when the support foot bears < 5 % of the weight this long"),
    "blowup_speed": (20.0, ("blow-up when the COM moves faster than this [m/s] or a joint "
                            "faster than 5 x this [rad/s]")),
    "duration": (None, "simulated time [s] (default: the whole walk)"),
    "touchdown": ("contact", ("an adapting MPC's swing foot lands: 'contact' (when its sole "
                              "carries 20 % of the weight in the second half of its single "
                              "support: the MPC re-plans from where and when it landed) | 'plan' "
                              "(at the walk's time, where the plan put it)")),
    "zmp_momentum": ("none", ("the commanded motion's angular momentum (swing leg, torso) "
                              "shifts the ZMP by d from the LIPM's: 'none' (ignored) | 'clip' (in "
                              "single support, where p_d + d would leave the stance sole the COM "
                              "reference takes the p_d that puts it on the sole's edge: "
                              "workbench.sim.fullbody.momentum)")),
    "zmp_momentum_margin": (0.005, "zmp_momentum = 'clip': the sole's edge moved inward by [m]"),
    "collide_all_links": (False, "all links collide with the ground (default: soles only)"),
    "self_collision": (None, "self-collision with the SRDF's disabled pairs (default: model)"),
}

#: options that take one of a few words
CHOICES = {"com_ref": ("lipm", "feedforward"), "zmp_law": ("velocity", "position"),
           "touchdown": ("contact", "plan"), "zmp_momentum": ("none", "clip")}
#: options that are true, false or unset (None: the robot model decides)
FLAGS = ("collide_all_links", "self_collision")
#: option -> (low, high, open_low): the plausible range of a number option (``open_low``: the
#: low bound itself is excluded), as `workbench.config.design.RANGES`; listed in
#: studies/README.md. They catch unit mistakes (a push spread over 100 s, a delay in s meant as
#: ms, a tilt in rad meant as degrees).
RANGES = {
    "zmp_gain": (0.0, 1.0, False),
    "zmp_leak": (0.0, 100.0, False),
    "com_sync_tau": (0.0, 10.0, False),
    "com_vsync_tau": (0.0, 10.0, False),
    "zmp_offset_max": (0.0, 0.5, False),
    "zmp_momentum_margin": (0.0, 0.2, False),
    "zmp_filter_hz": (0.0, 1000.0, False),
    "zmp_noise_mm": (0.0, 100.0, False),
    "zmp_delay_ms": (0.0, 1000.0, False),
    "zmp_period_ms": (0.0, 1000.0, True),
    "mismatch_z_com": (0.5, 2.0, False),
    "payload_kg": (0.0, 200.0, False),
    "ankle_stiffness": (0.0, 1e6, False),
    "ankle_damping": (0.0, 1e5, False),
    "push_duration": (0.0, 2.0, True),
    "ik_iters": (1, 100, False),
    "seed": (0, 1e9, False),
    "fall_com_drop": (0.0, 2.0, True),
    "fall_tilt_deg": (0.0, 90.0, True),
    "fall_contact_ms": (0.0, 10000.0, True),
    "blowup_speed": (0.0, 1000.0, True),
    "duration": (0.0, 1000.0, True),
}
#: options that take a whole number
INTEGERS = ("ik_iters", "seed")


def range_text(name: str) -> str:
    """``"(0, 2] [s]"``: the documented range of an option, its unit from the description."""
    lo, hi, open_low = RANGES[name]
    unit = re.search(r"\[([^\]]+)\]", OPTIONS[name][1])
    return (f"{'(' if open_low else '['}{lo:g}, {hi:g}]"
            + (f" [{unit.group(1)}]" if unit and name != "zmp_gain" else ""))


def default_options() -> dict:
    """Every option at its default."""
    return {k: v[0] for k, v in OPTIONS.items()}


def _check_type(src: str, key: str, name: str, v) -> None:
    if name in CHOICES:
        if v not in CHOICES[name]:
            raise SpecError(src, key, " or ".join(map(repr, CHOICES[name])), v)
    elif name in FLAGS:
        if v is not None and not isinstance(v, bool):
            raise SpecError(src, key, "true or false", v)
    elif v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))
                            or not math.isfinite(v)):
        raise SpecError(src, key, "a finite number", v)
    elif v is not None and name in INTEGERS and v != int(v):
        raise SpecError(src, key, "a whole number", v)


def resolve_options(design: Design, scenario: Scenario, robot=None,
                    scenario_source: str = "<scenario>") -> dict:
    """The options of a run: defaults, then the robot model's ``[controller]`` table (its
    defaults for this robot; `robot` a `RobotSpec`), then the design's ``dart.*`` table, then the
    scenario's extra keys of the same names (a scenario may carry keys of other stages: they are
    skipped). Raises `SpecError` for an unknown ``dart.*`` or ``controller.*`` key, a value of
    the wrong type or outside its range (`RANGES`), or a push that does not end within the run
    (`push_end`)."""
    opts = default_options()
    robot_table = (robot.raw.get("controller", {}) if robot is not None else {}) or {}
    if not isinstance(robot_table, dict):
        raise SpecError(robot.source, "controller", "a table of option defaults", robot_table)
    scenario_prefix = f"scenario {scenario.name}."
    for src, table, prefix in ((robot.source if robot is not None else "", robot_table,
                                "controller."),
                               (design.source, design.dart, "dart."),
                               (scenario_source, scenario.extra, scenario_prefix)):
        for k, v in table.items():
            if k not in OPTIONS:
                if prefix == scenario_prefix:
                    continue
                raise SpecError(src, prefix + k, "one of " + ", ".join(OPTIONS))
            _check_type(src, prefix + k, k, v)
            opts[k] = v
    for k, (lo, hi, open_low) in RANGES.items():
        v = opts[k]
        if v is not None and (v < lo or v > hi or (open_low and v == lo)):
            if k in scenario.extra:
                where, key = scenario_source, f"scenario {scenario.name}.{k}"
            elif k in design.dart or robot is None or k not in robot_table:
                where, key = design.source, "dart." + k
            else:
                where, key = robot.source, "controller." + k
            raise SpecError(where, key, f"a number in {range_text(k)}", v)
    end = push_end(design, scenario, opts)
    if end is not None:
        raise SpecError(design.source, end[0], end[1], end[2])
    return opts


def push_end(design: Design, scenario: Scenario, opts: dict) -> tuple | None:
    """(key, expected, got) of the first push that does not end within the simulated time of a
    full-body run (a dv push is applied as a force over ``push_duration``), or None."""
    duration = opts["duration"] if opts["duration"] is not None else design.duration
    for i, p in enumerate(scenario.pushes):
        length = p.duration if p.force is not None else opts["push_duration"]
        if p.t + length > duration + 1e-9:
            what = "its force's duration" if p.force is not None else \
                f"dart.push_duration = {opts['push_duration']:g} s"
            return (f"scenario {scenario.name}.pushes[{i}]", f"a push that ends within the "
                    f"simulated time {duration:g} s of the full-body run (t + {what})",
                    f"t = {p.t:g} s, ending at {p.t + length:g} s")
    return None
