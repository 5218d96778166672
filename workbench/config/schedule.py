"""Horizon schedule tables: prediction sampling, control blocking and weights along the horizon.

A schedule is a table of rows. Each row holds ``control_samples`` control samples of length
``control_period``; each control sample is split into ``control_period / prediction_dt``
prediction samples. ``q`` weights the CP error at the end of each prediction sample (eq. 15) and
``r`` the ZMP change at the start of each control sample (under control blocking the ZMP is
constant inside a control sample, so r_i weights Delta p at its start). In a row, q is a scalar,
a list with one value per prediction sample, or a list with one value per control sample; r is
a scalar or a list with one value per control sample.

Examples (the named tables shipped in ``workbench/config/tables``):

* ``uniform_40ms_x40``: design A, 40 ms x 40 (40 variables per axis);
* ``uniform_80ms_x20``: design B, 80 ms x 20;
* ``table1``: design C, Table 1 control blocking on a 10 ms prediction grid (9 per axis);
* ``table2_3``: design D, Tables 2 and 3 (5 ms x 2 then 10 ms x 88, 8 per axis).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import tomlio
from ..errors import SpecError
from ..model.polygons import HULL_ROWS
from .keys import suggest

TABLE_DIR = Path(__file__).parent / "tables"
ROW_KEYS = ("control_period", "control_samples", "prediction_dt", "q", "r")
#: the limits of a schedule, refused at once (a control period of 40 meant as 40 ms is refused
#: by the first): a control period and a prediction sampling time at most 1 s, a horizon at
#: most 10 s, at most 500 control samples (variables per axis) and 2000 prediction samples
LIMITS = {"period_s": 1.0, "horizon_s": 10.0, "control_samples": 500, "prediction_samples": 2000}
#: the largest weight q or r (larger ones are unit mistakes and ruin the QP's conditioning)
MAX_WEIGHT = 1e9


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


@dataclass(frozen=True)
class Row:
    """One row of a schedule table (all times in seconds)."""

    control_period: float
    control_samples: int
    prediction_dt: float
    q: tuple  # one value per prediction sample of the row
    r: tuple  # one value per control sample of the row

    @property
    def pred_per_control(self) -> int:
        return int(round(self.control_period / self.prediction_dt))

    @property
    def n_pred(self) -> int:
        return self.control_samples * self.pred_per_control

    @property
    def duration(self) -> float:
        return self.control_samples * self.control_period


class Schedule:
    """A validated horizon schedule (see the module docstring).

    Derived arrays: ``control_periods`` (M,), ``prediction_dts`` (Np,), ``control_of_pred`` (Np,)
    the control sample of each prediction sample, ``q`` (Np,), ``r`` (M,).
    """

    def __init__(self, rows, name: str = "custom", source: str = "<schedule>",
                 description: str = ""):
        self.name, self.source, self.description = name, source, description
        self.rows = tuple(_parse_row(r, i, source) for i, r in enumerate(rows))
        if not self.rows:
            raise SpecError(source, "rows", "at least one row")
        _check_limits(self.rows, source)
        self.control_periods = np.concatenate(
            [np.full(r.control_samples, r.control_period) for r in self.rows])
        self.prediction_dts = np.concatenate(
            [np.full(r.n_pred, r.prediction_dt) for r in self.rows])
        self.control_of_pred = np.repeat(
            np.arange(self.n_vars_per_axis),
            np.concatenate([np.full(r.control_samples, r.pred_per_control) for r in self.rows]))
        self.q = np.concatenate([np.asarray(r.q, float) for r in self.rows])
        self.r = np.concatenate([np.asarray(r.r, float) for r in self.rows])

    # --- derived figures ------------------------------------------------------------------
    @property
    def n_vars_per_axis(self) -> int:
        return int(sum(r.control_samples for r in self.rows))

    @property
    def n_vars(self) -> int:
        return 2 * self.n_vars_per_axis

    @property
    def n_pred(self) -> int:
        return int(sum(r.n_pred for r in self.rows))

    @property
    def horizon(self) -> float:
        return round(float(sum(r.duration for r in self.rows)), 9)

    @property
    def first_period(self) -> float:
        return self.rows[0].control_period

    def control_starts(self) -> np.ndarray:
        """Start time of each control sample relative to the solve time (M,) [s]."""
        return np.concatenate([[0.0], np.cumsum(self.control_periods)[:-1]])

    def prediction_times(self) -> np.ndarray:
        """End time of each prediction sample relative to the solve time (Np,) [s]."""
        return np.cumsum(self.prediction_dts)

    def n_constraints(self, ds_polygon: str = "box", terminal: str = "none") -> int:
        """Constraint rows of the QP: ZMP rows per control sample plus terminal equalities."""
        per = 2 if ds_polygon == "box" else HULL_ROWS
        return per * self.n_vars_per_axis + (2 if terminal == "hard" else 0)

    def with_weights(self, q: float | None = None, r: float | None = None,
                     q_terminal: float | None = None) -> Schedule:
        """A copy with q and/or r replaced by scalars, and/or the last q set to q_terminal."""
        rows = []
        for i, row in enumerate(self.rows):
            qq = list(row.q) if q is None else [float(q)] * row.n_pred
            if q_terminal is not None and i == len(self.rows) - 1:
                qq[-1] = float(q_terminal)
            rows.append({"control_period": row.control_period,
                         "control_samples": row.control_samples,
                         "prediction_dt": row.prediction_dt, "q": qq,
                         "r": list(row.r) if r is None else float(r)})
        return Schedule(rows, self.name, self.source, self.description)

    def to_dict(self) -> dict:
        """Plain data that reproduces this schedule (q and r compressed where constant)."""
        def compress(v):
            return float(v[0]) if len(set(v)) == 1 else [float(x) for x in v]
        return {"name": self.name, "rows": [
            {"control_period": r.control_period, "control_samples": r.control_samples,
             "prediction_dt": r.prediction_dt, "q": compress(r.q), "r": compress(r.r)}
            for r in self.rows]}

    def describe(self) -> dict:
        """Derived figures of the table."""
        return {"name": self.name, "horizon_s": self.horizon,
                "n_vars_per_axis": self.n_vars_per_axis, "n_vars": self.n_vars,
                "n_pred": self.n_pred, "n_constraints": self.n_constraints(),
                "first_period_s": self.first_period}

    def table_rows(self) -> list[dict]:
        """One display row per schedule row: periods in ms, q and r summarised."""
        out = []
        for r in self.rows:
            def fmt(v):
                vals = sorted(set(float(x) for x in v), key=list(v).index)
                return "/".join(f"{x:g}" for x in vals)
            out.append({"control_period_ms": round(r.control_period * 1e3, 6),
                        "control_samples": r.control_samples,
                        "prediction_dt_ms": round(r.prediction_dt * 1e3, 6),
                        "pred_samples": r.n_pred, "q": fmt(r.q), "r": fmt(r.r)})
        return out

    def __repr__(self) -> str:
        return (f"Schedule({self.name!r}, horizon={self.horizon:.3f} s, "
                f"vars/axis={self.n_vars_per_axis}, pred samples={self.n_pred})")


def _parse_row(row, i: int, source: str) -> Row:
    key = f"rows[{i}]"
    if isinstance(row, Row):
        return row
    if not isinstance(row, dict):
        raise SpecError(source, key, "a table with keys " + ", ".join(ROW_KEYS), row)
    unknown = set(row) - set(ROW_KEYS)
    if unknown:
        raise SpecError(source, f"{key}.{sorted(unknown)[0]}",
                        "one of the row keys " + ", ".join(ROW_KEYS))
    for k in ("control_period", "control_samples", "prediction_dt"):
        if k not in row:
            raise SpecError(source, f"{key}.{k}", "a value (missing)")
    tc, n, dt = row["control_period"], row["control_samples"], row["prediction_dt"]
    lim = LIMITS["period_s"]
    if not _is_number(tc) or not 0 < tc <= lim:
        raise SpecError(source, f"{key}.control_period",
                        f"a positive duration in (0, {lim:g}] [s]", tc)
    if not _is_number(dt) or not 0 < dt <= lim:
        raise SpecError(source, f"{key}.prediction_dt",
                        f"a positive duration in (0, {lim:g}] [s]", dt)
    if not isinstance(n, int) or isinstance(n, bool) or not 1 <= n <= LIMITS["control_samples"]:
        raise SpecError(source, f"{key}.control_samples", "a positive integer in [1, "
                        f"{LIMITS['control_samples']}] (the limit of control samples)", n)
    ratio = tc / dt
    if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
        raise SpecError(source, f"{key}.control_period",
                        f"a multiple of prediction_dt = {dt} s", tc)
    m = int(round(ratio))
    n_pred = n * m
    if n_pred > LIMITS["prediction_samples"]:
        raise SpecError(source, f"{key}.control_samples", "at most "
                        f"{LIMITS['prediction_samples']} prediction samples (the limit)", n_pred)
    q = row.get("q", 1.0)
    if _is_number(q):
        q = [float(q)] * n_pred
    elif isinstance(q, list) and all(_is_number(v) for v in q):
        if len(q) == n_pred:
            q = [float(v) for v in q]
        elif len(q) == n:
            q = [float(v) for v in q for _ in range(m)]
        else:
            raise SpecError(source, f"{key}.q", f"a number or a list of {n_pred} (one per "
                            f"prediction sample) or {n} (one per control sample) numbers",
                            f"a list of {len(q)}")
    else:
        raise SpecError(source, f"{key}.q", "a number or a list of numbers", q)
    r = row.get("r", 0.1)
    if _is_number(r):
        r = [float(r)] * n
    elif isinstance(r, list) and all(_is_number(v) for v in r):
        if len(r) != n:
            raise SpecError(source, f"{key}.r", f"a number or a list of {n} numbers (one per "
                            "control sample)", f"a list of {len(r)}")
        r = [float(v) for v in r]
    else:
        raise SpecError(source, f"{key}.r", "a number or a list of numbers", r)
    if any(v < 0 or v > MAX_WEIGHT for v in q):
        raise SpecError(source, f"{key}.q", f"non-negative weights at most {MAX_WEIGHT:g}", q)
    if any(v <= 0 or v > MAX_WEIGHT for v in r):
        raise SpecError(source, f"{key}.r", "positive weights (r > 0 keeps the QP convex) at "
                        f"most {MAX_WEIGHT:g}", r)
    return Row(float(tc), n, float(dt), tuple(q), tuple(r))


def _check_limits(rows: tuple, source: str) -> None:
    """Refuse a schedule beyond `LIMITS` in all (its rows are each within them)."""
    n_ctrl = sum(r.control_samples for r in rows)
    n_pred = sum(r.n_pred for r in rows)
    horizon = sum(r.duration for r in rows)
    for what, v, lim in (("control samples", n_ctrl, LIMITS["control_samples"]),
                         ("prediction samples", n_pred, LIMITS["prediction_samples"])):
        if v > lim:
            raise SpecError(source, "rows", f"at most {lim} {what} in all (the limit)", v)
    if horizon > LIMITS["horizon_s"] + 1e-9:
        raise SpecError(source, "rows", f"a horizon of at most {LIMITS['horizon_s']:g} s (the "
                        "limit)", round(horizon, 9))


# --- constructors of schedule families ------------------------------------------------------
def uniform(dt: float, n: int, q: float = 1.0, r: float = 0.1, name: str | None = None):
    """Uniform sampling, no blocking: n control samples of dt [s] (designs A and B)."""
    return Schedule([{"control_period": dt, "control_samples": n, "prediction_dt": dt,
                      "q": q, "r": r}], name or f"uniform_{dt * 1e3:g}ms_x{n}")


def blocked(periods, counts, dt: float, q: float = 1.0, r: float = 0.1,
            name: str | None = None):
    """Control blocking: counts[i] control samples of periods[i] [s] on a prediction grid dt."""
    rows = [{"control_period": float(p), "control_samples": int(c), "prediction_dt": dt,
             "q": q, "r": r} for p, c in zip(periods, counts)]
    label = "-".join(f"{p * 1e3:g}x{c}" for p, c in zip(periods, counts))
    return Schedule(rows, name or f"blocked_{label}")


def geometric(first: float, ratio: float, n_vars: int, dt: float, q: float = 1.0,
              r: float = 0.1, name: str | None = None):
    """Control periods growing geometrically: first * ratio**i, rounded to the grid dt."""
    periods = [max(dt, round(first * ratio**i / dt) * dt) for i in range(n_vars)]
    return blocked(periods, [1] * n_vars, dt, q, r,
                   name or f"geometric_{first * 1e3:g}ms_r{ratio:g}_n{n_vars}")


def named_tables() -> list[str]:
    """Names of the tables shipped with the package."""
    return sorted(p.stem for p in TABLE_DIR.glob("*.toml"))


def load_schedule_file(path, source: str | None = None) -> Schedule:
    path = Path(path)
    src = source or str(path)
    data = tomlio.read(path, src, "mpc.schedule", "an existing schedule file")
    return schedule_from_dict(data, src, default_name=path.stem)


def schedule_from_dict(data: dict, source: str, default_name: str = "custom") -> Schedule:
    unknown = set(data) - {"name", "description", "rows"}
    if unknown:
        raise SpecError(source, sorted(unknown)[0], "one of the keys name, description, rows")
    rows = data.get("rows")
    if not isinstance(rows, list) or not rows:
        raise SpecError(source, "rows", "a non-empty list of rows ([[rows]] tables)", rows)
    return Schedule(rows, str(data.get("name", default_name)), source,
                    str(data.get("description", "")))


def load_schedule(spec, source: str = "<schedule>", base_dir: Path | None = None) -> Schedule:
    """A schedule from a table name, a path to a schedule TOML, or an inline table (dict)."""
    if isinstance(spec, Schedule):
        return spec
    if isinstance(spec, dict):
        return schedule_from_dict(spec, source)
    if isinstance(spec, str):
        if spec in named_tables():
            return load_schedule_file(TABLE_DIR / f"{spec}.toml", f"{source} (table {spec})")
        path = Path(spec)
        if base_dir is not None and not path.is_absolute():
            path = base_dir / path
        if path.suffix == ".toml" and path.exists():
            return load_schedule_file(path)
        raise SpecError(source, "mpc.schedule", "a named table (" + ", ".join(named_tables())
                        + ") or the path of a schedule .toml file"
                        + suggest(str(spec), named_tables()), spec)
    raise SpecError(source, "mpc.schedule", "a table name, a file path or an inline table", spec)
