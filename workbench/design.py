"""A design: robot model parameters, walk, MPC schedule and options, simulation settings.

A design is given as a flat dict of dotted keys (``"mpc.schedule"``) or nested tables
(``{"mpc": {"schedule": ...}}``), as written in a study file. `Design.from_dict` validates every
key and raises `SpecError` naming the file and the key; `Design.to_dict` gives the fully
resolved flat dict (stable, JSON-able: the study store hashes it).

The keys, their defaults and meaning are in `KEYS`; ``dart.*`` and ``codegen.*`` keys are kept
as free tables for the stages that validate them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from .dynamics import omega_of
from .errors import SpecError
from .schedule import Schedule, load_schedule
from .walk import Footprint, Walk, turning_walk

_NUM, _INT, _STR, _ANY = "number", "integer", "string", "any"

#: dotted key -> (default, type, description)
KEYS: dict[str, tuple] = {
    "name": ("design", _STR, "design name"),
    "model.g": (9.81, _NUM, "gravity [m/s^2]"),
    "model.z_com": (0.80, _NUM, "COM height of the LIPM [m]"),
    "model.mass": (60.0, _NUM, "total mass [kg] (converts push forces to accelerations)"),
    "model.foot_length": (0.19, _NUM, "foot rectangle along foot x [m]"),
    "model.foot_width": (0.095, _NUM, "foot rectangle along foot y [m]"),
    "walk.kind": ("straight", _STR, "straight | turning | footprints"),
    "walk.n_steps": (8, _INT, "forward steps (a closing step is added)"),
    "walk.stride": (0.2, _NUM, "distance between consecutive footprints along the path [m]"),
    "walk.lateral": (0.19, _NUM, "lateral distance between the feet [m]"),
    "walk.yaw_per_step": (0.0, _NUM, "heading change per step [rad] (turning walks)"),
    "walk.first": ("left", _STR, "first stance foot: left | right"),
    "walk.footprints": (None, _ANY, "kind = footprints: list of [x, y, yaw] f_0 .. f_{n+1}"),
    "walk.t_init": (0.9, _NUM, "initial double support [s]"),
    "walk.t_ds": (0.1, _NUM, "double support of each step [s]"),
    "walk.t_ss": (0.8, _NUM, "single support of each step [s]"),
    "walk.t_final": (2.0, _NUM, "standing time after the closing step [s]"),
    "mpc.schedule": ("table1", _ANY, "named table, path of a schedule TOML or inline table"),
    "mpc.q": (None, _NUM, "override: q on every prediction sample"),
    "mpc.r": (None, _NUM, "override: r on every control sample"),
    "mpc.terminal": ("none", _STR, "none | weight | hard (Sec. 3.4)"),
    "mpc.q_terminal": (100.0, _NUM, "terminal weight q_N when terminal = weight"),
    "mpc.solver": ("daqp", _STR, "CasADi conic plugin: daqp | qpoases | qrqp | osqp | proxqp"),
    "mpc.solver_options": ({}, _ANY, "options merged into the plugin's"),
    "mpc.ds_polygon": ("box", _STR, "double support: box (paper) | hull (exact)"),
    "mpc.preview": (3, _ANY, "footprints previewed by the CP reference: integer or 'all'"),
    "mpc.solve_period": (None, _NUM, "re-solve period [s] (default: first control period)"),
    "mpc.slack_weight": (1e5, _NUM, "penalty of the soft-constraint fallback"),
    "sim.dt": (0.001, _NUM, "plant integration and metrics sampling [s]"),
    "sim.duration": (None, _NUM, "simulated time [s] (default: the whole walk)"),
    "sim.diverge_m": (0.5, _NUM, "CP error at which a run counts as diverged [m]"),
    "robot.model": (None, _STR, "robot model TOML (dart stage)"),
}
FREE_SECTIONS = ("dart", "codegen")
ENUMS = {
    "walk.kind": ("straight", "turning", "footprints"),
    "walk.first": ("left", "right"),
    "mpc.terminal": ("none", "weight", "hard"),
    "mpc.ds_polygon": ("box", "hull"),
}
POSITIVE = {"model.g", "model.z_com", "model.mass", "model.foot_length", "model.foot_width",
            "walk.t_init", "walk.t_ss", "walk.lateral", "mpc.q_terminal", "mpc.solve_period",
            "mpc.slack_weight", "sim.dt", "sim.duration", "sim.diverge_m", "mpc.r"}
NON_NEGATIVE = {"walk.t_ds", "walk.t_final", "walk.stride", "mpc.q"}


def flatten(d: dict, prefix: str = "") -> dict:
    """Nested tables -> dotted keys (free sections and inline schedules stay whole)."""
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and key not in ("mpc.schedule", "mpc.solver_options") \
                and key not in FREE_SECTIONS and not key.startswith(tuple(
                    s + "." for s in FREE_SECTIONS)):
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out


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


@dataclass(frozen=True)
class Section:
    """Attribute access to one section of a design (model, walk, mpc, sim)."""

    values: dict

    def __getattr__(self, name):
        try:
            return self.values[name]
        except KeyError:
            raise AttributeError(name) from None


@dataclass(frozen=True)
class Design:
    """A validated design; build with `Design.from_dict`."""

    values: dict
    source: str = "<design>"
    base_dir: Path | None = None
    schedule: Schedule = field(default=None, repr=False, compare=False)

    @classmethod
    def from_dict(cls, d: dict | None = None, source: str = "<design>",
                  base_dir: str | Path | None = None) -> Design:
        d = flatten(dict(d or {}))
        if base_dir is None and source and Path(str(source)).suffix == ".toml":
            base_dir = Path(str(source)).parent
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
                    + _suggest(key))
            values[key] = _check_type(source, key, v, KEYS[key][1])
        for key, allowed in ENUMS.items():
            if values[key] not in allowed:
                raise SpecError(source, key, "one of " + ", ".join(allowed), values[key])
        for key in POSITIVE:
            if values[key] is not None and values[key] <= 0:
                raise SpecError(source, key, "a positive number", values[key])
        for key in NON_NEGATIVE:
            if values[key] is not None and values[key] < 0:
                raise SpecError(source, key, "a non-negative number", values[key])
        if values["walk.n_steps"] < 1:
            raise SpecError(source, "walk.n_steps", "an integer >= 1", values["walk.n_steps"])
        pv = values["mpc.preview"]
        if pv != "all" and (isinstance(pv, bool) or not isinstance(pv, int) or pv < 1):
            raise SpecError(source, "mpc.preview", "a positive integer or 'all'", pv)
        from .mpc import PLUGINS

        if values["mpc.solver"] not in PLUGINS:
            raise SpecError(source, "mpc.solver", "one of " + ", ".join(PLUGINS),
                            values["mpc.solver"])
        if not isinstance(values["mpc.solver_options"], dict):
            raise SpecError(source, "mpc.solver_options", "a table", values["mpc.solver_options"])
        if values["walk.lateral"] < values["model.foot_width"] and values["walk.kind"] != \
                "footprints":
            raise SpecError(source, "walk.lateral", f"at least the foot width "
                            f"{values['model.foot_width']} m (feet would overlap)",
                            values["walk.lateral"])
        values.update({f"{s}": free[s] for s in FREE_SECTIONS})
        base = Path(base_dir) if base_dir is not None else None
        sched = load_schedule(values["mpc.schedule"], str(source), base)
        sched = sched.with_weights(values["mpc.q"], values["mpc.r"],
                                   values["mpc.q_terminal"] if values["mpc.terminal"] == "weight"
                                   else None)
        sp = values["mpc.solve_period"]
        if sp is not None and sp > sched.first_period + 1e-12:
            raise SpecError(source, "mpc.solve_period", f"at most the first control period "
                            f"{sched.first_period} s of the schedule", sp)
        if sp is not None and abs(sp / values["sim.dt"] - round(sp / values["sim.dt"])) > 1e-9:
            raise SpecError(source, "mpc.solve_period", f"a multiple of sim.dt = "
                            f"{values['sim.dt']} s", sp)
        design = cls(values, str(source), base, sched)
        try:
            design.make_walk()
        except ValueError as e:
            raise SpecError(source, "walk", f"a consistent walk ({e})") from None
        return design

    # --- sections -------------------------------------------------------------------------
    def _section(self, name: str) -> Section:
        pre = name + "."
        return Section({k[len(pre):]: v for k, v in self.values.items() if k.startswith(pre)})

    @property
    def name(self) -> str:
        return self.values["name"]

    @property
    def model(self) -> Section:
        return self._section("model")

    @property
    def walk(self) -> Section:
        return self._section("walk")

    @property
    def sim(self) -> Section:
        return self._section("sim")

    @property
    def mpc(self) -> Section:
        s = self._section("mpc")
        if s.values["solve_period"] is None:
            s.values["solve_period"] = self.schedule.first_period
        return s

    @property
    def robot(self) -> dict:
        return self._section("robot").values

    @property
    def dart(self) -> dict:
        return dict(self.values["dart"])

    @property
    def codegen(self) -> dict:
        return dict(self.values["codegen"])

    @property
    def omega(self) -> float:
        return omega_of(self.values["model.g"], self.values["model.z_com"])

    def make_walk(self) -> Walk:
        v = self.values
        timing = dict(t_init=v["walk.t_init"], t_ds=v["walk.t_ds"], t_ss=v["walk.t_ss"],
                      t_final=v["walk.t_final"], foot_length=v["model.foot_length"],
                      foot_width=v["model.foot_width"])
        if v["walk.kind"] == "footprints":
            fp = v["walk.footprints"]
            if not isinstance(fp, list) or len(fp) < 3 or not all(
                    isinstance(f, list) and len(f) == 3 for f in fp):
                raise SpecError(self.source, "walk.footprints",
                                "a list of at least 3 [x, y, yaw] footprints", fp)
            sides = ["right", "left"] if v["walk.first"] == "left" else ["left", "right"]
            feet = tuple(Footprint(float(f[0]), float(f[1]), float(f[2]), sides[i % 2])
                         for i, f in enumerate(fp))
            return Walk(feet, **timing)
        yaw = v["walk.yaw_per_step"] if v["walk.kind"] == "turning" else 0.0
        return turning_walk(v["walk.n_steps"], v["walk.stride"], v["walk.lateral"], yaw,
                            v["walk.first"], **timing)

    @property
    def duration(self) -> float:
        d = self.values["sim.duration"]
        return float(d) if d is not None else self.make_walk().duration

    def to_dict(self) -> dict:
        """The fully resolved flat dict (JSON-able)."""
        out = {}
        for k, v in self.values.items():
            out[k] = dict(v) if isinstance(v, dict) else v
        return out

    def with_updates(self, **dotted) -> Design:
        d = self.to_dict()
        d.update({k.replace("__", "."): v for k, v in dotted.items()})
        return Design.from_dict(d, self.source, self.base_dir)

    def __repr__(self) -> str:
        return (f"Design({self.name!r}, schedule={self.schedule.name!r}, "
                f"terminal={self.values['mpc.terminal']!r}, solver={self.values['mpc.solver']!r})")


def _suggest(key: str) -> str:
    import difflib

    m = difflib.get_close_matches(key, list(KEYS), n=1)
    return f"; did you mean {m[0]!r}?" if m else ""


# --- scenarios -----------------------------------------------------------------------------
@dataclass(frozen=True)
class Push:
    """A push at time t [s]: an instantaneous COM velocity change dv (2,) [m/s], or a force
    (2,) [N] held for `duration` [s]."""

    t: float
    dv: tuple | None = None
    force: tuple | None = None
    duration: float = 0.0


@dataclass(frozen=True)
class Scenario:
    """A scenario: a name, pushes, and free keys for the stages (``extra``)."""

    name: str = "nominal"
    pushes: tuple = ()
    extra: dict = field(default_factory=dict)

    @classmethod
    def from_dict(cls, d: dict | None, source: str = "<scenario>") -> Scenario:
        d = dict(d or {})
        name = d.pop("name", "nominal")
        if not isinstance(name, str) or not name:
            raise SpecError(source, "scenario.name", "a non-empty string", name)
        pushes = []
        raw = d.pop("pushes", [])
        if "push" in d:
            raw = list(raw) + [d.pop("push")]
        if not isinstance(raw, list):
            raise SpecError(source, f"scenario {name}.pushes", "a list of push tables", raw)
        for i, p in enumerate(raw):
            key = f"scenario {name}.pushes[{i}]"
            if not isinstance(p, dict):
                raise SpecError(source, key, "a table {t, dv} or {t, force, duration}", p)
            unknown = set(p) - {"t", "dv", "force", "duration"}
            if unknown:
                raise SpecError(source, f"{key}.{sorted(unknown)[0]}", "one of t, dv, force, "
                                "duration")
            t = p.get("t")
            if isinstance(t, bool) or not isinstance(t, (int, float)) or t < 0:
                raise SpecError(source, f"{key}.t", "a time >= 0 [s]", t)
            if ("dv" in p) == ("force" in p):
                raise SpecError(source, key, "exactly one of dv [m/s] or force [N]", p)
            vec_key = "dv" if "dv" in p else "force"
            vec = p[vec_key]
            if not (isinstance(vec, list) and len(vec) == 2 and all(
                    isinstance(x, (int, float)) and not isinstance(x, bool) for x in vec)):
                raise SpecError(source, f"{key}.{vec_key}", "a list [x, y] of two numbers", vec)
            dur = p.get("duration", 0.0)
            if vec_key == "force" and (not isinstance(dur, (int, float)) or dur <= 0):
                raise SpecError(source, f"{key}.duration", "a positive duration [s]", dur)
            pushes.append(Push(float(t), tuple(map(float, vec)) if vec_key == "dv" else None,
                               tuple(map(float, vec)) if vec_key == "force" else None,
                               float(dur)))
        return cls(name, tuple(pushes), d)

    def to_dict(self) -> dict:
        out = {"name": self.name, "pushes": []}
        for p in self.pushes:
            q = {"t": p.t}
            if p.dv is not None:
                q["dv"] = list(p.dv)
            else:
                q["force"], q["duration"] = list(p.force), p.duration
            out["pushes"].append(q)
        out.update(self.extra)
        return out
