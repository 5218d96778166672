"""Report figures: Pareto fronts, CP/ZMP traces (the paper's Figs. 5-7), QP solutions over time
(Figs. 11-12) and push boundaries. Drawing only: what to draw comes from `analysis`."""

from __future__ import annotations

import multiprocessing as mp
import os
from concurrent.futures import Future, ProcessPoolExecutor
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from workbench.report.analysis import pareto_front


class FigurePool:
    """Figures drawn in forked worker processes while the report is assembled (a study report
    draws several, each a few tenths of a second of matplotlib): `draw` returns the figure's
    path at once, `wait` returns when every figure is written (and raises the first error of
    a drawing). One process, or no ``fork`` on this platform: drawn in this process, as
    called.

    Args:
        workers: processes (default: the CPUs, at most 4)."""

    def __init__(self, workers: int | None = None):
        n = min(4, os.cpu_count() or 1) if workers is None else workers
        fork = "fork" in mp.get_all_start_methods()
        self._pool = (ProcessPoolExecutor(n, mp_context=mp.get_context("fork"))
                      if n > 1 and fork else None)
        self._futures: list[Future] = []

    def draw(self, fn, path: Path, *args, **kwargs) -> Path:
        """``fn(*args, path=path, **kwargs)``, now or in a worker; returns path."""
        if self._pool is None:
            return fn(*args, path=path, **kwargs)
        self._futures.append(self._pool.submit(fn, *args, path=path, **kwargs))
        return path

    def wait(self) -> None:
        try:
            for f in self._futures:
                f.result()
        finally:
            self._futures = []
            if self._pool is not None:
                self._pool.shutdown(cancel_futures=True)
                self._pool = None

    def __enter__(self) -> FigurePool:
        return self

    def __exit__(self, *exc) -> None:
        self.wait()


def pareto_figure(series: dict[str, list[tuple[float, float, str]]], xlabel: str,
                  ylabel: str, path: Path, logx: bool = False, maximise_x: bool = False) -> Path:
    """Scatter of (x, y, label) per series with each series' Pareto front drawn; every point
    labelled (y minimised; x minimised, or maximised with `maximise_x`)."""
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    for name, pts in series.items():
        xy = [(x, y) for x, y, _ in pts]
        sc = ax.scatter([p[0] for p in xy], [p[1] for p in xy], s=18, alpha=0.7, label=name)
        front = pareto_front(xy, maximise_x)
        ax.plot([xy[i][0] for i in front], [xy[i][1] for i in front], "-",
                color=sc.get_facecolor()[0], lw=1)
        for (x, y), (_, _, label) in zip(xy, pts):
            ax.annotate(label, (x, y), fontsize=6, xytext=(3, 3), textcoords="offset points")
    if logx:
        ax.set_xscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    # fixed margins (for this size, these fonts): tight_layout would draw the figure twice,
    # and a report draws many of them
    fig.subplots_adjust(left=0.09, right=0.98, bottom=0.11, top=0.97)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def cp_zmp_figure(trace: dict, title: str, path: Path) -> Path:
    """CP x and y against the reference (left) and ZMP against the support limits (right)."""
    t = trace["t"]
    fig, axes = plt.subplots(2, 2, figsize=(11, 5.6), sharex=True)
    for row, axis in enumerate("xy"):
        ax = axes[row, 0]
        ax.plot(t, trace["xi_ref"][:, row], "k--", lw=1, label=r"$\xi_{ref}$")
        ax.plot(t, trace["xi"][:, row], "C0", lw=1.2, label=r"$\xi$")
        ax.set_ylabel(f"CP {axis} [m]")
        ax = axes[row, 1]
        ax.fill_between(t, trace["support_lo"][:, row], trace["support_hi"][:, row],
                        color="0.85", step="post", label="support")
        ax.plot(t, trace["p_ref"][:, row], "k--", lw=0.8, label=r"$p_{ref}$")
        if "p_meas" in trace:  # full body: the ZMP measured from the contact forces
            ax.plot(t, trace["p_meas"][:, row], "C2", lw=0.5, alpha=0.7, label="p measured")
        ax.plot(t, trace["p"][:, row], "C3", lw=1.0,
                label="p desired" if "p_meas" in trace else "p")
        ax.set_ylabel(f"ZMP {axis} [m]")
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, loc="best")
    axes[0, 1].legend(fontsize=7, loc="best")
    axes[1, 0].set_xlabel("t [s]")
    axes[1, 1].set_xlabel("t [s]")
    fig.suptitle(title, fontsize=10)
    fig.subplots_adjust(left=0.085, right=0.99, bottom=0.09, top=0.92, wspace=0.22, hspace=0.08)
    fig.savefig(path, dpi=100)  # fixed margins, as `pareto_figure`
    plt.close(fig)
    return path


