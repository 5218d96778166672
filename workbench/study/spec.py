"""Study files: a base design, explicit designs, sweep axes, scenarios and stages (TOML).

`load_study(path)` parses and validates a study file and expands it into resolved designs
(`Design.to_dict()` of every sweep point) and scenarios, each with a stable hash. Every problem
with the file raises `SpecError(file, key, expected, got)`. See studies/README.md for the format.

A design that names a robot (``robot.model``) is resolved against it here, once: the robot's COM
height, ZMP rectangle, lateral distance, mass and touchdown freeze
(`workbench.sim.robot_design.design_for_robot`) are in the params every stage of it runs. A
design without ``robot.model`` keeps its own numbers (today's defaults); its dart stage runs it
on `DEFAULT_ROBOT`, whose numbers the full-body preparation puts in at run time.

Every job also knows the files it reads (`Job.inputs`: role -> [path, SHA-256]); the store keeps
them beside the result, and a result whose inputs changed is stale (`workbench.study.store`).
"""

from __future__ import annotations

import fnmatch
import hashlib
import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from workbench import tomlio
from workbench.config import KEYS, Design, Scenario
from workbench.config.keys import flatten, is_free, suggest
from workbench.config.schedule import load_schedule, named_tables
from workbench.errors import SpecError
from workbench.sim.robot_design import DEFAULT_ROBOT, changed_by_robot, file_digest
from workbench.study.families import expand_family
from workbench.study.stages import STAGES
from workbench.study.sweep import AxisValue, expand_sweep

#: the longest job timeout a study may set [s]
MAX_TIMEOUT_S = 7 * 86400.0
TOP_LEVEL = ("study", "base", "designs", "sweep", "scenarios", "search")
STUDY_KEYS = ("name", "description", "stages", "timeout_s")


def stable_hash(obj: Any) -> str:
    """SHA-256 (hex, 16 digits) of the canonical JSON of obj: key order and process independent."""
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class DesignPoint:
    """A resolved design of the study: its name, `Design.to_dict()` and the hash of the latter."""

    name: str
    params: dict
    hash: str
    #: simulated time of the design's walk [s] (pushes must lie inside it)
    duration: float = field(default=0.0, compare=False)
    #: `Design.qp_shape`: the designs of one shape share a compiled MPC build
    qp_shape: tuple = field(default=(), compare=False)
    #: the files every job of the design reads: role -> [path, sha256] (the robot model file and
    #: its URDF of a design with ``robot.model``, a schedule file)
    inputs: dict = field(default_factory=dict, compare=False)
    #: key -> (the study's value, the robot's) of what the robot changed at resolution
    changed: dict = field(default_factory=dict, compare=False)


@dataclass(frozen=True)
class ScenarioPoint:
    """A scenario of the study (as given in the file, validated) and its hash."""

    name: str
    params: dict
    hash: str


@dataclass(frozen=True)
class StageSpec:
    """A stage to run, the names of the scenarios it runs on and the globs of the designs it
    runs (empty: every design)."""

    name: str
    scenarios: tuple[str, ...]
    designs: tuple[str, ...] = ()

    def runs(self, design: str) -> bool:
        """Whether the stage runs the design of this name."""
        return not self.designs or any(fnmatch.fnmatchcase(design, g) for g in self.designs)


@dataclass(frozen=True)
class Job:
    """One unit of work: design x stage x scenario, run in `workdir`."""

    design: str
    design_hash: str
    params: dict
    stage: str
    scenario: str
    scenario_hash: str
    scenario_params: dict
    workdir: str
    #: walks of this run that share the compiled MPC build of the design's QP
    #: (`workbench.codegen.loop.build_group`; the auto backend counts them; not part of the key)
    shares: int = 1
    #: the files the job reads, role -> [path, sha256] (`job_inputs`); with the params they
    #: decide whether a stored result of the key is still valid (`workbench.study.store`)
    inputs: dict = field(default_factory=dict, compare=False)

    @property
    def key(self) -> tuple[str, str, str]:
        return (self.design_hash, self.stage, self.scenario_hash)


