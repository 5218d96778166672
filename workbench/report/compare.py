"""`workbench compare`: schedule tables side by side as text, with their derived figures."""

from __future__ import annotations

from workbench.config.schedule import Schedule, load_schedule

METRICS = ("cp_err_rms_mm", "cp_err_max_mm", "zmp_violation_max_mm", "qp_solve_median_us",
           "infeasible_count", "status")


def _block(sched: Schedule, label: str) -> list[str]:
    lines = [label, f"  ({sched.name})", "  period   n  pred_dt    q         r"]
    for x in sched.table_rows():
        lines.append(f"  {x['control_period_ms']:>5g}ms {x['control_samples']:>2} "
                     f"{x['prediction_dt_ms']:>4g}ms x{x['pred_samples']:<3} "
                     f"{x['q']:<9.9} {x['r']:.9}")
    d = sched.describe()
    lines += ["", f"  horizon      {d['horizon_s']:.3f} s",
              f"  vars/axis    {d['n_vars_per_axis']}", f"  pred samples {d['n_pred']}",
              f"  constraints  {d['n_constraints']}",
              f"  first period {d['first_period_s'] * 1e3:g} ms"]
    return lines


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def compare_text(tables: list[str], metrics: dict[str, dict] | None = None) -> str:
    """The tables in columns; with `metrics` (by table) their nominal-walk metrics below."""
    blocks = []
    for t in dict.fromkeys(tables):
        lines = _block(load_schedule(t, "command line"), t)
        if metrics is not None:
            m = metrics.get(t, {})
            lines += ["", "  nominal walk:"] + [f"  {k:<21} {_fmt(m.get(k, '-'))}"
                                                 for k in METRICS]
            if m.get("error"):
                lines.append(f"  error: {m['error'][:60]}")
        blocks.append(lines)
    width = max(len(line) for b in blocks for line in b) + 2
    height = max(len(b) for b in blocks)
    out = []
    for i in range(height):
        out.append("".join((b[i] if i < len(b) else "").ljust(width) for b in blocks).rstrip())
    return "\n".join(out)
