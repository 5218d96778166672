"""Structured families of schedule tables for sweeps and the schedule search.

An item `{family = "...", ...}` in the values of the `mpc.schedule` axis expands into inline
schedule tables (`{name, rows = [{control_period, control_samples, prediction_dt, q, r}]}`), all
on one prediction grid `dt` [s]. Any parameter given as a list expands as a grid.

| family | blocks (control periods of the n_vars control samples) |
|---|---|
| `uniform` | n_vars periods as equal as the grid allows (they differ by at most one dt), |
|  | covering `horizon` |
| `geometric` | periods growing by a constant ratio from `first_period`, covering `horizon` |
|  | (or with a given `ratio`) |
| `first_block` | `first_count` blocks of `first_period`, the rest equal, covering `horizon` |
| `blocks` | every non-decreasing choice of n_vars periods from `periods` (default dt x 1, 2, |
|  | 4, ..., 32) covering `horizon` exactly: the search space of the schedule search (Table 1 |
|  | is one of them) |

Periods are integer multiples of `dt`; the horizon is met exactly on that grid. A request a
family cannot meet as written is refused with the key and the reason, never replaced by another
table under the requested name: a `horizon` or `first_period` that is not a multiple of `dt`
(0.895 s on a 10 ms grid), a geometric `first_period` whose n_vars blocks do not fit the horizon
or whose growth cannot reach it (ratio at most 10). Sizes are bounded by the schedule's `LIMITS`
(`workbench.config.schedule`), and a `blocks` family by `MAX_TABLES` tables.
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np

from workbench.config.schedule import LIMITS
from workbench.errors import SpecError
from workbench.study.sweep import AxisValue

FAMILY_PARAMS = {
    "uniform": {"n_vars", "horizon", "dt", "q", "r"},
    "geometric": {"n_vars", "horizon", "first_period", "ratio", "dt", "q", "r"},
    "first_block": {"n_vars", "horizon", "first_period", "first_count", "dt", "q", "r"},
    "blocks": {"n_vars", "horizon", "periods", "dt", "q", "r"},
}
DEFAULTS = {"dt": 0.01, "q": 1.0, "r": 0.1}
#: the most tables one family item may expand into (a larger search is refused at once)
MAX_TABLES = 5000
#: the largest growth ratio the geometric family solves for
MAX_RATIO = 10.0


def _on_grid(p: dict, name: str, dt: float, source: str, key: str) -> None:
    """Refuse a time parameter that is not a multiple of dt (it would be rounded)."""
    v = p[name]
    n = round(v / dt)
    if abs(v / dt - n) > 1e-6 or n < 1:
        raise SpecError(source, f"{key}.{name}", f"a multiple of dt = {dt:g} s (it would "
                        f"become {round(max(n, 1) * dt, 9):g} s)", v)


def _check_sizes(p: dict, source: str, key: str) -> None:
    """The schedule's LIMITS on the family's parameters, before anything is expanded."""
    for name, lim in (("horizon", LIMITS["horizon_s"]), ("dt", LIMITS["period_s"]),
                      ("first_period", LIMITS["period_s"]),
                      ("n_vars", LIMITS["control_samples"])):
        if name in p and p[name] > lim:
            raise SpecError(source, f"{key}.{name}", f"at most {lim:g} (the schedule limit)",
                            p[name])
    if "horizon" in p and p["horizon"] / p["dt"] > LIMITS["prediction_samples"] + 1e-6:
        raise SpecError(source, f"{key}.horizon", f"at most {LIMITS['prediction_samples']} "
                        f"prediction samples of dt = {p['dt']:g} s (the limit)", p["horizon"])


def _ticks(seconds: float, dt: float) -> int:
    return int(round(seconds / dt))


def _fix_sum(ticks: list[int], total: int) -> list[int]:
    """Adjust non-decreasing positive tick counts so they sum to `total`, from the last block."""
    ticks = list(ticks)
    while sum(ticks) != total:
        if sum(ticks) < total:
            ticks[-1] += 1
            continue
        for i in range(len(ticks) - 1, -1, -1):
            floor = ticks[i - 1] if i > 0 else 1
            if ticks[i] > floor or (i == 0 and ticks[0] > 1):
                ticks[i] -= 1
                break
        else:
            raise ValueError("horizon too short for the number of blocks")
    return ticks


def _blocks(family: str, p: dict, total: int, dt: float) -> list[int]:
    n = p["n_vars"]
    if family == "uniform":
        base, extra = divmod(total, n)
        return [base] * (n - extra) + [base + 1] * extra
    t0 = _ticks(p["first_period"], dt)
    if family == "first_block":
        c = p["first_count"]
        rest = total - c * t0
        base, extra = divmod(rest, n - c)
        return [t0] * c + [base] * (n - c - extra) + [base + 1] * extra
    if "ratio" in p:
        ratio = p["ratio"]
    else:
        if n * t0 > total:
            raise ValueError(f"{n} blocks of at least first_period = {p['first_period']:g} s "
                             f"exceed the horizon {p['horizon']:g} s")
        lo, hi = 1.0, MAX_RATIO
        for _ in range(100):
            ratio = 0.5 * (lo + hi)
            if sum(t0 * ratio**i for i in range(n)) > total:
                hi = ratio
            else:
                lo = ratio
    ticks = [max(1, round(t0 * ratio**i)) for i in range(n)]
    for i in range(1, n):
        ticks[i] = max(ticks[i], ticks[i - 1])
    if "ratio" in p:
        return ticks
    if sum(ticks) < total and ratio > MAX_RATIO - 1e-6:
        raise ValueError(f"growth from first_period = {p['first_period']:g} s with a ratio of at "
                         f"most {MAX_RATIO:g} cannot reach the horizon {p['horizon']:g} s")
    fixed = _fix_sum(ticks, total)
    if fixed[0] != t0:
        raise ValueError(f"the first block would become {fixed[0] * dt:g} s, not first_period")
    return fixed


def _label(family: str, p: dict, dt: float) -> str:
    n = p["n_vars"]

    def ms(seconds: float) -> str:
        return f"{seconds * 1000:.0f}ms"

    if family == "uniform":
        return f"uniform_n{n}_H{p['horizon']:g}"
    if family == "first_block":
        return f"first{p['first_count']}x{ms(p['first_period'])}_n{n}_H{p['horizon']:g}"
    tail = f"rho{p['ratio']:g}" if "ratio" in p else f"H{p['horizon']:g}"
    return f"geometric_{ms(p['first_period'])}_n{n}_{tail}"


def schedule_table(family: str, params: dict, source: str, key: str) -> dict:
    """One inline schedule table of a family for one set of scalar parameters."""
    p = {**DEFAULTS, **params}
    dt = p["dt"]
    required = {"n_vars"} | ({"first_period"} if family != "uniform" else set())
    required |= {"first_count"} if family == "first_block" else set()
    if not (family == "geometric" and "ratio" in p):
        required.add("horizon")
    for name in sorted(required):
        if name not in p:
            raise SpecError(source, f"{key}.{name}", f"a value for family '{family}'")
    for name, v in p.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                or v <= 0:
            raise SpecError(source, f"{key}.{name}", "a finite positive number", v)
    for name in ("n_vars", "first_count"):
        if name in p and not isinstance(p[name], int):
            raise SpecError(source, f"{key}.{name}", "a positive integer", p[name])
    _check_sizes(p, source, key)
    for name in ("horizon", "first_period"):
        if name in p:
            _on_grid(p, name, dt, source, key)
    if family == "first_block" and p["first_count"] >= p["n_vars"]:
        raise SpecError(source, f"{key}.first_count", f"fewer than n_vars = {p['n_vars']}")
    total = _ticks(p["horizon"], dt) if "horizon" in p else 0
    if "horizon" in p and total < p["n_vars"]:
        raise SpecError(source, f"{key}.horizon", f"at least n_vars x dt = {p['n_vars'] * dt} s")
    try:
        ticks = _blocks(family, p, total, dt)
    except ValueError as err:
        raise SpecError(source, key, f"a table family '{family}' can produce as requested",
                        str(err)) from None
    if min(ticks) < 1:
        raise SpecError(source, f"{key}.horizon", "a horizon long enough for the blocks", ticks)
    rows: list[dict[str, Any]] = []
    for t, group in itertools.groupby(ticks):
        rows.append(
            {
                "control_period": round(t * dt, 9),
                "control_samples": len(list(group)),
                "prediction_dt": dt,
                "q": float(p["q"]),
                "r": float(p["r"]),
            }
        )
    return {"name": _label(family, p, dt), "rows": rows}


def _compositions(n: int, total: int, sizes: list[int]) -> list[list[int]]:
    """Counts c_i >= 0 of each block size with sum c_i = n and sum c_i size_i = total."""
    out = []

    def rec(i: int, left_n: int, left_t: int, acc: list[int]) -> None:
        if i == len(sizes) - 1:
            if left_n * sizes[i] == left_t:
                out.append(acc + [left_n])
            return
        for k in range(left_n + 1):
            if k * sizes[i] > left_t:
                break
            rec(i + 1, left_n - k, left_t - k * sizes[i], acc + [k])

    rec(0, n, total, [])
    return out


def _count_compositions(n: int, total: int, sizes: list[int]) -> float:
    """How many `_compositions` there are (dynamic programming over (blocks, ticks), without
    listing them; capped at 1e18)."""
    ways = np.zeros((n + 1, total + 1))
    ways[0, 0] = 1.0
    for size in sizes:
        if size > total:
            continue
        for k in range(1, n + 1):  # ascending: ways[k - 1] already counts this size
            ways[k, size:] = np.minimum(ways[k, size:] + ways[k - 1, :-size], 1e18)
    return float(ways[n, total])


def block_tables(spec: dict, source: str, key: str) -> list[AxisValue]:
    """Every schedule of n_vars non-decreasing control periods from `periods` summing to horizon."""
    p = {**DEFAULTS, **spec}
    dt = p["dt"]
    for name in ("n_vars", "horizon", "dt", "q", "r"):
        v = p.get(name)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                or v <= 0 or (name == "n_vars" and not isinstance(v, int)):
            raise SpecError(source, f"{key}.{name}", "a finite positive number (integer for "
                            "n_vars)", v)
    _check_sizes(p, source, key)
    _on_grid(p, "horizon", dt, source, key)
    periods = p.get("periods", [dt * 2**i for i in range(6)])
    if not isinstance(periods, list) or not periods or not all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
            and 0 < x <= LIMITS["period_s"] for x in periods):
        raise SpecError(source, f"{key}.periods", "a non-empty list of periods in (0, "
                        f"{LIMITS['period_s']:g}] [s]", periods)
    sizes = sorted({_ticks(x, dt) for x in periods})
    if any(abs(s * dt - x) > 1e-9 for s, x in zip(sizes, sorted(periods))) or min(sizes) < 1:
        raise SpecError(source, f"{key}.periods", f"multiples of dt = {dt} s", periods)
    n_found = _count_compositions(p["n_vars"], _ticks(p["horizon"], dt), sizes)
    if n_found > MAX_TABLES:
        raise SpecError(source, key, f"at most {MAX_TABLES} tables (the limit of one family "
                        "item)", f"{n_found:.0f} tables")
    found = _compositions(p["n_vars"], _ticks(p["horizon"], dt), sizes)
    if not found:
        raise SpecError(source, key, f"periods that can cover horizon = {p['horizon']} s with "
                        f"n_vars = {p['n_vars']} blocks", periods)
    out = []
    for counts in found:
        rows = [{"control_period": round(s * dt, 9), "control_samples": c, "prediction_dt": dt,
                 "q": float(p["q"]), "r": float(p["r"])} for s, c in zip(sizes, counts) if c]
        label = "blocks_" + "-".join(f"{r['control_period'] * 1e3:g}x{r['control_samples']}"
                                     for r in rows)
        out.append(AxisValue({"name": label, "rows": rows}, label))
    return out


def expand_family(spec: dict, source: str, key: str) -> list[AxisValue]:
    """Expand `{family = ..., param = value | [values]}` into distinct schedule tables."""
    family = spec.get("family")
    if family not in FAMILY_PARAMS:
        raise SpecError(source, f"{key}.family", "one of " + ", ".join(FAMILY_PARAMS), family)
    params = {k: v for k, v in spec.items() if k != "family"}
    unknown = set(params) - FAMILY_PARAMS[family]
    if unknown:
        allowed = ", ".join(sorted(FAMILY_PARAMS[family]))
        raise SpecError(source, f"{key}.{sorted(unknown)[0]}", f"one of {allowed}")
    if family == "blocks":  # n_vars and horizon may be lists; periods is one list
        out = []
        for n in params.get("n_vars") if isinstance(params.get("n_vars"), list) else [
                params.get("n_vars")]:
            hs = params.get("horizon")
            for h in hs if isinstance(hs, list) else [hs]:
                out.extend(block_tables({**params, "n_vars": n, "horizon": h}, source, key))
        return out
    names = list(params)
    grids = [v if isinstance(v, list) else [v] for v in params.values()]
    for name, values in zip(names, grids):
        if not values:
            raise SpecError(source, f"{key}.{name}", "a non-empty list", values)
    out, seen = [], set()
    for combo in itertools.product(*grids):
        table = schedule_table(family, dict(zip(names, combo)), source, key)
        ident = repr(table["rows"])
        if ident not in seen:
            seen.add(ident)
            out.append(AxisValue(table, table["name"]))
    return out
