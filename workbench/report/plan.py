"""`workbench run STUDY --dry-run`: how a study expands (designs x stages x scenarios) as text,
without running anything or writing a file."""

from __future__ import annotations

import json

from workbench.config.keys import FREE_SECTIONS
from workbench.study.progress import expansion


def _value(v) -> str:
    """A design value in one short cell (an inline schedule table by its name)."""
    if isinstance(v, dict):
        return str(v.get("name", "inline table"))
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:g}"
    return v if isinstance(v, str) else json.dumps(v)


def flat_params(params: dict) -> dict:
    """A design's keys with the free tables (``dart``, ``codegen``) as dotted keys."""
    out = {}
    for k, v in params.items():
        if k in FREE_SECTIONS and isinstance(v, dict):
            out.update({f"{k}.{kk}": vv for kk, vv in v.items()})
        else:
            out[k] = v
    return out


def varying_keys(designs) -> list[str]:
    """The design keys whose values differ between the designs (sorted; none for one design)."""
    flat = [flat_params(d.params) for d in designs]
    keys = sorted({k for f in flat for k in f} - {"name"})
    return [k for k in keys if len({json.dumps(f.get(k), sort_keys=True) for f in flat}) > 1]


def _table(rows: list[list[str]], indent: str = "  ") -> list[str]:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return [indent + "  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]


def dry_run_text(study, out_dir: str) -> str:
    """The designs (with the keys that vary between them), the stages and the scenarios each
    runs, the scenarios' settings and the job count of `study`, which would run into `out_dir`."""
    lines = [f"study {study.name}: {expansion(study)} -> {out_dir} (dry run: nothing runs)"]
    lines.extend(f"note: {n}" for n in study.notes)
    keys = varying_keys(study.designs)
    lines += ["", f"designs ({len(study.designs)})" + (", varying " + ", ".join(keys)
                                                      if keys else "")]
    flat = [flat_params(d.params) for d in study.designs]
    lines += _table([["name", *keys]] + [[d.name, *(_value(f.get(k)) for k in keys)]
                                         for d, f in zip(study.designs, flat)])
    lines += ["", f"stages ({len(study.stages)})"]
    lines += _table([[st.name, "on " + ", ".join(st.scenarios)] for st in study.stages])
    lines += ["", f"scenarios ({len(study.scenarios)})"]
    for s in study.scenarios:
        settings = {k: v for k, v in s.params.items() if k != "name" and v not in (None, [], {})}
        lines.append(f"  {s.name}: " + (json.dumps(settings, sort_keys=True) if settings
                                         else "defaults"))
    return "\n".join(lines)
