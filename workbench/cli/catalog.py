"""`workbench list`: what the tool knows, read from the one place that defines each fact.

* keys: the design keys (`workbench.config.design.KEYS`), the full-body options ``dart.*``
  (`workbench.sim.fullbody.OPTIONS`) and the codegen stage's ``codegen.*``
  (`workbench.codegen.stage.KEYS`): type, default, unit (the ``[...]`` of the description) and
  the description;
* keys --model: the keys of a robot model file (`workbench.config.robot_keys.MODEL_KEYS`):
  type, default, unit, what it accepts (range or choices) and meaning;
* schedules: the named tables (`workbench.config.schedule.named_tables`);
* plugins: the QP plugins a design may name, whether this CasADi loads them and generates C;
* studies: the study files of a directory (default ``studies/``);
* models: the robot model files shipped with the package (`workbench.sim.robot.MODELS_DIR`).
"""

from __future__ import annotations

import re
from pathlib import Path

from workbench import tomlio
from workbench.config.keys import suggest
from workbench.errors import SpecError

#: a unit in a description: ``[m]``, ``[1/s]``, ``[N m s/rad]`` (no commas: ``[x, y, yaw]`` is not)
_UNIT = re.compile(r"\[([A-Za-z0-9/^%. ]+)\]")
TOPICS = ("keys", "schedules", "plugins", "studies", "models")


def unit_of(description: str) -> str:
    """The first bracketed unit of a description, or ``""``."""
    m = _UNIT.search(description)
    return m.group(1) if m else ""


def _dart_type(name: str, default) -> str:
    from workbench.sim.fullbody.options import CHOICES, FLAGS

    if name in CHOICES:
        return "string"
    if name in FLAGS:
        return "boolean"
    return "number"


def key_rows() -> list[dict]:
    """Every key a design accepts: key, type, default, unit, description."""
    from workbench.codegen.stage import KEYS as CODEGEN
    from workbench.config.design import KEYS
    from workbench.sim.fullbody.options import OPTIONS

    rows = [dict(key=k, type=t, default=d, description=s) for k, (d, t, s) in KEYS.items()]
    rows += [dict(key=f"dart.{k}", type=_dart_type(k, d), default=d, description=s)
             for k, (d, s) in OPTIONS.items()]
    rows += [dict(key=f"codegen.{k}", type=t, default=d, description=s)
             for k, (d, t, s) in CODEGEN.items()]
    for r in rows:
        r["unit"] = unit_of(r["description"])
    return rows


def schedule_rows() -> list[dict]:
    """The named schedule tables: name, variables per axis, horizon [s], description."""
    from workbench.config.schedule import load_schedule, named_tables

    out = []
    for name in named_tables():
        s = load_schedule(name)
        out.append(dict(name=name, n_vars_per_axis=s.n_vars_per_axis, horizon_s=s.horizon,
                        description=s.description))
    return out


def plugin_rows() -> list[dict]:
    """The QP plugins: name, whether this CasADi build loads it, whether it generates C."""
    from workbench.config.plugins import PLUGINS
    from workbench.mpc.solvers.casadi_conic import available

    loads = set(available())
    return [dict(name=n, loads=n in loads, generates_c=p.generates_c) for n, p in PLUGINS.items()]


def study_rows(directory: str | Path = "studies") -> list[dict]:
    """The study files of `directory`: file, name, description (read, not expanded)."""
    out = []
    for p in sorted(Path(directory).glob("*.toml")):
        try:
            head = tomlio.read(p).get("study", {})
        except (OSError, SpecError) as err:  # listed as unreadable, the others still listed
            head = {"description": f"(unreadable: {type(err).__name__})"}
        out.append(dict(file=str(p), name=head.get("name", ""),
                        description=head.get("description", "")))
    return out


#: where a study given by its name is looked for (`study_file`), as `list studies` does
STUDIES_DIR = "studies"


def study_file(arg: str, directory: str | Path = STUDIES_DIR) -> str:
    """The study file `arg` names: a path as given (`load_study` reports a missing file),
    else a bare name (no ``/``, no ``.toml``): the study of `directory` whose file name or
    ``[study] name`` it is, as `list studies` prints them. An unknown name is a SpecError
    listing the known ones, with the closest ("did you mean")."""
    if Path(arg).exists() or "/" in arg or arg.endswith(".toml"):
        return arg
    rows = study_rows(directory) if Path(directory).is_dir() else []
    for r in rows:
        if arg in (r["name"], Path(r["file"]).stem):
            return r["file"]
    names = sorted({r["name"] or Path(r["file"]).stem for r in rows})
    known = (f"({', '.join(names)})" if names else f"(there is no {directory}/ here)")
    raise SpecError(arg, "study", f"a study TOML file or the name of one in {directory}/ "
                    + known + suggest(arg, names), arg)


def model_rows() -> list[dict]:
    """The robot model files shipped with the package: name, file, URDF."""
    from workbench.sim.robot import MODELS_DIR

    out = []
    for p in sorted(MODELS_DIR.glob("*.toml")):
        robot = tomlio.read(p).get("robot", {})
        out.append(dict(name=p.stem, file=str(p), urdf=robot.get("urdf", "")))
    return out


def _show(v) -> str:
    if v is None:
        return "unset"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return repr(v)
    if isinstance(v, tuple):
        return str(list(v))
    return str(v)


def _columns(rows: list[list[str]]) -> list[str]:
    """Rows of cells as left-aligned columns (the last one not padded)."""
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]) - 1)]
    return ["  ".join(c.ljust(w) for c, w in zip(r, widths)) + "  " + r[-1] for r in rows]


def model_key_rows() -> list[dict]:
    """Every key of a robot model file: key, type, default, unit, accepts, description."""
    from workbench.config.robot_keys import key_rows as model_keys

    return model_keys()


def listing(topic: str, studies_dir: str | Path = "studies", model: bool = False) -> str:
    """The text `workbench list TOPIC` prints (``model``: `list keys --model`, the keys of
    a robot model file)."""
    if topic == "keys" and model:
        rows = [["key", "type", "default", "unit", "accepts", "description"]]
        rows += [[r["key"], r["type"], r["default"] if r["default"] == "required"
                  else _show(r["default"]), r["unit"] or "-", r["accepts"], r["description"]]
                 for r in model_key_rows()]
    elif topic == "keys":
        rows = [["key", "type", "default", "unit", "description"]]
        rows += [[r["key"], r["type"], _show(r["default"]), r["unit"] or "-", r["description"]]
                 for r in key_rows()]
    elif topic == "schedules":
        rows = [["name", "vars/axis", "horizon [s]", "description"]]
        rows += [[r["name"], str(r["n_vars_per_axis"]), f"{r['horizon_s']:.3f}",
                  r["description"]] for r in schedule_rows()]
    elif topic == "plugins":
        rows = [["plugin", "loads here", "generates C"]]
        rows += [[r["name"], "yes" if r["loads"] else "no", "yes" if r["generates_c"] else "no"]
                 for r in plugin_rows()]
    elif topic == "studies":
        rows = [["file", "name", "description"]]
        rows += [[r["file"], r["name"], r["description"]] for r in study_rows(studies_dir)]
        if len(rows) == 1:
            return f"no study files (*.toml) in {studies_dir}"
    elif topic == "models":
        rows = [["name", "urdf", "file"]]
        rows += [[r["name"], r["urdf"], r["file"]] for r in model_rows()]
    else:
        raise ValueError(f"unknown topic {topic!r}, expected one of {', '.join(TOPICS)}")
    return "\n".join(_columns(rows))