def qp_solution_figure(trace: dict, title: str, path: Path, horizon: float | None = None,
                       step: float = 0.005) -> Path:
    """The QP solution over time, as the paper's Figs. 11-12: for every solve (x: the time at
    which it was computed) the planned ZMP along the horizon (y: time ahead [s]), x and y axes.
    The increasing control periods show as bands that grow along the horizon."""
    ts, tc, P = trace["solve_t"], trace["solve_tc"], trace["solve_P"]
    rel = tc - ts[:, None]  # (k, M) start of each control sample after its solve
    if horizon is None:  # the trace holds the control samples' starts, not the last one's end
        horizon = float(np.max(rel[:, -1]) + np.max(np.diff(rel, axis=1), initial=step))
    grid = np.arange(0.0, horizon, step)
    idx = np.clip(np.searchsorted(rel[0], grid, side="right") - 1, 0, rel.shape[1] - 1)
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), sharey=True)
    for k, axis in enumerate("xy"):
        img = P[:, idx, k].T  # (len(grid), n_solves)
        if axis == "x":  # forward motion dominates x: show it relative to the first planned ZMP
            img = img - P[:, :1, k].T
        im = axes[k].imshow(img, aspect="auto", origin="lower", cmap="viridis",
                            extent=(ts[0], ts[-1], 0.0, grid[-1] + step), interpolation="nearest")
        axes[k].set_xlabel("time of the solve [s]")
        fig.colorbar(im, ax=axes[k], label=(f"planned ZMP {axis}" + (" - first [m]" if axis == "x"
                                                                      else " [m]")))
    axes[0].set_ylabel("time ahead in the horizon [s]")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def push_boundary_figure(bounds: dict[str, dict[str, float]], path: Path) -> Path:
    """Grouped bars: the push boundary [m/s] of each design, one bar per stage and direction."""
    designs = list(dict.fromkeys(d for v in bounds.values() for d in v))
    keys = list(bounds)
    width = 0.8 / max(len(keys), 1)
    fig, ax = plt.subplots(figsize=(max(6.0, 0.9 * len(designs) + 2), 3.8))
    x = np.arange(len(designs))
    for i, k in enumerate(keys):
        ax.bar(x + (i - (len(keys) - 1) / 2) * width,
               [bounds[k].get(d, np.nan) for d in designs], width, label=k)
    ax.set_xticks(x, designs, rotation=20, ha="right", fontsize=8)
    ax.set_ylabel("push boundary [m/s]")
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def filmstrip_figure(points: np.ndarray, segments: list, labels: list, trace: dict,
                     frames: np.ndarray, title: str, path: Path) -> Path:
    """The walk as a filmstrip: the stick figure (`replay_robot.skeleton`: points (k, p, 3),
    segments, labels) at the replay samples `frames`, seen from the side (x-z, top row) and
    from the front (y-z, bottom row), with the soles in contact, the CP (red) and the push
    arrow while it acts."""
    t = trace["replay_t"]
    n = len(frames)
    fig, axes = plt.subplots(2, n, figsize=(1.5 * n, 4.4), sharey=True)
    axes = np.asarray(axes).reshape(2, n)
    xi = np.asarray(trace["xi"])
    pushes = list(zip(trace.get("push_t", ()), trace.get("push_force", ()),
                      trace.get("push_point", ())))
    for c, k in enumerate(frames):
        pts, tk = points[k], float(t[k])
        i_tr = min(int(np.searchsorted(trace["t"], tk)), len(xi) - 1)
        for row, h in enumerate((0, 1)):
            ax = axes[row, c]
            centre = float(trace["replay_base"][k, h])
            for a, b in segments:
                side = ("C0" if "left" in labels[b] else "C3" if "right" in labels[b]
                        else "k")
                ax.plot(pts[[a, b], h] - centre, pts[[a, b], 2], color=side, lw=1.2)
            soles = trace["replay_soles"][k]
            for s in (0, 1):
                if trace["replay_contact"][k, s]:
                    lo, hi = soles[s][:, h].min() - centre, soles[s][:, h].max() - centre
                    ax.plot([lo, hi], [0, 0], color="C1", lw=3)
            ax.plot(xi[i_tr, h] - centre, 0.0, "o", color="C3", ms=4)
            for (t0, t1), f, p in pushes:
                if t0 - 1e-9 <= tk <= t1 + 0.3 and abs(f[h]) > 1e-9:
                    L = 0.3 * np.sign(f[h])
                    ax.annotate("", xy=(p[h] - centre, p[2]), xytext=(p[h] - centre - L, p[2]),
                                arrowprops={"arrowstyle": "->", "color": "m", "lw": 1.5})
            ax.axhline(0.0, color="0.6", lw=0.8)
            ax.set_xlim(-0.6, 0.6)
            ax.set_aspect("equal")
            ax.set_xticks([])
            if row == 0:
                ax.set_title(f"{tk:.2f} s", fontsize=8)
            if c == 0:
                ax.set_ylabel(f"{'side (x)' if h == 0 else 'front (y)'}: z [m]", fontsize=8)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 1.0 - 0.6 / fig.get_figheight()))
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


