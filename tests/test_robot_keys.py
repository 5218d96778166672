"""Robot model files against their declarative key table (`workbench.config.robot_keys`).

* every shipped model loads to exactly the spec the loader gave before the table existed:
  `tests/data/robot_specs.json` holds each field's type and value as the old inline-lambda
  `load_robot_spec` (commit f5cb05b) computed them, written before the loader was changed
  (paths relative to example-robot-data's share directory);
* every key of the table is in the annotated example of models/README.md, and no other;
* `workbench list keys --model` prints the table;
* a bad value is one line naming the file and the key, exit 2.
"""

from __future__ import annotations

import dataclasses
import json
import pathlib
import re

import pytest

from workbench.cli import main
from workbench.config.robot_keys import MODEL_KEYS
from workbench.sim.robot import MODELS_DIR, example_robot_data_share, load_robot_spec
from workbench.tomlio import tomllib

DATA = pathlib.Path(__file__).parent / "data" / "robot_specs.json"
REFERENCE = json.loads(DATA.read_text())
SHARE = "<example-robot-data>/"
#: RobotSpec fields added after the reference was captured, and their value in every shipped
#: model (the one that changes nothing: no turned sole frame)
ADDED = {"sole_rpy": (0.0, 0.0, 0.0)}


def _decode(kind: str, value, share: pathlib.Path):
    if kind == "Path":
        return share / value.removeprefix(SHARE)
    if kind == "tuple":
        return tuple(value)
    if kind == "dict" and all(isinstance(v, str) and v.startswith(SHARE) for v in value.values()):
        return {k: share / v.removeprefix(SHARE) for k, v in value.items()}
    return value


@pytest.mark.parametrize("robot", sorted(REFERENCE))
def test_shipped_model_loads_to_the_old_loaders_spec(robot):
    spec = load_robot_spec(robot)
    share = example_robot_data_share()
    ref = REFERENCE[robot]
    names = {f.name for f in dataclasses.fields(spec)} - {"raw", "source"}
    # fields added since: each at the value that leaves the others' meaning as it was
    for name, value in ADDED.items():
        assert getattr(spec, name) == value, name
    assert names - set(ADDED) == set(ref), "a RobotSpec field without a reference (or one gone)"
    names -= set(ADDED)
    for name in sorted(names):
        kind, value = ref[name]
        got = getattr(spec, name)
        want = _decode(kind, value, share)
        assert got == want, name
        assert (type(got).__name__ if not isinstance(got, pathlib.Path) else "Path") == kind, name
    assert spec.source.endswith(f"{robot}.toml")


# --- the table, its documentation and its listing -----------------------------------------------
def _example() -> str:
    text = (MODELS_DIR / "README.md").read_text()
    m = re.search(r"```toml\n(.*?)```", text, re.DOTALL)
    assert m, "models/README.md must contain the annotated ```toml example"
    return m.group(1)


def _keys_of(raw: dict) -> set:
    """The dotted keys of a parsed model file, the table-valued keys whole (written here, not
    taken from the code under test: a section's keys, packages and controller whole, and
    posture.joints whole)."""
    out = set()
    for sec, body in raw.items():
        if sec in ("packages", "controller"):
            out.add(sec)
            continue
        out |= {f"{sec}.{k}" for k in body}
    return out


def test_every_key_of_the_table_is_in_the_annotated_example_and_no_other():
    documented = _keys_of(tomllib.loads(_example()))
    assert documented == set(MODEL_KEYS), (
        f"in the table, not in models/README.md: {sorted(set(MODEL_KEYS) - documented)}; "
        f"in models/README.md, not in the table: {sorted(documented - set(MODEL_KEYS))}")
    # each key's line of the example says its unit where the table has one
    lines = _example().splitlines()
    for key, k in MODEL_KEYS.items():
        if not k.unit or "." not in key:
            continue
        name = key.split(".", 1)[1]
        i = next(i for i, ln in enumerate(lines) if ln.startswith(f"{name} ="))
        block = " ".join(lines[i:i + 4])
        assert f"[{k.unit}]" in block or f"{k.unit}]" in block, (key, k.unit)


def test_every_shipped_model_and_the_example_use_only_known_keys():
    for p in sorted(MODELS_DIR.glob("*.toml")):
        assert _keys_of(tomllib.loads(p.read_text())) <= set(MODEL_KEYS), p.name


def test_the_tables_defaults_are_of_their_type_and_in_their_range():
    for key, k in MODEL_KEYS.items():
        if k.required or k.default is None:
            continue
        if k.range:
            lo, hi, open_lo, open_hi = k.range
            assert lo <= k.default <= hi and not (open_lo and k.default == lo), key
        if k.choices:
            assert k.default in k.choices, key


def _rows(text: str) -> dict:
    lines = text.splitlines()
    return {c[0]: c for c in (re.split(r"\s{2,}", ln.strip()) for ln in lines[1:])}


def test_list_keys_model_prints_the_table(capsys):
    rc = main(["list", "keys", "--model"])
    out = capsys.readouterr().out
    assert rc == 0
    rows = _rows(out)
    assert list(rows) == list(MODEL_KEYS)
    assert rows["walk.com_height"][1:5] == ["number", "required", "m",
                                           "a positive number in (0, 3] [m]"]
    assert rows["feet.zmp_margin"][1:4] == ["number", "0.0", "m"]
    assert rows["contact.detector"][4] == "one of 'fcl', 'dart', 'ode', 'bullet'"
    assert rows["actuation.hold_damping"][3] == "N m s/rad"
    for key, cells in rows.items():
        assert len(cells) == 6 and cells[5] == MODEL_KEYS[key].meaning, key
    # the design keys are not mixed in, and `list keys` alone is unchanged (design keys)
    assert "mpc.schedule" not in rows
    main(["list", "keys"])
    assert "walk.com_height" not in _rows(capsys.readouterr().out)


# --- bad values: one line naming the file and the key, exit 2 -----------------------------------
@pytest.mark.parametrize("old,new,key,words", [
    ("com_height = 0.87", "com_height = 87", "walk.com_height", "(0, 3] [m]"),   # centimetres
    ("length = 0.21", "length = inf", "feet.length", "(0, 1] [m]"),
    ("com_height = 0.87", "com_hieght = 0.87", "walk.com_hieght", "'walk.com_height'"),
    ("[contact]", "[contacts]", "contacts", "'contact'"),
    ('torso_frame = "torso_2_link"', '# torso_frame = "torso_2_link"', "ik.torso_frame",
     "required"),
    ("friction = 1.0", "friction = \"high\"", "contact.friction", "(0, 10]"),
    ("self_collision = false", "self_collision = 0", "contact.self_collision", "true or false"),
    ('sole = "urdf"', 'sole = "box"', "feet.sole", "'rectangle'"),
    ("base_rpy = [0.0, 0.0, 0.0]", "base_rpy = [0.0, 0.0]", "posture.base_rpy",
     "three numbers [rad]"),
    ("zmp_margin = 0.015", "zmp_margin = 0.07", "feet.zmp_margin", "half the foot width"),
    ("joints = {}", "joints = { leg_left_4_joint = \"bent\" }", "posture.joints.leg_left_4_joint",
     "number [rad]"),
])
def test_a_bad_value_is_one_line_naming_the_file_and_the_key(tmp_path, capsys, old, new, key,
                                                             words):
    text = _example()
    assert old in text
    p = tmp_path / "robot.toml"
    p.write_text(text.replace(old, new, 1))
    rc = main(["model", "check", str(p), "--no-dart"])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1, err
    assert lines[0].startswith(f"error: {p}: {key}: expected ") and words in lines[0], lines[0]