@dataclass(frozen=True)
class Study:
    """A parsed, expanded study file."""

    name: str
    path: str
    text: str
    description: str
    stages: tuple[StageSpec, ...]
    timeout_s: float | None
    designs: tuple[DesignPoint, ...]
    scenarios: tuple[ScenarioPoint, ...]
    search: dict | None = None
    notes: tuple[str, ...] = field(default=())

    def jobs(self, out_dir: str | os.PathLike) -> list[Job]:
        """All design x stage x scenario jobs, design-major, with their work directories."""
        by_name = {s.name: s for s in self.scenarios}
        jobs, robots = [], {}
        for d in self.designs:
            for st in self.stages:
                if not st.runs(d.name):
                    continue
                for sname in st.scenarios:
                    s = by_name[sname]
                    slug = re.sub(r"[^A-Za-z0-9_.-]+", "_", sname)
                    workdir = Path(out_dir) / "runs" / d.hash / f"{st.name}-{slug}-{s.hash[:8]}"
                    jobs.append(
                        Job(d.name, d.hash, d.params, st.name, sname, s.hash, s.params,
                            str(workdir), inputs=job_inputs(d, st.name, robots))
                    )
        return jobs


def full_body(design: DesignPoint, stage: str) -> bool:
    """Whether the job walks the robot in DART: the dart stage, and the codegen stage of a design
    with a robot and fixed footprints (its package's test vectors include a short DART walk,
    `workbench.codegen.vectors.dart_ticks`)."""
    return stage == "dart" or (stage == "codegen" and bool(design.params.get("robot.model"))
                               and design.params.get("mpc.adapt", "none") == "none")


def job_inputs(design: DesignPoint, stage: str, robots: dict | None = None) -> dict:
    """role -> [path, sha256] of the files a job reads: the design's (`DesignPoint.inputs`), and
    for a job that walks the robot in DART (`full_body`) the robot's model file, URDF, SRDF and
    meshes (the design's robot, else `DEFAULT_ROBOT`). Digests are cached by path, mtime and
    size within the process; ``robots`` (model -> its inputs) saves the look-up for the
    jobs of one listing."""
    out = dict(design.inputs)
    if full_body(design, stage):
        from workbench.sim.robot_design import robot_inputs, robot_of

        model = design.params.get("robot.model") or DEFAULT_ROBOT
        robots = {} if robots is None else robots
        if model not in robots:
            robots[model] = robot_inputs(robot_of(model)[0], full_body=True)
        out.update(robots[model])
    return out


def _check_keys(flat: dict, source: str, where: str) -> None:
    """Refuse a key that is neither a design parameter nor in a free section, with a hint."""
    for k in flat:
        if k not in KEYS and not is_free(k):
            raise SpecError(source, f"{where}{k}", "a design parameter" + suggest(k, KEYS))


def _axis_values(values: Any, source: str, key: str) -> Any:
    """Replace schedule-family tables inside an axis list by the tables they generate."""
    if not isinstance(values, list):
        return values
    out = []
    for v in values:
        if isinstance(v, dict) and "family" in v:
            out.extend({"label": a.label, **a.value} for a in expand_family(v, source, key))
        else:
            out.append(v)
    return out


#: the keys of a random axis's distribution table (`workbench.study.sweep`)
DISTRIBUTION_KEYS = {"low", "high", "log", "integer"}


def _flat_axes(axes: dict, prefix: str = "") -> dict:
    """Random axes flattened to dotted keys, distribution tables {low, high, ...} kept whole."""
    out = {}
    for k, v in axes.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and v and not set(v) <= DISTRIBUTION_KEYS and not is_free(key):
            out.update(_flat_axes(v, key + "."))
        else:
            out[key] = v
    return out


def _sweep_points(raw: Any, source: str) -> list[dict[str, AxisValue]]:
    if raw is None:
        return [{}]
    blocks = raw if isinstance(raw, list) else [raw]
    if not blocks:
        raise SpecError(source, "sweep", "at least one sweep table", raw)
    points = []
    for i, block in enumerate(blocks):
        where = "sweep" if not isinstance(raw, list) else f"sweep[{i}]"
        if isinstance(block, dict) and isinstance(block.get("axes"), dict):
            kind = block.get("kind", "grid")
            axes = _flat_axes(block["axes"]) if kind == "random" else flatten(block["axes"])
            _check_keys(axes, source, f"{where}.axes.")
            if kind != "random":
                axes = {k: _axis_values(v, source, f"{where}.axes.{k}") for k, v in axes.items()}
            block = {**block, "axes": axes}
        _check_sweep_size(block, len(points), source, where)
        points.extend(expand_sweep(block, source, where))
    return points