#: the order and names of push directions in the step-adaptation figures
DIRECTIONS = {"+y": "+y (to the left)", "-y": "-y (to the right)", "+x": "+x (forward)",
              "-x": "-x (backward)"}
_STYLES = [("-", "o"), ("--", "s"), (":", "D"), ("-.", "v")]


def boundary_time_figure(data: dict, styles: dict[str, tuple[str, str]], title: str,
                         path: Path) -> Path:
    """The push boundary against the push time, one panel per push direction: `data` is
    direction -> design -> `analysis.Boundary` entries by push time; `styles` design ->
    (colour group, line-style group) (`analysis.design_styles`). A boundary at the top of the
    ladder (every push tried survived) is a triangle marked ">=" ."""
    dirs = sorted(data, key=lambda d: list(DIRECTIONS).index(d) if d in DIRECTIONS else 9)
    colours = list(dict.fromkeys(styles[d][0] for v in data.values() for d in v))
    lines = list(dict.fromkeys(styles[d][1] for v in data.values() for d in v))
    fig, axes = plt.subplots(1, len(dirs), figsize=(4.2 * len(dirs) + 1.0, 3.8), sharey=True,
                             squeeze=False)
    for ax, direction in zip(axes[0], dirs):
        for design, entries in data[direction].items():
            group, rest = styles[design]
            ls, marker = _STYLES[lines.index(rest) % len(_STYLES)]
            colour = f"C{colours.index(group) % 10}"
            t = [e.t for e in entries]
            b = [e.boundary for e in entries]
            ax.plot(t, b, ls, marker=marker, color=colour, ms=5, lw=1.3, label=design)
            for e in entries:
                if e.at_top:
                    ax.plot(e.t, e.boundary, "^", color=colour, ms=10, mfc="none", mew=1.3)
                    ax.annotate(">=", (e.t, e.boundary), xytext=(5, 4),
                                textcoords="offset points", fontsize=7, color=colour)
        ax.set_title(f"push {DIRECTIONS.get(direction, direction)}", fontsize=9)
        ax.set_xlabel("push time [s]")
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("push boundary [m/s]")
    axes[0, -1].legend(fontsize=7, loc="center left", bbox_to_anchor=(1.02, 0.5))
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def _foot(ax, corners: np.ndarray, colour: str, filled: bool) -> None:
    poly = plt.Polygon(corners, closed=True, fill=filled, lw=0.8 if filled else 1.0,
                       ec=colour if filled else "k", fc=colour, alpha=0.45 if filled else 1.0,
                       ls="-" if filled else "--")
    ax.add_patch(poly)


