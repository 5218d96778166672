"""Sweep expansion: grid (cartesian product), zip (parallel lists), seeded random samples.

An axis is a dotted design parameter with a list of values. `expand_sweep` turns one `[sweep]`
table of a study into a list of sweep points; each point maps a parameter to an `AxisValue`
(the value and a short label used in design names).
"""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from workbench.errors import SpecError

KINDS = ("grid", "zip", "random")


@dataclass(frozen=True)
class AxisValue:
    """One value of a sweep axis and the label that names it in a design name."""

    value: Any
    label: str


def value_label(value: Any) -> str:
    """Short human label of an axis value: numbers and strings as written, tables by name."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, (int, str)):
        return str(value)
    if isinstance(value, dict) and isinstance(value.get("name"), str):
        return value["name"]
    text = json.dumps(value, sort_keys=True, separators=(",", ":"))
    return text if len(text) <= 24 else text[:21] + "..."


def _axis_list(values: Any, source: str, key: str) -> list[AxisValue]:
    if not isinstance(values, list):
        raise SpecError(source, key, "a list of values (or a random distribution table)", values)
    if not values:
        raise SpecError(source, key, "a non-empty list of values", values)
    out = []
    for v in values:
        if isinstance(v, dict) and "label" in v:
            v = dict(v)
            label = v.pop("label")
            out.append(AxisValue(v, str(label)))
        else:
            out.append(AxisValue(v, value_label(v)))
    return out


def _sample_axis(spec: Any, n: int, rng: np.random.Generator, source: str, key: str):
    """Draw n values of one random axis: a list (uniform choice) or {low, high[, log, integer]}."""
    if isinstance(spec, list):
        choices = _axis_list(spec, source, key)
        return [choices[i] for i in rng.integers(0, len(choices), size=n)]
    if not isinstance(spec, dict):
        raise SpecError(source, key, "a list of choices or a table {low, high, log, integer}", spec)
    unknown = set(spec) - {"low", "high", "log", "integer"}
    if unknown:
        raise SpecError(source, f"{key}.{sorted(unknown)[0]}", "one of low, high, log, integer")
    low, high = spec.get("low"), spec.get("high")
    for name, v in (("low", low), ("high", high)):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise SpecError(source, f"{key}.{name}", "a number", v)
    if not low < high:
        raise SpecError(source, f"{key}.high", f"a number greater than low = {low}", high)
    log = spec.get("log", False)
    integer = spec.get("integer", False)
    for name, v in (("log", log), ("integer", integer)):
        if not isinstance(v, bool):
            raise SpecError(source, f"{key}.{name}", "true or false", v)
    if log and low <= 0:
        raise SpecError(source, f"{key}.low", "a positive number when log = true", low)
    if integer:
        if not (float(low).is_integer() and float(high).is_integer()):
            raise SpecError(source, key, "integer bounds when integer = true", spec)
        draws = rng.integers(int(low), int(high) + 1, size=n)
        return [AxisValue(int(v), str(int(v))) for v in draws]
    if log:
        draws = np.exp(rng.uniform(math.log(low), math.log(high), size=n))
    else:
        draws = rng.uniform(low, high, size=n)
    return [AxisValue(float(v), value_label(float(v))) for v in draws]


def expand_sweep(sweep: dict, source: str, key: str = "sweep") -> list[dict[str, AxisValue]]:
    """Expand one sweep table into its points (dict parameter -> AxisValue), in a stable order.

    grid: cartesian product of the axes, first axis slowest. zip: the i-th values of all axes
    together (equal lengths). random: `samples` points, each axis drawn independently with
    numpy's PCG64 seeded by `seed` (the same seed gives the same designs).
    """
    if not isinstance(sweep, dict):
        raise SpecError(source, key, "a table with kind and axes", sweep)
    unknown = set(sweep) - {"kind", "axes", "samples", "seed"}
    if unknown:
        raise SpecError(source, f"{key}.{sorted(unknown)[0]}", "one of kind, axes, samples, seed")
    kind = sweep.get("kind", "grid")
    if kind not in KINDS:
        raise SpecError(source, f"{key}.kind", "one of " + ", ".join(KINDS), kind)
    axes = sweep.get("axes")
    if not isinstance(axes, dict) or not axes:
        raise SpecError(source, f"{key}.axes", "a non-empty table of parameter = [values]", axes)
    if kind == "random":
        n = sweep.get("samples")
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise SpecError(source, f"{key}.samples", "an integer >= 1 for kind = 'random'", n)
        seed = sweep.get("seed", 0)
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise SpecError(source, f"{key}.seed", "an integer >= 0", seed)
        rng = np.random.default_rng(seed)
        columns = {
            p: _sample_axis(spec, n, rng, source, f"{key}.axes.{p}") for p, spec in axes.items()
        }
        return [{p: columns[p][i] for p in axes} for i in range(n)]
    for name in ("samples", "seed"):
        if name in sweep:
            raise SpecError(source, f"{key}.{name}", "only with kind = 'random'", sweep[name])
    lists = {p: _axis_list(v, source, f"{key}.axes.{p}") for p, v in axes.items()}
    if kind == "zip":
        lengths = {p: len(v) for p, v in lists.items()}
        if len(set(lengths.values())) > 1:
            raise SpecError(
                source, f"{key}.axes", "lists of equal length for kind = 'zip'", lengths
            )
        return [dict(zip(lists, vals)) for vals in zip(*lists.values())]
    return [dict(zip(lists, vals)) for vals in itertools.product(*lists.values())]