#: the most sweep points of one study (all sweep tables together), refused before expansion
MAX_POINTS = 5000


def _check_sweep_size(block: Any, before: int, source: str, where: str) -> None:
    """Refuse a sweep table whose points would exceed `MAX_POINTS`, without expanding it."""
    if not isinstance(block, dict) or not isinstance(block.get("axes"), dict):
        return
    kind = block.get("kind", "grid")
    if kind == "random":
        n, key = block.get("samples"), f"{where}.samples"
        if not isinstance(n, int) or isinstance(n, bool):
            return
    else:
        lens = [len(v) for v in block["axes"].values() if isinstance(v, list)]
        n, key = (math.prod(lens) if kind == "grid" else max(lens, default=0)), f"{where}.axes"
    if before + n > MAX_POINTS:
        raise SpecError(source, key, f"at most {MAX_POINTS} sweep points in all (the limit)",
                        before + n)


def _design_name(prefix: str | None, point: dict[str, AxisValue]) -> str:
    parts = []
    for k, av in point.items():
        parts.append(av.label if k == "mpc.schedule" else f"{k.split('.')[-1]}={av.label}")
    body = ",".join(parts)
    if prefix and body:
        return f"{prefix}[{body}]"
    return prefix or body


def _make_design(flat: dict, source: str, origin: dict[str, str], base_dir: Path) -> DesignPoint:
    """Validate one design; a bad value is reported under the study key it came from.

    The hash covers every parameter of the design as the study gives it but the name (paths as
    written in the study), plus the rows of a named or inline schedule table; the content of
    the files the design reads (a schedule file, the robot model file and its URDF) is in its
    `inputs`, beside the key. The params handed to the stages are the design resolved against
    its robot (`resolve_robot_design`), with a schedule file inline and the robot model path
    resolved against the study directory, so that workers need not share the study's
    directory.
    """
    try:
        design = Design.from_dict(flat, source, base_dir)
    except SpecError as err:
        if err.source == source and err.key in origin:
            raise SpecError(source, origin[err.key], err.expected, err.got) from None
        raise
    params = design.to_dict()
    hashed = {k: v for k, v in params.items() if k != "name"}
    inputs = {}
    sched = params["mpc.schedule"]
    if isinstance(sched, str) and sched not in named_tables():
        table = load_schedule(sched, source, base_dir)
        path = Path(sched) if os.path.isabs(sched) else base_dir / sched
        if path.is_file():
            inputs["mpc.schedule"] = [str(path), file_digest(path)]
        else:  # pragma: no cover - load_schedule found it, so it is a file
            hashed["schedule.resolved"] = design.schedule.to_dict()["rows"]
    else:
        hashed["schedule.resolved"] = design.schedule.to_dict()["rows"]
        table = None
    model = params.get("robot.model")
    if isinstance(model, str) and not os.path.isabs(model) and (base_dir / model).exists():
        model = str((base_dir / model).resolve())
    resolved, changed = design, {}
    if isinstance(model, str) and model:
        resolved = _resolve_robot(design.with_updates(**{"robot.model": model}) if model !=
                                  params["robot.model"] else design, source,
                                  origin.get("robot.model", "robot.model"))
        changed = changed_by_robot(design, resolved)
        from workbench.sim.robot_design import robot_inputs, robot_of

        inputs.update(robot_inputs(robot_of(model)[0], full_body=False))
    params = resolved.to_dict()
    if table is not None:
        params["mpc.schedule"] = table.to_dict()
    return DesignPoint(design.name, params, stable_hash(hashed), resolved.duration,
                       resolved.qp_shape, inputs, changed)


def _resolve_robot(design: Design, source: str, key: str) -> Design:
    """The design with its robot's numbers; a robot model that does not load, or a design the
    robot's numbers make invalid, is one line naming the study key and the model file's."""
    from workbench.sim.robot_design import resolve_robot_design

    model = design.robot.get("model")
    try:
        return resolve_robot_design(design)
    except SpecError as err:
        raise robot_error(err, source, key, design.name, model, "the robot") from None


