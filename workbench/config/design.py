"""A design: robot model parameters, walk, MPC schedule and options, simulation settings.

A design is given as a flat dict of dotted keys (``"mpc.schedule"``) or nested tables
(``{"mpc": {"schedule": ...}}``), as written in a study file. `Design.from_dict` validates every
key and raises `SpecError` naming the file and the key; `Design.to_dict` gives the fully
resolved flat dict (stable, JSON-able: the study store hashes it).

The keys, their defaults, types and meaning are in `KEYS`; a design exposes them as typed, frozen
sections (`ModelSection`, `WalkSection`, `MPCSection`, `SimSection`). The ``dart.*`` and
``codegen.*`` keys are kept as free tables for the stages that validate them. Nothing here loads
a solver: the QP plugin names are the vocabulary `QP_PLUGINS` (`workbench.config.plugins`, the
one table of the plugins), implemented by `workbench.mpc`.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field, fields
from pathlib import Path

from ..errors import SpecError
from ..model.dynamics import omega_of
from ..model.walk import DEFAULTS as WALK
from ..model.walk import Footprint, Walk, turning_walk
from .adapt import check_adapt, check_crossing
from .keys import FREE_SECTIONS, flatten, range_words, suggest
from .plugins import QP_PLUGINS
from .schedule import Schedule, load_schedule

_NUM, _INT, _STR, _ANY = "number", "integer", "string", "any"

#: dotted key -> (default, type, description)
KEYS: dict[str, tuple] = {
    "name": ("design", _STR, "design name"),
    "model.g": (9.81, _NUM, "gravity [m/s^2]"),
    "model.z_com": (0.80, _NUM, "COM height of the LIPM [m]"),
    "model.mass": (60.0, _NUM, "total mass [kg] (converts push forces to accelerations)"),
    "model.foot_length": (WALK["foot_length"], _NUM, "foot rectangle along foot x [m]"),
    "model.foot_width": (WALK["foot_width"], _NUM, "foot rectangle along foot y [m]"),
    "walk.kind": ("straight", _STR, "straight | turning | footprints"),
    "walk.n_steps": (WALK["n_steps"], _INT, "forward steps (a closing step is added)"),
    "walk.stride": (WALK["stride"], _NUM,
                    "distance between consecutive footprints along the path [m]"),
    "walk.lateral": (WALK["lateral"], _NUM, "lateral distance between the feet [m]"),
    "walk.yaw_per_step": (0.0, _NUM, "heading change per step [rad] (turning walks)"),
    "walk.first": ("left", _STR, "first stance foot: left | right"),
    "walk.footprints": (None, _ANY, "kind = footprints: list of [x, y, yaw] f_0 .. f_{n+1}"),
    "walk.t_init": (WALK["t_init"], _NUM, "initial double support [s]"),
    "walk.t_ds": (WALK["t_ds"], _NUM, "double support of each step [s]"),
    "walk.t_ss": (WALK["t_ss"], _NUM, "single support of each step [s]"),
    "walk.t_final": (WALK["t_final"], _NUM, "standing time after the closing step [s]"),
    "mpc.schedule": ("table1", _ANY, "named table, path of a schedule TOML or inline table"),
    "mpc.q": (None, _NUM, "override: q on every prediction sample"),
    "mpc.r": (None, _NUM, "override: r on every control sample"),
    "mpc.terminal": ("none", _STR, "none | weight | hard (Sec. 3.4)"),
    "mpc.q_terminal": (100.0, _NUM, "terminal weight q_N when terminal = weight"),
    "mpc.solver": ("daqp", _STR, "CasADi conic plugin: " + " | ".join(QP_PLUGINS)),
    "mpc.solver_options": ({}, _ANY, "options merged into the plugin's"),
    "mpc.ds_polygon": ("box", _STR, "double support: box (paper) | hull (exact)"),
    "mpc.preview": (3, _ANY, "footprints previewed by the CP reference: integer or 'all'"),
    "mpc.solve_period": (None, _NUM, "re-solve period [s] (default: first control period)"),
    "mpc.slack_weight": (1e5, _NUM, "penalty of the soft-constraint fallback"),
    "mpc.backend": ("auto", _STR, "auto | c | python: the compiled C step (cached build) or the "
                    "Python one in the loops; auto picks the faster (workbench.codegen.loop)"),
    "mpc.adapt": ("none", _STR, "none | location | location_timing: the next footprints "
                  "(and the touchdown time) become MPC variables (workbench.mpc.adapt)"),
    "mpc.adapt_steps": (2, _INT, "footprints adapted ahead, K (location modes)"),
    "mpc.adapt_weight": (100.0, _ANY, "penalty of a footprint's deviation from the plan "
                         "[1/m^2]: a number, or a list of K (one per adapted footprint)"),
    "mpc.adapt_change_weight": (1000.0, _NUM, "penalty of a footprint's change from the previous "
                                "tick's plan [1/m^2] (smooths the plan a swing leg follows)"),
    "mpc.adapt_deviation_max": (0.4, _NUM, "largest deviation of a footprint from the plan, "
                                "per axis [m]"),
    "mpc.step_length_min": (-0.3, _NUM, "kinematic region: footprint centre along the x of "
                            "the foot it follows, at least [m]"),
    "mpc.step_length_max": (0.5, _NUM, "kinematic region: ... at most [m] (TALOS-sized legs)"),
    "mpc.step_width_min": (0.15, _NUM, "kinematic region: lateral distance from the foot it "
                           "follows, toward its own side, at least [m] (no leg crossing)"),
    "mpc.step_width_max": (0.45, _NUM, "kinematic region: ... at most [m]"),
    "mpc.t_ss_min": (0.3, _NUM, "location_timing: shortest single support of a step [s]"),
    "mpc.t_ss_max": (1.2, _NUM, "location_timing: longest single support of a step [s]"),
    "mpc.t_touchdown_min": (0.1, _NUM, "location modes: a touchdown closer than this [s] is "
                            "frozen, time and footprint (how fast a swing can still re-target)"),
    "mpc.adapt_time_weight": (100.0, _NUM, "location_timing: penalty of a touchdown time change "
                              "from the plan [1/s^2]"),
    "mpc.nlp_solver": ("gauss_newton", _STR, "location_timing: gauss_newton (a convex QP a "
                       "tick, real time) | ipopt | sqpmethod (CasADi nlpsol, the reference)"),
    "mpc.nlp_options": ({}, _ANY, "location_timing: options merged into the NLP solver's"),
    "sim.dt": (0.001, _NUM, "plant integration and metrics sampling [s]"),
    "sim.duration": (None, _NUM, "simulated time [s] (default: the whole walk)"),
    "sim.diverge_m": (0.5, _NUM, "CP error at which a run counts as diverged [m]"),
    "robot.model": (None, _STR, "robot model TOML (a name of models/ or a path): its COM "
                    "height, ZMP rectangle, lateral distance and mass in every stage (unset: the "
                    "design's own; the dart stage runs talos)"),
}
ENUMS = {
    "walk.kind": ("straight", "turning", "footprints"),
    "walk.first": ("left", "right"),
    "mpc.terminal": ("none", "weight", "hard"),
    "mpc.ds_polygon": ("box", "hull"),
    "mpc.solver": QP_PLUGINS,
    "mpc.backend": ("auto", "c", "python"),
    "mpc.adapt": ("none", "location", "location_timing"),
    "mpc.nlp_solver": ("gauss_newton", "ipopt", "sqpmethod"),
}
#: dotted key -> (low, high, open_low): the plausible range of a number, checked by
#: `Design.from_dict` (``open_low``: the low bound itself is excluded). The ranges catch unit
#: mistakes (periods in ms, times beyond any walk, speeds no biped survives); they are written
#: once, here, and listed in studies/README.md.
RANGES: dict[str, tuple] = {
    "model.g": (1.0, 30.0, False),
    "model.z_com": (0.1, 3.0, False),
    "model.mass": (1.0, 1000.0, False),
    "model.foot_length": (0.02, 1.0, False),
    "model.foot_width": (0.02, 1.0, False),
    "walk.stride": (0.0, 1.5, False),
    "walk.lateral": (0.0, 1.5, True),
    "walk.yaw_per_step": (-math.pi / 2, math.pi / 2, False),
    "walk.t_init": (0.01, 60.0, False),  # the initial ZMP divides by 1 - exp(-omega t_init)
    "walk.t_ds": (0.0, 5.0, False),
    "walk.t_ss": (0.0, 5.0, True),
    "walk.t_final": (0.0, 60.0, False),
    "mpc.q": (0.0, 1e9, False),
    "mpc.r": (0.0, 1e9, True),
    "mpc.q_terminal": (0.0, 1e12, True),
    "mpc.solve_period": (0.0, 1.0, True),
    "mpc.slack_weight": (0.0, 1e12, True),
    "mpc.adapt_deviation_max": (0.0, 2.0, False),
    "mpc.adapt_change_weight": (0.0, 1e9, False),
    "mpc.step_length_min": (-1.5, 1.5, False),
    "mpc.step_length_max": (-1.5, 1.5, False),
    "mpc.step_width_min": (0.0, 1.5, False),
    "mpc.step_width_max": (0.0, 1.5, False),
    "mpc.t_ss_min": (0.0, 5.0, True),
    "mpc.t_ss_max": (0.0, 5.0, True),
    "mpc.adapt_time_weight": (0.0, 1e9, False),
    "mpc.t_touchdown_min": (0.0, 2.0, True),
    "sim.dt": (0.0, 0.1, True),
    "sim.duration": (0.0, 1000.0, True),
    "sim.diverge_m": (0.0, 100.0, True),
}
#: size limits (refused at once, before any work): steps of a walk, footprints of an explicit
#: walk; the schedule's limits are `workbench.config.schedule.LIMITS`.
MAX_STEPS = 200
#: the largest footprint coordinate of an explicit walk [m]
MAX_COORD = 1000.0


# --- typed sections ------------------------------------------------------------------------
@dataclass(frozen=True)
class ModelSection:
    """The LIPM and the feet: g [m/s^2], z_com [m], mass [kg], foot_length/width [m]."""

    g: float
    z_com: float
    mass: float
    foot_length: float
    foot_width: float

    @property
    def omega(self) -> float:
        """LIPM natural frequency sqrt(g / z_com) [1/s] (eq. 3)."""
        return omega_of(self.g, self.z_com)


@dataclass(frozen=True)
class WalkSection:
    """The walk: kind, n_steps, stride [m], lateral [m], yaw_per_step [rad], first foot,
    explicit footprints ([x, y, yaw] lists) and the phase durations t_* [s]."""

    kind: str
    n_steps: int
    stride: float
    lateral: float
    yaw_per_step: float
    first: str
    footprints: list | None
    t_init: float
    t_ds: float
    t_ss: float
    t_final: float


@dataclass(frozen=True)
class MPCSection:
    """MPC options: the schedule spec, weight overrides q and r, terminal option, q_terminal,
    QP plugin and its options, double-support polygon, CP preview, solve_period [s] (resolved:
    the schedule's first control period by default), the soft fallback's slack weight, the
    backend of the loops (auto, c, python) and the step adaptation (``adapt*``, the kinematic
    region ``step_*``, the single-support bounds ``t_ss_*``, the NLP solver; see KEYS)."""

    schedule: object
    q: float | None
    r: float | None
    terminal: str
    q_terminal: float
    solver: str
    solver_options: dict
    ds_polygon: str
    preview: int | str
    solve_period: float
    slack_weight: float
    backend: str
    adapt: str = "none"
    adapt_steps: int = 2
    adapt_weight: object = 100.0
    adapt_change_weight: float = 1000.0
    adapt_deviation_max: float = 0.4
    step_length_min: float = -0.3
    step_length_max: float = 0.5
    step_width_min: float = 0.15
    step_width_max: float = 0.45
    t_ss_min: float = 0.3
    t_ss_max: float = 1.2
    t_touchdown_min: float = 0.1
    adapt_time_weight: float = 100.0
    nlp_solver: str = "gauss_newton"
    nlp_options: dict = field(default_factory=dict)

    def adapt_weights(self) -> tuple:
        """The deviation penalty of each of the K adapted footprints [1/m^2]."""
        w = self.adapt_weight
        return tuple(float(x) for x in (w if isinstance(w, list) else [w] * self.adapt_steps))

    @property
    def rows_per_sample(self) -> int:
        """ZMP constraint rows per control sample: 2 (box / rectangle) or HULL_ROWS (hull)."""
        from ..model.polygons import HULL_ROWS

        return 2 if self.ds_polygon == "box" else HULL_ROWS


@dataclass(frozen=True)
class SimSection:
    """Simulation: dt [s] (plant step, metrics sampling), duration [s] or None (the whole walk),
    diverge_m [m] (CP error that ends a run as diverged)."""

    dt: float
    duration: float | None
    diverge_m: float


def _section(cls, values: dict, prefix: str, **override):
    kw = {f.name: values[f"{prefix}.{f.name}"] for f in fields(cls) if f.name not in override}
    return cls(**kw, **override)


def _check_type(source, key, v, typ):
    if v is None:
        return v
    if typ == _NUM:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise SpecError(source, key, "a finite number", v)
        return float(v)
    if typ == _INT:
        if isinstance(v, bool) or not isinstance(v, int):
            raise SpecError(source, key, "an integer", v)
        return v
    if typ == _STR and not isinstance(v, str):
        raise SpecError(source, key, "a string", v)
    return v


def _read_values(d: dict, source) -> dict:
    """Defaults overlaid with the typed values of d (flat), free sections gathered."""
    values = {k: v[0] for k, v in KEYS.items()}
    free = {s: {} for s in FREE_SECTIONS}
    for key, v in d.items():
        sec = key.split(".", 1)[0]
        if sec in FREE_SECTIONS:
            if key == sec:
                if not isinstance(v, dict):
                    raise SpecError(source, key, "a table", v)
                free[sec].update(v)
            else:
                free[sec][key.split(".", 1)[1]] = v
            continue
        if key not in KEYS:
            raise SpecError(source, key, "a known design key (" + ", ".join(
                sorted({k.split('.')[0] for k in KEYS} | set(FREE_SECTIONS))) + " sections)"
                + suggest(key, KEYS))
        values[key] = _check_type(source, key, v, KEYS[key][1])
    values.update(free)
    return values


def range_text(key: str) -> str:
    """``"in (0, 5] s"``: the documented range of a key (its unit from the description)."""
    lo, hi, open_low = RANGES[key]
    unit = re.search(r"\[([^\]]+)\]", KEYS[key][2])
    return range_words(lo, hi, open_low, unit.group(1) if unit else "")


def _check_values(values: dict, source) -> None:
    for key, allowed in ENUMS.items():
        if values[key] not in allowed:
            raise SpecError(source, key, "one of " + ", ".join(allowed), values[key])
    for key, (lo, hi, open_low) in RANGES.items():
        v = values[key]
        if v is not None and (v < lo or v > hi or (open_low and v == lo)):
            raise SpecError(source, key, range_text(key), v)
    n = values["walk.n_steps"]
    if not 1 <= n <= MAX_STEPS:
        raise SpecError(source, "walk.n_steps", f"an integer in [1, {MAX_STEPS}] (the limit "
                        "of steps of a walk)", n)
    fp = values["walk.footprints"]
    if isinstance(fp, list) and len(fp) > MAX_STEPS + 2:
        raise SpecError(source, "walk.footprints", f"at most {MAX_STEPS + 2} footprints (the "
                        "limit of steps of a walk)", f"a list of {len(fp)}")
    pv = values["mpc.preview"]
    if pv != "all" and (isinstance(pv, bool) or not isinstance(pv, int) or pv < 1):
        raise SpecError(source, "mpc.preview", "a positive integer or 'all'", pv)
    if not isinstance(values["mpc.solver_options"], dict):
        raise SpecError(source, "mpc.solver_options", "a table", values["mpc.solver_options"])
    if values["walk.lateral"] < values["model.foot_width"] and values["walk.kind"] != \
            "footprints":
        raise SpecError(source, "walk.lateral", f"at least the foot width "
                        f"{values['model.foot_width']} m (feet would overlap)",
                        values["walk.lateral"])


def _check_solve_period(values: dict, sched: Schedule, source) -> None:
    """The solve period against the schedule and the simulation step, and the single support
    against the control period (a step phase the MPC cannot sample is a unit mistake)."""
    sp = values["mpc.solve_period"]
    control = sched.first_period if sp is None else sp
    if values["sim.dt"] > control + 1e-12:
        raise SpecError(source, "sim.dt", f"at most the control period {control:g} s ("
                        + ("the schedule's first" if sp is None else "mpc.solve_period")
                        + "; the plant takes whole steps between two solves) [s]", values["sim.dt"])
    if values["walk.t_ss"] < 2 * sched.first_period - 1e-12:
        raise SpecError(source, "walk.t_ss", f"at least two control periods, "
                        f"{2 * sched.first_period:g} s (the schedule's first control period "
                        f"is {sched.first_period:g} s) [s]", values["walk.t_ss"])
    if sp is not None and sp > sched.first_period + 1e-12:
        raise SpecError(source, "mpc.solve_period", f"at most the first control period "
                        f"{sched.first_period} s of the schedule", sp)
    if sp is not None and abs(sp / values["sim.dt"] - round(sp / values["sim.dt"])) > 1e-9:
        raise SpecError(source, "mpc.solve_period", f"a multiple of sim.dt = "
                        f"{values['sim.dt']} s", sp)


@dataclass(frozen=True)
class Design:
    """A validated design; build with `Design.from_dict`.

    ``values`` is the resolved flat dict (what `to_dict` returns and the store hashes); the
    sections ``model``, ``walk``, ``mpc``, ``sim`` are typed views of it, ``schedule`` the
    resolved `Schedule` (weights and terminal weight applied).
    """

    values: dict
    source: str = "<design>"
    base_dir: Path | None = None
    schedule: Schedule = field(default=None, repr=False, compare=False)
    model: ModelSection = field(default=None, repr=False, compare=False)
    walk: WalkSection = field(default=None, repr=False, compare=False)
    mpc: MPCSection = field(default=None, repr=False, compare=False)
    sim: SimSection = field(default=None, repr=False, compare=False)

    @classmethod
    def from_dict(cls, d: dict | None = None, source: str = "<design>",
                  base_dir: str | Path | None = None) -> Design:
        if base_dir is None and source and Path(str(source)).suffix == ".toml":
            base_dir = Path(str(source)).parent
        values = _read_values(flatten(dict(d or {})), source)
        _check_values(values, source)
        base = Path(base_dir) if base_dir is not None else None
        sched = load_schedule(values["mpc.schedule"], str(source), base)
        sched = sched.with_weights(values["mpc.q"], values["mpc.r"],
                                   values["mpc.q_terminal"] if values["mpc.terminal"] == "weight"
                                   else None)
        _check_solve_period(values, sched, source)
        sp = values["mpc.solve_period"]
        design = cls(
            values, str(source), base, sched,
            model=_section(ModelSection, values, "model"),
            walk=_section(WalkSection, values, "walk"),
            mpc=_section(MPCSection, values, "mpc",
                         solve_period=sched.first_period if sp is None else sp),
            sim=_section(SimSection, values, "sim"))
        try:
            walk = design.make_walk()
        except ValueError as e:
            raise SpecError(source, "walk", f"a consistent walk ({e})") from None
        if values["walk.kind"] == "footprints":
            check_crossing(walk, source)
        check_adapt(values, walk, source)
        return design

    @property
    def name(self) -> str:
        return self.values["name"]

    @property
    def robot(self) -> dict:
        return {"model": self.values["robot.model"]}

    @property
    def dart(self) -> dict:
        return dict(self.values["dart"])

    @property
    def codegen(self) -> dict:
        return dict(self.values["codegen"])

    @property
    def omega(self) -> float:
        """LIPM natural frequency [1/s] of the design's model (eq. 3)."""
        return self.model.omega

    @property
    def qp_shape(self) -> tuple:
        """What fixes the structure of the MPC's QP (which compiled loop build a design shares
        is a function of it, `workbench.codegen.loop.build_group`): control samples,
        prediction samples, rows per sample, hard terminal rows, the plugin and its options;
        not the numbers (weights, sampling times, omega)."""
        s, m = self.schedule, self.mpc
        return (s.n_vars_per_axis, s.n_pred, m.rows_per_sample, m.terminal == "hard", m.solver,
                json.dumps(m.solver_options, sort_keys=True))

    def make_walk(self) -> Walk:
        """The design's `Walk` (footprints and timing): made once per design (both are
        immutable), then the same object."""
        walk = self.__dict__.get("_walk")
        if walk is None:
            walk = self._make_walk()
            object.__setattr__(self, "_walk", walk)
        return walk

    def _make_walk(self) -> Walk:
        w, m = self.walk, self.model
        timing = dict(t_init=w.t_init, t_ds=w.t_ds, t_ss=w.t_ss, t_final=w.t_final,
                      foot_length=m.foot_length, foot_width=m.foot_width)
        if w.kind == "footprints":
            fp = w.footprints
            if not isinstance(fp, list) or len(fp) < 3 or not all(
                    isinstance(f, list) and len(f) == 3 for f in fp):
                raise SpecError(self.source, "walk.footprints",
                                "a list of at least 3 [x, y, yaw] footprints", fp)
            for i, f in enumerate(fp):
                if not all(isinstance(x, (int, float)) and not isinstance(x, bool)
                           and math.isfinite(x) and abs(x) <= MAX_COORD for x in f):
                    raise SpecError(self.source, f"walk.footprints[{i}]", "[x, y, yaw] finite "
                                    f"numbers of magnitude at most {MAX_COORD:g} [m, m, rad]", f)
            sides = ["right", "left"] if w.first == "left" else ["left", "right"]
            feet = tuple(Footprint(float(f[0]), float(f[1]), float(f[2]), sides[i % 2])
                         for i, f in enumerate(fp))
            return Walk(feet, **timing)
        yaw = w.yaw_per_step if w.kind == "turning" else 0.0
        return turning_walk(w.n_steps, w.stride, w.lateral, yaw, w.first, **timing)

    @property
    def duration(self) -> float:
        """Simulated time [s]: ``sim.duration`` or the whole walk."""
        d = self.sim.duration
        return float(d) if d is not None else self.make_walk().duration

    def to_dict(self) -> dict:
        """The fully resolved flat dict (JSON-able)."""
        return {k: dict(v) if isinstance(v, dict) else v for k, v in self.values.items()}

    def with_updates(self, **dotted) -> Design:
        """A copy with dotted keys replaced (``model__z_com=0.9`` or ``**{"model.z_com": 0.9}``)."""
        d = self.to_dict()
        d.update({k.replace("__", "."): v for k, v in dotted.items()})
        return Design.from_dict(d, self.source, self.base_dir)

    def __repr__(self) -> str:
        return (f"Design({self.name!r}, schedule={self.schedule.name!r}, "
                f"terminal={self.mpc.terminal!r}, solver={self.mpc.solver!r})")
