"""How a report shows a number: column headers with their unit, and digits that mean something.

A metric's name carries its unit as a suffix (docs/results.md: ``_mm``, ``_us``, ``_s``, ``_m``);
`column` turns it into a header a reader understands ("CP error rms [mm]") that still names the
metric (the HTML title, the markdown footnote), and a formatter per unit: millimetres to 0.01 mm
or 3 significant digits (whichever shows more), microseconds and seconds to 3 significant
digits, counts as integers. A header written by hand ("boundary [m/s]") gets the formatter of
the unit between its brackets.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field

#: unit suffix of a metric name -> the unit shown in brackets
SUFFIX_UNITS = {"_mm": "mm", "_us": "us", "_s": "s", "_m": "m", "_bytes": "bytes", "_kg": "kg"}
#: words of a metric name written otherwise in a header
WORDS = {"cp": "CP", "zmp": "ZMP", "qp": "QP", "ik": "IK", "com": "COM", "mpc": "MPC",
         "err": "error", "n": "number of", "rtf": "real-time factor", "c": "C", "p99": "p99",
         "20ms": "(20 ms)", "vars": "variables", "ok": "ok"}
#: headers chosen by hand for metrics whose name alone reads badly
LABELS = {
    "n_vars_per_axis": "variables per axis",
    "n_vars": "variables",
    "zmp_rate_rms": "ZMP rate rms [m/s]",
    "max_zmp_diff_m": "max ZMP diff C vs Python [m]",
    "rtf": "real-time factor",
}
#: metrics that count things (shown as integers)
COUNT_PREFIXES = ("n_", "steps_", "test_", "vectors_")
COUNT_SUFFIXES = ("_count", "_mismatches", "_allocs_in_step", "_bytes")


def significant(v: float, digits: int = 3) -> str:
    """`v` to `digits` significant digits, in plain notation (1234.5 -> "1230", 0.012345 ->
    "0.0123")."""
    if v == 0 or not math.isfinite(v):
        return "0" if v == 0 else str(v)
    decimals = digits - 1 - math.floor(math.log10(abs(v)))
    if decimals >= 0:
        return f"{v:.{decimals}f}"
    return f"{round(v, decimals):.0f}"


def fmt_mm(v: float) -> str:
    """Millimetres: to 0.01 mm, or to 3 significant digits where that shows more."""
    if v == 0:
        return "0.00"
    decimals = max(2, 2 - math.floor(math.log10(abs(v))))
    return f"{v:.{decimals}f}"


def fmt_int(v: float) -> str:
    return str(int(round(v)))


def fmt_sig3(v: float) -> str:
    return significant(v, 3)


def fmt_default(v: float) -> str:
    return f"{v:.4g}"


#: unit -> formatter of a finite float
FORMATS: dict[str, Callable[[float], str]] = {
    "mm": fmt_mm, "us": fmt_sig3, "s": fmt_sig3, "m/s": fmt_sig3, "kg": fmt_sig3,
    "bytes": fmt_int, "count": fmt_int, "ms": fmt_sig3,
}


@dataclass(frozen=True)
class Column:
    """A table column: the header shown, the metric it shows (None for a plain column) and the
    unit that picks its formatter ("" for none)."""

    label: str
    key: str | None = None
    unit: str = ""
    fmt: Callable[[float], str] = field(default=fmt_default, compare=False)

    def __str__(self) -> str:
        return self.label


def _unit_of(name: str) -> tuple[str, str]:
    """(the name without its unit suffix, the unit) of a metric name."""
    for suffix, unit in SUFFIX_UNITS.items():
        if name.endswith(suffix):
            return name[: -len(suffix)], unit
    return name, ""


def is_count(name: str) -> bool:
    """Whether a metric counts things (an integer)."""
    return name.startswith(COUNT_PREFIXES) or name.endswith(COUNT_SUFFIXES)


def humanize(name: str) -> str:
    """"cp_err_rms_mm" -> "CP error rms [mm]": words spelled out, the unit in brackets."""
    if name in LABELS:
        return LABELS[name]
    stem, unit = _unit_of(name)
    words = [WORDS.get(w, w) for w in stem.split("_") if w]
    text = " ".join(words) if words else name
    return f"{text} [{unit}]" if unit else text


def column(name: str) -> Column:
    """The column of a metric: its header with the unit and its formatter."""
    _, unit = _unit_of(name)
    if name == "zmp_rate_rms":
        unit = "m/s"
    if is_count(name):
        return Column(humanize(name), name, "count", fmt_int)
    return Column(humanize(name), name, unit, FORMATS.get(unit, fmt_default))


def plain(header: str) -> Column:
    """A column with a header written by hand; the unit in its brackets, if any, picks the
    formatter ("boundary [m/s]")."""
    m = re.search(r"\[([^\]]+)\]\s*$", header)
    unit = m.group(1) if m else ""
    return Column(header, None, unit, FORMATS.get(unit, fmt_default))


def as_column(h) -> Column:
    """A header given as a `Column` or as a string."""
    return h if isinstance(h, Column) else plain(str(h))


def cell(v, col: Column) -> tuple[str, bool]:
    """The text of a value in a column and whether it is a number (right-aligned)."""
    if v is None:
        return "", False
    if isinstance(v, bool):
        return ("yes" if v else "no"), False
    if isinstance(v, int):
        return str(v), True
    if isinstance(v, float):
        if not math.isfinite(v):
            return str(v), True
        return col.fmt(v), True
    return str(v), False