def robot_error(err: SpecError, source: str, key: str, design: str, model: str,
                what: str) -> SpecError:
    """One line for a robot model that does not load or fit a design: the model file's key
    first (a missing file: the study's key), then the design and the study key it came from."""
    if err.key == "robot.model":                      # the model file itself is missing
        return SpecError(source, key, f"{err.expected} for {what} of design {design}",
                         err.got if err.got is not None else model)
    if err.source == source:                          # the robot's numbers break the design
        return SpecError(source, key, f"a robot whose numbers make design {design} valid "
                         f"({Path(model).name} sets {err.key}, expected {err.expected})", err.got)
    return SpecError(err.source, err.key, f"{err.expected} ({what} of design {design}, "
                     f"{source}: {key})", err.got)


def _scenarios(raw: Any, source: str) -> tuple[ScenarioPoint, ...]:
    if raw is None:
        raw = [{"name": "nominal"}]
    if not isinstance(raw, list) or not raw:
        raise SpecError(source, "scenarios", "a non-empty array of tables [[scenarios]]", raw)
    out, names = [], set()
    for i, s in enumerate(raw):
        if not isinstance(s, dict) or not isinstance(s.get("name"), str) or not s["name"]:
            raise SpecError(source, f"scenarios[{i}].name", "a non-empty string", s)
        if s["name"] in names:
            raise SpecError(source, f"scenarios[{i}].name", "a name not used before", s["name"])
        names.add(s["name"])
        params = Scenario.from_dict(s, source).to_dict()
        out.append(ScenarioPoint(s["name"], params, stable_hash(params)))
    return tuple(out)


def _stages(raw: Any, scenarios: tuple[ScenarioPoint, ...], source: str,
            designs: tuple[DesignPoint, ...] = ()) -> tuple[StageSpec, ...]:
    """The stages of the study: a name, or a table {name, scenarios, designs} (``designs``:
    globs of design names, each matching one design at least). A stage may appear twice
    (different designs on different scenarios) when no design x scenario job is in both."""
    if raw is None:
        raw = ["nominal"]
    if not isinstance(raw, list) or not raw:
        raise SpecError(source, "study.stages", "a non-empty list of " + ", ".join(STAGES), raw)
    all_names = tuple(s.name for s in scenarios)
    out = []
    for i, st in enumerate(raw):
        key = f"study.stages[{i}]"
        if isinstance(st, str):
            st = {"name": st}
        if not isinstance(st, dict) or st.get("name") not in STAGES:
            raise SpecError(source, key, "one of " + ", ".join(STAGES), st)
        unknown = set(st) - {"name", "scenarios", "designs"}
        if unknown:
            raise SpecError(source, f"{key}.{sorted(unknown)[0]}",
                            "one of name, scenarios, designs")
        names = st.get("scenarios", list(all_names))
        if not isinstance(names, list) or not names:
            raise SpecError(source, f"{key}.scenarios", "a non-empty list of scenario names", names)
        for n in names:
            if n not in all_names:
                raise SpecError(source, f"{key}.scenarios", "names of [[scenarios]]", n)
        globs = st.get("designs", [])
        if not isinstance(globs, list) or not all(isinstance(g, str) and g for g in globs):
            raise SpecError(source, f"{key}.designs", "a list of design names or globs", globs)
        for g in globs:
            if designs and not any(fnmatch.fnmatchcase(d.name, g) for d in designs):
                raise SpecError(source, f"{key}.designs", "a name or glob matching a design "
                                "of the study", g)
        spec = StageSpec(st["name"], tuple(names), tuple(globs))
        for j, other in enumerate(out):
            both = [n for n in names if other.name == spec.name and n in other.scenarios]
            twice = [d.name for d in designs if spec.runs(d.name) and other.runs(d.name)]
            if both and twice:
                raise SpecError(source, key, f"a stage whose jobs are not also in "
                                f"study.stages[{j}] (design {twice[0]}, scenario {both[0]})",
                                st)
        out.append(spec)
    return tuple(out)


SEARCH_KEYS = ("minimise", "scenario", "push_boundary", "references")