def footprints_figure(panels: list[list[dict | None]], title: str, path: Path) -> Path:
    """Top views of the footprints, planned (dashed outlines) against executed (filled; left
    foot blue, right red), with the CP path, the ZMP and the push as the CP jump it causes
    (magenta arrow). `panels` is a grid (rows of panels, None: an empty cell); a panel holds
    "title", "plan" and "exec" ((n, 2) centres [m]), "corners_plan" and "corners_exec"
    ((n, 4, 2)), "sides" (n,), "td_plan" and "td_exec" ((n,) touchdown times [s]), "xi" and
    "p" ((k, 2)), "push" ((2,) CP before the push, (2,) its jump) or None, and "note"; a
    panel with only "title" and "note" is a cell that says why nothing is drawn."""
    n_rows, n_cols = len(panels), max(len(r) for r in panels)
    pts = np.vstack([np.vstack([q["corners_exec"].reshape(-1, 2), q["corners_plan"]
                                .reshape(-1, 2), q["xi"]]) for r in panels for q in r
                     if q and "plan" in q])
    lo, hi = pts.min(axis=0) - 0.05, pts.max(axis=0) + 0.05
    span = hi - lo
    w = 3.4
    h = max(0.8, (w - 0.6) * span[1] / span[0]) + 0.6  # (less the tick labels)
    fig, axes = plt.subplots(n_rows, n_cols, figsize=(w * n_cols, h * n_rows + 0.7),
                             squeeze=False)
    for i, row in enumerate(panels):
        for j in range(n_cols):
            ax = axes[i, j]
            q = row[j] if j < len(row) else None
            if q is None or "plan" not in q:  # an empty cell, or one that only says why
                ax.axis("off")
                if q is not None:
                    ax.text(0.5, 0.5, f"{q['title']}\n{q.get('note', '')}", fontsize=7,
                            ha="center", va="center", transform=ax.transAxes)
                continue
            for c_plan, c_exec, side in zip(q["corners_plan"], q["corners_exec"], q["sides"]):
                _foot(ax, c_exec, "C0" if side == "left" else "C3", True)
                _foot(ax, c_plan, "k", False)
            for f in range(len(q["plan"])):
                moved = float(np.linalg.norm(q["exec"][f] - q["plan"][f]))
                dt = q["td_exec"][f] - q["td_plan"][f]
                text = ([f"{moved * 1e3:.0f} mm"] if moved > 1e-3 else []) + \
                    ([f"{dt * 1e3:+.0f} ms"] if abs(dt) > 1e-3 else [])
                if text:
                    ax.annotate("\n".join(text), q["exec"][f], fontsize=6, ha="center",
                                va="center")
            ax.plot(q["p"][:, 0], q["p"][:, 1], color="0.5", lw=0.5, label="ZMP")
            ax.plot(q["xi"][:, 0], q["xi"][:, 1], color="C2", lw=1.0, label="CP")
            if q["push"] is not None:
                (x0, y0), (dx, dy) = q["push"]
                ax.annotate("", xy=(x0 + dx, y0 + dy), xytext=(x0, y0),
                            arrowprops={"arrowstyle": "->", "color": "m", "lw": 1.5})
            ax.set_xlim(lo[0], hi[0])
            ax.set_ylim(lo[1], hi[1])
            ax.set_aspect("equal")
            ax.tick_params(labelsize=6)
            ax.grid(alpha=0.25)
            ax.set_title(q["title"], fontsize=7)
            if q.get("note"):
                ax.text(0.02, 0.03, q["note"], transform=ax.transAxes, fontsize=6)
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = [Patch(fc="C0", alpha=0.45, label="executed (left)"),
               Patch(fc="C3", alpha=0.45, label="executed (right)"),
               Patch(fill=False, ls="--", label="planned"), Line2D([], [], color="C2", label="CP"),
               Line2D([], [], color="0.5", lw=0.5, label="ZMP"),
               Line2D([], [], color="m", marker=">", label="push (CP jump)")]
    fig.legend(handles=handles, loc="upper center", ncol=len(handles), fontsize=7,
               bbox_to_anchor=(0.5, 1.0 - 0.35 / fig.get_figheight()))
    fig.suptitle(title, fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 1.0 - 0.6 / fig.get_figheight()))
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path
