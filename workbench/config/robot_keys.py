"""The keys of a robot model file (``models/*.toml``, annotated in ``models/README.md``).

`MODEL_KEYS` is the one table of them: each dotted key's type, default (`REQUIRED`: none), unit,
range or choices, meaning, and the `workbench.sim.robot.RobotSpec` field it fills. `model_values`
checks a parsed file against it (unknown keys with a "did you mean", types, ranges, the rules
between keys) and returns the typed values, defaults filled in; `workbench.sim.robot` then
resolves the files the values name (packages, URDF, SRDF, meshes) and builds the spec, and
`workbench list keys --model` prints the table. Every problem is a `SpecError(model file, key,
expected, got)`. What needs the URDF (frame, link and joint names, joint limits, the sole on
its link's geometry, the COM height the IK reaches) is checked where the URDF is loaded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import SpecError
from .keys import range_words, suggest

#: the default of a key the file must set
REQUIRED = object()
#: the value types of a model key (the words `workbench list keys --model` prints)
STRING, NUMBER, BOOLEAN = "string", "number", "boolean"
NAMES, VECTOR3, TABLE = "list of strings", "list of 3 numbers", "table"


@dataclass(frozen=True)
class ModelKey:
    """One key of a model file.

    ``range``: (low, high, open_low, open_high) of a number; ``choices``: the strings a string
    may be; ``nonempty``: a list that must not be empty; ``entries``: a table's value type
    (`NUMBER`, `STRING`, or None: a free table another stage checks); ``field``: the
    `RobotSpec` field the value fills (None: resolved into another field by `sim.robot`).
    """

    type: str
    default: object
    unit: str
    meaning: str
    field: str | None = None
    range: tuple | None = None
    choices: tuple = ()
    nonempty: bool = False
    entries: str | None = None

    @property
    def required(self) -> bool:
        return self.default is REQUIRED


K = ModelKey
#: dotted key -> its `ModelKey`, in the order of the sections of models/README.md
MODEL_KEYS: dict[str, ModelKey] = {
    "robot.name": K(STRING, REQUIRED, "", "free text, shown in metrics", "name"),
    "robot.urdf": K(STRING, REQUIRED, "", "the URDF: a path (relative to the model file) or "
                    "package://<package>/<path>"),
    "robot.srdf": K(STRING, None, "", "the SRDF (optional): the posture's group_state and the "
                    "self-collision pairs to ignore; a path or package:// URI"),
    "packages": K(TABLE, {}, "", "package name -> where its package:// URIs point: "
                  "'dist:<distribution>' (the share/<distribution> directory of an installed "
                  "Python distribution) or a directory (relative to the model file)",
                  entries=STRING),
    "posture.group_state": K(STRING, "", "", "the SRDF <group_state> the posture starts from "
                             "(soles flat and level in it); unset: every joint at 0",
                             "posture_name"),
    "posture.skip_absent": K(BOOLEAN, False, "", "drop the group_state's joints the URDF lacks "
                             "(else each is an error)"),
    "posture.base_rpy": K(VECTOR3, (0.0, 0.0, 0.0), "rad", "the free flyer's roll, pitch, yaw "
                          "in the posture (a base frame turned or tilted)", "base_rpy"),
    "posture.joints": K(TABLE, {}, "rad", "joint name -> position: overrides of the "
                        "group_state, or the whole posture; each within the URDF's limits",
                        entries=NUMBER),
    "feet.left_sole_frame": K(STRING, REQUIRED, "", "URDF frame of the left sole (the IK puts "
                              "it on the footprints)", "left_sole"),
    "feet.right_sole_frame": K(STRING, REQUIRED, "", "URDF frame of the right sole",
                               "right_sole"),
    "feet.left_body": K(STRING, REQUIRED, "", "link carrying the left sole (its box collision "
                        "shape, or the declared rectangle)", "left_foot_body"),
    "feet.right_body": K(STRING, REQUIRED, "", "link carrying the right sole",
                         "right_foot_body"),
    "feet.sole": K(STRING, "urdf", "", "urdf: the sole is the foot link's box collision shape; "
                   "rectangle: a box of length x width declared here, at the sole frame + "
                   "sole_offset, on the link's geometry", "sole_shape",
                   choices=("urdf", "rectangle")),
    "feet.sole_offset": K(VECTOR3, (0.0, 0.0, 0.0), "m", "sole centre in the left sole frame "
                          "(the right foot's mirrored in y)", "sole_offset"),
    "feet.sole_rpy": K(VECTOR3, (0.0, 0.0, 0.0), "rad", "roll, pitch, yaw of the sole frame in "
                       "feet.*_sole_frame, both feet: for foot frames that are not z up, x "
                       "forward (ISB frames: y up, [pi/2, 0, 0]); nonzero: the IK's sole frame "
                       "is a frame added so turned", "sole_rpy"),
    "feet.length": K(NUMBER, REQUIRED, "m", "sole rectangle along foot x", "foot_length",
                     range=(0.0, 1.0, True, False)),
    "feet.width": K(NUMBER, REQUIRED, "m", "sole rectangle along foot y", "foot_width",
                    range=(0.0, 1.0, True, False)),
    "feet.zmp_margin": K(NUMBER, 0.0, "m", "the MPC's ZMP rectangle is the sole shrunk by this "
                         "on each side (less than half the sole's width)", "zmp_margin",
                         range=(0.0, 0.5, False, False)),
    "walk.com_height": K(NUMBER, REQUIRED, "m", "COM height the robot walks at (the LIPM's z)",
                         "com_height", range=(0.0, 3.0, True, False)),
    "walk.lateral": K(NUMBER, REQUIRED, "m", "distance between the feet centres", "lateral",
                      range=(0.0, 1.5, True, False)),
    "walk.swing_clearance": K(NUMBER, 0.05, "m", "swing-foot apex above the ground",
                              "swing_clearance", range=(0.0, 0.5, True, True)),
    "walk.max_stride": K(NUMBER, None, "m", "longest stride accepted (optional)", "max_stride",
                         range=(0.0, 1.5, True, False)),
    "walk.touchdown_freeze": K(NUMBER, 0.0, "s", "an adapting MPC no longer moves a swing "
                               "foot's footprint or touchdown this close to it (raises the "
                               "design's mpc.t_touchdown_min)", "touchdown_freeze",
                               range=(0.0, 2.0, False, True)),
    "ik.torso_frame": K(STRING, REQUIRED, "", "frame the IK keeps upright; pushes are applied "
                        "to it", "torso_frame"),
    "ik.torso_upright": K(STRING, "level", "", "level: the torso frame's axes level; posture: "
                          "the attitude it has in the posture", "torso_upright",
                          choices=("level", "posture")),
    "ik.joints": K(NAMES, REQUIRED, "", "joints the IK moves (plus the free flyer)",
                   "ik_joints", nonempty=True),
    "actuation.type": K(STRING, "servo", "", "servo: DART velocity servo on the IK joints (the "
                        "only one)", choices=("servo",)),
    "actuation.servo_gain": K(NUMBER, 200.0, "1/s", "command = dq_ref + servo_gain (q_ref - q)",
                              "servo_gain", range=(0.0, 1e4, True, False)),
    "actuation.ankle_joints": K(NAMES, (), "", "joints made compliant by the scenario option "
                                "ankle_stiffness", "ankle_joints"),
    "actuation.hold_stiffness": K(NUMBER, 0.0, "N m/rad", "joints outside ik.joints are springs "
                                  "at the posture (0: servo)", "hold_stiffness",
                                  range=(0.0, 1e6, False, False)),
    "actuation.hold_damping": K(NUMBER, 50.0, "N m s/rad", "damping of those springs",
                                "hold_damping", range=(0.0, 1e5, False, False)),
    "contact.friction": K(NUMBER, 1.0, "", "Coulomb friction of soles and ground", "friction",
                          range=(0.0, 10.0, True, False)),
    "contact.self_collision": K(BOOLEAN, False, "", "self collision, with the SRDF's disabled "
                                "pairs filtered (slow)", "self_collision"),
    "contact.detector": K(STRING, "fcl", "", "DART collision detector", "detector",
                          choices=("fcl", "dart", "ode", "bullet")),
    "controller": K(TABLE, {}, "", "this robot's defaults of the full-body options (the dart.* "
                    "keys, checked by workbench.sim.fullbody.OPTIONS)"),
}
del K
#: the keys whose value is a table (not a section of keys)
TABLES = tuple(k for k, v in MODEL_KEYS.items() if v.type == TABLE)
SECTIONS = tuple(dict.fromkeys(k.split(".")[0] for k in MODEL_KEYS))


def range_text(key: str) -> str:
    """``"a positive number in (0, 1] [m]"``: what a number key accepts."""
    k = MODEL_KEYS[key]
    lo, hi, open_lo, open_hi = k.range
    return range_words(lo, hi, open_lo, k.unit, open_hi)


def expected_text(key: str) -> str:
    """What a key accepts, in words (the ``expected`` of its SpecError and of `list keys`)."""
    k = MODEL_KEYS[key]
    unit = f" [{k.unit}]" if k.unit else ""
    if k.range:
        return range_text(key)
    if len(k.choices) == 1:
        return repr(k.choices[0])
    if k.choices:
        return "one of " + ", ".join(repr(c) for c in k.choices)
    if k.type == NAMES:
        return "a non-empty list of strings" if k.nonempty else "a list of strings"
    if k.type == VECTOR3:
        return f"a list of three numbers{unit}"
    if k.type == TABLE:
        return f"a table of {'numbers' if k.entries == NUMBER else 'strings'}{unit}" \
            if k.entries else "a table"
    return {STRING: "a non-empty string", BOOLEAN: "true or false"}.get(k.type, k.type)


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _typed(source: str, key: str, v):
    """The value of `key` checked against its type, range and choices; floats for numbers,
    tuples for lists."""
    k = MODEL_KEYS[key]
    bad = SpecError(source, key, expected_text(key), v)
    if k.type == NUMBER:
        if not _number(v):
            raise bad
        lo, hi, open_lo, open_hi = k.range
        if v < lo or v > hi or (open_lo and v == lo) or (open_hi and v == hi):
            raise bad
        return float(v)
    if k.type == STRING:
        if not isinstance(v, str) or not v or (k.choices and v not in k.choices):
            raise bad
        return v
    if k.type == BOOLEAN:
        if not isinstance(v, bool):
            raise bad
        return v
    if k.type == NAMES:
        if not isinstance(v, list) or not all(isinstance(x, str) and x for x in v) \
                or (k.nonempty and not v):
            raise bad
        return tuple(v)
    if k.type == VECTOR3:
        if not isinstance(v, list) or len(v) != 3 or not all(_number(x) for x in v):
            raise bad
        return tuple(float(x) for x in v)
    return _table(source, key, v)


def _table(source: str, key: str, v) -> dict:
    k = MODEL_KEYS[key]
    if not isinstance(v, dict):
        raise SpecError(source, key, expected_text(key), v)
    out = dict(v)
    for name, x in v.items():
        if k.entries == NUMBER and not _number(x):
            raise SpecError(source, f"{key}.{name}", "a finite number"
                            + (f" [{k.unit}]" if k.unit else ""), x)
        if k.entries == NUMBER:
            out[name] = float(x)
        elif k.entries == STRING and not isinstance(x, str):
            raise SpecError(source, f"{key}.{name}", "a string", x)
    return out


def flatten_model(raw: dict, source: str) -> dict:
    """The file's sections -> dotted keys (the `TABLES` kept whole); an unknown key or a
    section that is not a table is a SpecError with the closest known key."""
    out = {}
    for sec, body in raw.items():
        if sec in TABLES:
            out[sec] = body
            continue
        if sec not in SECTIONS or not isinstance(body, dict):
            raise SpecError(source, sec, "a section of a model file (" + ", ".join(SECTIONS)
                            + ")" + suggest(sec, SECTIONS), body if sec in SECTIONS else None)
        for k, v in body.items():
            key = f"{sec}.{k}"
            if key not in MODEL_KEYS:
                raise SpecError(source, key, "a key of a model file (workbench list keys "
                                "--model)" + suggest(key, MODEL_KEYS))
            out[key] = v
    return out


def model_values(raw: dict, source: str) -> dict:
    """The typed values of a parsed model file: every `MODEL_KEYS` key, defaults filled in.

    Raises:
        SpecError: an unknown key, a required key missing, a value of the wrong type or out of
            its range, or two keys that do not fit together (the file and the key named).
    """
    given = flatten_model(raw, source)
    values = {}
    for key, k in MODEL_KEYS.items():
        if key in given:
            values[key] = _typed(source, key, given[key])
        elif k.required:
            raise SpecError(source, key, f"{expected_text(key)} (required: {k.meaning})")
        else:
            values[key] = dict(k.default) if isinstance(k.default, dict) else k.default
    _check_together(values, source)
    return values


def _check_together(values: dict, source: str) -> None:
    """The rules between keys."""
    margin = values["feet.zmp_margin"]
    if 2 * margin >= min(values["feet.length"], values["feet.width"]):
        raise SpecError(source, "feet.zmp_margin", "less than half the foot width "
                        f"({min(values['feet.length'], values['feet.width']):g} m) [m]", margin)
    if values["posture.group_state"] and not values["robot.srdf"]:
        raise SpecError(source, "posture.group_state", "robot.srdf to be set to read a "
                        "group_state", values["posture.group_state"])


def key_rows() -> list[dict]:
    """The table as rows for `workbench list keys --model`: key, type, default, unit, range
    (what it accepts), meaning."""
    return [dict(key=key, type=k.type, default="required" if k.required else k.default,
                 unit=k.unit, accepts=expected_text(key), description=k.meaning)
            for key, k in MODEL_KEYS.items()]


__all__ = ["MODEL_KEYS", "REQUIRED", "ModelKey", "expected_text", "flatten_model", "key_rows",
           "model_values"]