def _search(raw: Any, scenarios: tuple[ScenarioPoint, ...], source: str) -> dict | None:
    """The [search] table: which metric (on which scenario) picks the winner of each budget."""
    if raw is None:
        return None
    if not isinstance(raw, dict):
        raise SpecError(source, "search", "a [search] table", raw)
    for k in raw:
        if k not in SEARCH_KEYS:
            raise SpecError(source, f"search.{k}", "one of " + ", ".join(SEARCH_KEYS))
    out = {"minimise": raw.get("minimise", "cp_err_rms_mm"),
           "scenario": raw.get("scenario", scenarios[0].name),
           "push_boundary": raw.get("push_boundary", False),
           "references": raw.get("references", ["table1", "table2_3"])}
    if not isinstance(out["minimise"], str):
        raise SpecError(source, "search.minimise", "a metric name", out["minimise"])
    if out["scenario"] not in {s.name for s in scenarios}:
        raise SpecError(source, "search.scenario", "the name of one of [[scenarios]]",
                        out["scenario"])
    if not isinstance(out["push_boundary"], bool):
        raise SpecError(source, "search.push_boundary", "true or false", out["push_boundary"])
    refs = out["references"]
    if not isinstance(refs, list):
        raise SpecError(source, "search.references", "a list of schedule tables", refs)
    for i, ref in enumerate(refs):
        load_schedule(ref, f"{source} (search.references[{i}])", Path(source).parent)
    return out


def _head(raw: dict, source: str) -> tuple[dict, str, str, float | None]:
    """The [study] table, checked: (table, name, description, timeout_s [s] or None)."""
    head = raw.get("study")
    if not isinstance(head, dict):
        raise SpecError(source, "study", "a [study] table with at least name = '...'", head)
    for k in head:
        if k not in STUDY_KEYS:
            raise SpecError(source, f"study.{k}", "one of " + ", ".join(STUDY_KEYS))
    name = head.get("name")
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9_.-]+", name):
        raise SpecError(source, "study.name", "a name of letters, digits, _ . -", name)
    description = head.get("description", "")
    if not isinstance(description, str):
        raise SpecError(source, "study.description", "a string", description)
    timeout = head.get("timeout_s")
    if timeout is not None and (
        isinstance(timeout, bool) or not isinstance(timeout, (int, float))
        or not 0 < timeout <= MAX_TIMEOUT_S
    ):
        raise SpecError(source, "study.timeout_s", f"a positive number of seconds, at most "
                        f"{MAX_TIMEOUT_S:g} (a week)", timeout)
    return head, name, description, float(timeout) if timeout is not None else None


def _entries(raw: dict, source: str) -> tuple[dict, list[dict]]:
    """The [base] parameters and the [[designs]] entries (at least one, maybe empty), flat."""
    base_raw = raw.get("base", {})
    if not isinstance(base_raw, dict):
        raise SpecError(source, "base", "a table of design parameters", base_raw)
    base = flatten(base_raw)
    _check_keys(base, source, "base.")
    explicit = raw.get("designs", [])
    if not isinstance(explicit, list) or not all(isinstance(d, dict) for d in explicit):
        raise SpecError(source, "designs", "an array of tables [[designs]]", explicit)
    entries = []
    for i, d in enumerate(explicit):
        flat = flatten(d)
        _check_keys(flat, source, f"designs[{i}].")
        if not isinstance(flat.get("name"), str) or not flat["name"]:
            raise SpecError(source, f"designs[{i}].name", "a non-empty design name", d)
        entries.append(flat)
    return base, entries or [{}]


def _designs(raw: dict, study_name: str, source: str,
             study_dir: Path) -> tuple[tuple[DesignPoint, ...], tuple[str, ...]]:
    """Every [[designs]] entry (or the base alone) at every sweep point, without duplicates,
    and the notes on the duplicates dropped."""
    base, entries = _entries(raw, source)
    points = _sweep_points(raw.get("sweep"), source)
    designs, names, by_hash, by_resolved, notes = [], set(), {}, {}, []
    for i_entry, entry in enumerate(entries):
        for point in points:
            flat = {**base, **entry, **{k: av.value for k, av in point.items()}}
            origin = {k: f"base.{k}" for k in base}
            origin.update({k: f"designs[{i_entry}].{k}" for k in entry})
            origin.update({k: f"sweep.axes.{k}" for k in point})
            prefix = entry.get("name") or (base.get("name") if not point else None)
            flat["name"] = _design_name(prefix, point) or study_name
            dp = _make_design(flat, source, origin, study_dir)
            if dp.name in names:
                raise SpecError(source, "designs", "unique design names", dp.name)
            if dp.hash in by_hash:
                notes.append(f"design {dp.name} is identical to {by_hash[dp.hash]}; run once")
                continue
            same = stable_hash([{k: v for k, v in dp.params.items() if k != "name"},
                                dp.inputs])
            if dp.changed and same in by_resolved:
                notes.append(f"design {dp.name} is identical to {by_resolved[same]} once "
                             "resolved against its robot; run once")
                continue
            names.add(dp.name)
            by_hash[dp.hash] = dp.name
            by_resolved[same] = dp.name
            designs.append(dp)
    return tuple(designs), tuple(notes)


