"""Robot model files against their declarative key table (`workbench.config.robot_keys`).

* every shipped model loads to exactly the spec the loader gave before the table existed:
  `tests/data/robot_specs.json` holds each field's type and value as the old inline-lambda
  `load_robot_spec` (commit f5cb05b) computed them, written before the loader was changed
  (paths relative to example-robot-data's share directory);
"""

from __future__ import annotations

import dataclasses
import json
import pathlib

import pytest

from workbench.sim.robot import example_robot_data_share, load_robot_spec

DATA = pathlib.Path(__file__).parent / "data" / "robot_specs.json"
REFERENCE = json.loads(DATA.read_text())
SHARE = "<example-robot-data>/"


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
    assert names == set(ref), "a RobotSpec field without a reference (or one gone)"
    for name in sorted(names):
        kind, value = ref[name]
        got = getattr(spec, name)
        want = _decode(kind, value, share)
        assert got == want, name
        assert (type(got).__name__ if not isinstance(got, pathlib.Path) else "Path") == kind, name
    assert spec.source.endswith(f"{robot}.toml")
