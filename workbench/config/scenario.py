"""Scenarios: what happens to a walk (pushes) and free keys for the stages.

A scenario is written in a study file as ``[[scenarios]]`` with a ``name``, a list of
``pushes`` and any other keys, which stay in `Scenario.extra` for the stage that reads them (the
dart stage's options, for example). A push is at time ``t`` [s] either an instantaneous COM
velocity change ``dv = [x, y]`` [m/s] or a force ``force = [x, y]`` [N] held for ``duration``
[s]. How a stage turns them into ticks is `workbench.sim.common.push_ticks`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..errors import SpecError

#: the plausible ranges of a push, checked by `Scenario.from_dict` (a velocity change beyond
#: 3 m/s or a force beyond 10 kN is a unit mistake; no biped survives either); the push time
#: is checked against the walk's simulated time by the study (`push_outside`)
PUSH_LIMITS = {"dv": 3.0, "force": 10000.0, "duration": 5.0}


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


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
            if not _finite(t) or t < 0:
                raise SpecError(source, f"{key}.t", "a finite time >= 0 [s]", t)
            if ("dv" in p) == ("force" in p):
                raise SpecError(source, key, "exactly one of dv [m/s] or force [N]", p)
            vec_key = "dv" if "dv" in p else "force"
            vec = p[vec_key]
            lim = PUSH_LIMITS[vec_key]
            unit = "m/s" if vec_key == "dv" else "N"
            if not (isinstance(vec, list) and len(vec) == 2 and all(_finite(x) for x in vec)):
                raise SpecError(source, f"{key}.{vec_key}", "a list [x, y] of two numbers "
                                "(finite)", vec)
            if any(abs(x) > lim for x in vec):
                raise SpecError(source, f"{key}.{vec_key}", f"components in [-{lim:g}, {lim:g}] "
                                f"[{unit}]", vec)
            dur = p.get("duration", 0.0)
            dlim = PUSH_LIMITS["duration"]
            if vec_key == "force" and (not _finite(dur) or not 0 < dur <= dlim):
                raise SpecError(source, f"{key}.duration",
                                f"a positive duration in (0, {dlim:g}] [s]", dur)
            if vec_key == "dv" and "duration" in p:
                raise SpecError(source, f"{key}.duration", "no duration for a dv push (it is "
                                "instantaneous)", dur)
            pushes.append(Push(float(t), tuple(map(float, vec)) if vec_key == "dv" else None,
                               tuple(map(float, vec)) if vec_key == "force" else None,
                               float(dur)))
        return cls(name, tuple(pushes), d)

    def push_outside(self, duration: float) -> str | None:
        """The key of the first push not inside the simulated time [0, duration) s (a force's
        end too), or None."""
        for i, p in enumerate(self.pushes):
            if p.t >= duration or p.t + p.duration > duration + 1e-9:
                return f"scenario {self.name}.pushes[{i}].t"
        return None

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