def _robot_notes(designs: tuple[DesignPoint, ...], stages: tuple[StageSpec, ...],
                 origin_keys: set[str]) -> list[str]:
    """What the robot resolution did, said once: the numbers of each robot the designs name,
    values the study set that a robot replaced, and the dart stage's robot of designs that name
    none."""
    notes, by_robot = [], {}
    for d in designs:
        model = d.params.get("robot.model")
        if model:
            by_robot.setdefault(model, []).append(d)
    for model, ds in by_robot.items():
        p = ds[0].params
        notes.append(f"{len(ds)} designs resolved against robot {Path(model).name} in every "
                     f"stage: model.z_com = {p['model.z_com']:g} m, ZMP rectangle "
                     f"{p['model.foot_length']:g} x {p['model.foot_width']:g} m, walk.lateral = "
                     f"{p['walk.lateral']:g} m, model.mass = {p['model.mass']:.4g} kg")
        set_by_study = sorted({k for d in ds for k in d.changed if k in origin_keys})
        if set_by_study:
            notes.append(f"the robot {Path(model).name} replaces the study's "
                         + ", ".join(set_by_study))
    if "dart" in {s.name for s in stages}:
        free = [d.name for d in designs if not d.params.get("robot.model")]
        if free:
            notes.append(f"{len(free)} designs name no robot.model: their dart stage runs them "
                         f"on {DEFAULT_ROBOT} with its numbers, their nominal and codegen stages "
                         "keep the design's own (set robot.model to resolve them everywhere)")
    return notes


#: designs x walk checked on a robot in this process (the full-body preparation of each once)
_PREPARED: set = set()


def _check_robot(d: DesignPoint, source: str, robots: dict) -> None:
    """The dart stage's preparation of a design on its robot (posture, initial stance, every
    step reachable), once per robot and walk; a failure is one line naming the study key and
    the model file's key."""
    walk_keys = {k: v for k, v in d.params.items() if k.startswith(("walk.", "robot.", "model."))}
    key = stable_hash([walk_keys, job_inputs(d, "dart", robots)])   # the robot's files
    if key in _PREPARED:
        return
    from workbench.sim.fullbody.preparation import prepare

    design = Design.from_dict(d.params, source)
    try:
        prepare(design)
    except SpecError as err:
        model = d.params.get("robot.model") or DEFAULT_ROBOT
        raise robot_error(err, source, "robot.model", d.name, model, "the dart stage") from None
    _PREPARED.add(key)


def _check_jobs(designs: tuple[DesignPoint, ...], scenarios: tuple[ScenarioPoint, ...],
                stages: tuple[StageSpec, ...], source: str) -> None:
    """What the jobs need, checked before any runs: every push inside the simulated time of
    every design it is run on, the robot model files of a dart stage (and the URDF/SRDF they
    name), a C compiler for a codegen stage."""
    by_name = {s.name: Scenario.from_dict(s.params, source) for s in scenarios}
    for st in stages:
        for sname in st.scenarios:
            for d in (d for d in designs if st.runs(d.name)):
                key = by_name[sname].push_outside(d.duration)
                if key is not None:
                    raise SpecError(source, key, f"a push inside the simulated time [0, "
                                    f"{d.duration:g}) s of design {d.name}",
                                    by_name[sname].to_dict()["pushes"])
    names = [s.name for s in stages]
    if "dart" in names:
        for st in stages:
            if st.name == "dart":
                _check_dart_options([d for d in designs if st.runs(d.name)], by_name, st,
                                    source)
        from workbench.sim.robot_design import robot_of

        first: dict = {}
        for d in designs:
            if not any(st.name == "dart" and st.runs(d.name) for st in stages):
                continue
            first.setdefault(d.params.get("robot.model") or DEFAULT_ROBOT, d.name)
        for model, name in sorted(first.items()):
            try:
                robot_of(model)     # the model file, its URDF, frames, links and joints
            except SpecError as err:
                raise robot_error(err, source, "robot.model", name, model,
                                  "the dart stage") from None
    robots: dict = {}
    for d in designs:
        if any(full_body(d, st.name) and st.runs(d.name) for st in stages):
            _check_robot(d, source, robots)
    if "codegen" in names:
        from workbench.codegen.checks import BuildError, check_adapt, compiler

        for d in designs:
            check_adapt(d.params.get("mpc.adapt", "none"), f"{source} (design {d.name})",
                        d.params.get("mpc.nlp_solver", "gauss_newton"))

        try:
            compiler()
        except BuildError as err:
            raise SpecError(source, "study.stages", "a C compiler for the codegen stage",
                            str(err)) from None


