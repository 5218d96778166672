"""Dotted design keys: flattening nested TOML tables and "did you mean" hints.

Shared by the design (`config.design`) and the study file (`study.spec`), which accept the same
keys nested (``[base.mpc] schedule = ...``) or dotted (``"mpc.schedule" = ...``).
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable

#: Sections kept as free tables: the stage that owns them validates their keys.
FREE_SECTIONS = ("dart", "codegen")
#: Design keys whose value is itself a table (never flattened).
TABLE_KEYS = ("mpc.schedule", "mpc.solver_options", "mpc.nlp_options")


def is_free(key: str) -> bool:
    """Whether a dotted key belongs to a free section (``dart``, ``dart.zmp_gain``, ...)."""
    return key in FREE_SECTIONS or key.startswith(tuple(s + "." for s in FREE_SECTIONS))


def flatten(table: dict, prefix: str = "") -> dict:
    """Nested tables -> dotted keys; free sections and table-valued keys stay whole."""
    out = {}
    for k, v in table.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and key not in TABLE_KEYS and not is_free(key):
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out


def suggest(key: str, known: Iterable[str]) -> str:
    """``"; did you mean 'mpc.schedule'?"`` for the closest known key, or ``""``."""
    m = difflib.get_close_matches(key, sorted(known), n=1)
    return f"; did you mean {m[0]!r}?" if m else ""


def range_words(lo: float, hi: float, open_low: bool, unit: str = "",
                open_high: bool = False) -> str:
    """``"a positive number in (0, 5] [s]"``: a number's range in words (the design keys'
    `workbench.config.design.range_text`, the model keys' `workbench.config.robot_keys`)."""
    kind = "positive " if lo > 0 or (lo == 0 and open_low) else (
        "non-negative " if lo == 0 else "")
    return (f"a {kind}number in {'(' if open_low else '['}{lo:g}, {hi:g}"
            f"{')' if open_high else ']'}" + (f" [{unit}]" if unit else ""))