def _study_keys(raw: dict) -> set[str]:
    """The design keys the study file sets anywhere (base, designs, sweep axes)."""
    keys = set(flatten(raw.get("base", {})) if isinstance(raw.get("base"), dict) else {})
    for d in raw.get("designs", []) if isinstance(raw.get("designs"), list) else []:
        keys |= set(flatten(d)) if isinstance(d, dict) else set()
    sweep = raw.get("sweep")
    for b in sweep if isinstance(sweep, list) else [sweep] if sweep else []:
        if isinstance(b, dict) and isinstance(b.get("axes"), dict):
            keys |= set(flatten(b["axes"]))
    return keys


def _check_dart_options(designs, scenarios: dict, stage: StageSpec, source: str) -> None:
    """The full-body options of every dart job (``dart.*`` of the design, the scenario's keys):
    known, typed, in their ranges, and every push ending within the run
    (`workbench.sim.fullbody.options.resolve_options`), before any job starts."""
    from types import SimpleNamespace

    from workbench.sim.fullbody.options import resolve_options

    for d in designs:
        view = SimpleNamespace(source=source, duration=d.duration,
                               dart=dict(d.params.get("dart") or {}))
        for sname in stage.scenarios:
            try:
                resolve_options(view, scenarios[sname], scenario_source=source)
            except SpecError as err:
                raise SpecError(source, err.key, f"{err.expected} (design {d.name}, dart "
                                "stage)", err.got) from None


def parse_study(text: str, source: str, study_dir: Path | None = None) -> Study:
    """Parse and expand a study given as TOML text; `source` names it in errors."""
    study_dir = study_dir or Path(".")
    raw = tomlio.loads(text, source)
    for k in raw:
        if k not in TOP_LEVEL:
            raise SpecError(source, k, "one of the tables " + ", ".join(TOP_LEVEL))
    head, name, description, timeout = _head(raw, source)
    designs, notes = _designs(raw, name, source, study_dir)
    scenarios = _scenarios(raw.get("scenarios"), source)
    stages = _stages(head.get("stages"), scenarios, source, designs)
    _check_jobs(designs, scenarios, stages, source)
    notes = notes + tuple(_robot_notes(designs, stages, _study_keys(raw)))
    return Study(
        name=name,
        path=source,
        text=text,
        description=description,
        stages=stages,
        timeout_s=timeout,
        designs=designs,
        scenarios=scenarios,
        search=_search(raw.get("search"), scenarios, source),
        notes=notes,
    )


def load_study(path: str | os.PathLike) -> Study:
    """Read, validate and expand the study file at `path`."""
    p = Path(path)
    source = str(path)
    try:
        text = p.read_text()
    except (FileNotFoundError, NotADirectoryError):
        raise SpecError(source, "file", "an existing study file") from None
    except (IsADirectoryError, UnicodeDecodeError, PermissionError) as err:
        raise SpecError(source, "file", "a readable UTF-8 TOML file", type(err).__name__) from None
    return parse_study(text, source, p.parent)


def resolve_design(study_path: str | os.PathLike, name: str) -> Design:
    """The design called `name` of the study file at `study_path`, validated.

    Raises SpecError naming the file if it does not exist or is not a valid study, or if no
    design of the study has that name (the error lists the study's designs).
    """
    study = load_study(study_path)
    for d in study.designs:
        if d.name == name:
            return Design.from_dict(d.params, str(study_path), Path(study_path).parent)
    names = [d.name for d in study.designs]
    listed = ", ".join(names[:20]) + (f" ... ({len(names)} designs)" if len(names) > 20 else "")
    raise SpecError(str(study_path), "design", "one of the study's designs: " + listed, name)
