"""Report figures: Pareto fronts, CP/ZMP traces (the paper's Figs. 5-7), QP solutions over time
(Figs. 11-12) and push boundaries. Drawing only: what to draw comes from `analysis`.

Every figure is written by `save_png`: a palette PNG of at most `PALETTE` colours (a plot has
few colours; its anti-aliased edges are what fill a true-colour PNG), about a third of the bytes
of matplotlib's RGBA file, so that the committed reports stay light.
"""

from __future__ import annotations

import io
import multiprocessing as mp
import os
from concurrent.futures import Future, ProcessPoolExecutor
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from PIL import Image

from workbench.report.analysis import pareto_front

#: colours of a saved figure's palette (`save_png`)
PALETTE = 256
#: designs the push-boundary figure draws a bar each for, at most (more: how many designs
#: reach each boundary, `boundary_counts_figure`; the report's tables list every design)
MAX_BOUNDARY_DESIGNS = 30


def save_png(fig, path: Path, dpi: float, **kwargs) -> Path:
    """Write `fig` to `path` as a palette PNG (`PALETTE` colours, no dithering: the lines and
    text keep their colours; the anti-aliased edges take the nearest of the palette).

    Args:
        fig: the matplotlib figure (its background opaque, as every report figure's).
        path: the PNG file to write.
        dpi: the resolution [dots per inch] of `fig.savefig`.
        kwargs: more `fig.savefig` options (``bbox_inches``, ``pad_inches``).

    Returns:
        path."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, **kwargs)
    buf.seek(0)
    with Image.open(buf) as im:
        rgb = im.convert("RGB")
    rgb.quantize(colors=PALETTE, method=Image.Quantize.FASTOCTREE,
                 dither=Image.Dither.NONE).save(path, format="PNG", optimize=True)
    return path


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


#: label offsets tried around a point [points]: near first, then farther (with a leader line)
_LABEL_OFFSETS = [(dx * r, dy * r) for r in (4, 12, 24, 40)
                  for dx, dy in ((1, 1), (1, -1), (-1, 1), (-1, -1), (0, 1.2), (0, -1.2),
                                 (1.3, 0), (-1.3, 0))]


def _overlap(a, b) -> float:
    """Overlap area of two boxes (x0, y0, x1, y1)."""
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    return w * h if w > 0 and h > 0 else 0.0


def place_labels(ax, points: list[tuple[float, float]], labels: list[str],
                 fontsize: float = 6.0, obstacles: list | None = None) -> list:
    """Label every point without overlaps where it can: for each label, the first offset of
    `_LABEL_OFFSETS` whose box stays inside the axes and overlaps no label placed before, no
    point and no `obstacles` (display boxes, e.g. the legend); else the offset that overlaps
    least. Far labels get a thin leader line. Returns the annotations."""
    from matplotlib.font_manager import FontProperties

    fig = ax.figure
    renderer = fig.canvas.get_renderer()
    scale = fig.dpi / 72.0
    frame = ax.get_window_extent(renderer)
    inside = (frame.x0, frame.y0, frame.x1, frame.y1)
    disp = ax.transData.transform(np.asarray(points, float).reshape(-1, 2))
    r = 2.5 * scale
    taken = [(x - r, y - r, x + r, y + r) for x, y in disp]
    taken += [tuple(b) for b in (obstacles or [])]
    font = FontProperties(size=fontsize)
    out = []
    for (x, y), label in zip(disp, labels):
        w, h, _ = renderer.get_text_width_height_descent(label, font, ismath=False)
        best, best_cost = None, None
        for dx, dy in _LABEL_OFFSETS:
            ox, oy = dx * scale, dy * scale
            x0 = x + ox if dx >= 0 else x + ox - w
            if dx == 0:
                x0 = x - w / 2
            y0 = y + oy if dy >= 0 else y + oy - h
            box = (x0, y0, x0 + w, y0 + h)
            out_of = (max(0.0, inside[0] - box[0]) + max(0.0, box[2] - inside[2])
                      + max(0.0, inside[1] - box[1]) + max(0.0, box[3] - inside[3]))
            cost = sum(_overlap(box, t) for t in taken) + 1e3 * out_of
            if best_cost is None or cost < best_cost:
                best, best_cost = (dx, dy, box), cost
            if cost == 0:
                break
        dx, dy, box = best
        ha = "center" if dx == 0 else ("left" if dx > 0 else "right")
        va = "bottom" if dy >= 0 else "top"
        far = abs(dx) > 5 or abs(dy) > 5
        out.append(ax.annotate(label, ax.transData.inverted().transform((x, y)),
                               xytext=(dx, dy), textcoords="offset points", fontsize=fontsize,
                               ha=ha, va=va,
                               arrowprops={"arrowstyle": "-", "lw": 0.4, "color": "0.4"}
                               if far else None))
        taken.append(box)
    return out


def pareto_figure(series: dict[str, list[tuple[float, float, str]]], xlabel: str,
                  ylabel: str, path: Path, logx: bool = False, maximise_x: bool = False) -> Path:
    """Scatter of (x, y, label) per series with each series' Pareto front drawn; every point
    labelled (y minimised; x minimised, or maximised with `maximise_x`), the labels placed
    where they overlap nothing (`place_labels`), the legend inside the axes."""
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    pts_all, labels = [], []
    for name, pts in series.items():
        xy = [(x, y) for x, y, _ in pts]
        sc = ax.scatter([p[0] for p in xy], [p[1] for p in xy], s=18, alpha=0.7, label=name)
        front = pareto_front(xy, maximise_x)
        ax.plot([xy[i][0] for i in front], [xy[i][1] for i in front], "-",
                color=sc.get_facecolor()[0], lw=1)
        pts_all += xy
        labels += [label for _, _, label in pts]
    if logx:
        ax.set_xscale("log")
    ax.margins(x=0.12, y=0.12)  # room for the labels of the outer points
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    leg = ax.legend(fontsize=7, loc="best", framealpha=0.85)
    # fixed margins (for this size, these fonts): tight_layout would draw the figure twice,
    # and a report draws many of them
    fig.subplots_adjust(left=0.11, right=0.97, bottom=0.11, top=0.97)
    fig.canvas.draw()
    place_labels(ax, pts_all, labels, obstacles=[leg.get_window_extent().extents])
    save_png(fig, path, dpi=110, bbox_inches="tight", pad_inches=0.1)  # long tick labels fit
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
    save_png(fig, path, dpi=100)  # fixed margins, as `pareto_figure`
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
    save_png(fig, path, dpi=100)
    plt.close(fig)
    return path


def push_boundary_figure(entries: dict, path: Path) -> Path:
    """Grouped bars: the push boundary [m/s] of each design, one bar per stage and direction
    (`entries`: key -> its `analysis.Boundary` entries); a bar at the top of the ladder is
    marked ">=", one below its smallest push "< x". More than `MAX_BOUNDARY_DESIGNS` designs
    (a search, whose bars would not be read): how many designs reach each boundary instead
    (`boundary_counts_figure`)."""
    designs = list(dict.fromkeys(e.design for v in entries.values() for e in v))
    if len(designs) > MAX_BOUNDARY_DESIGNS:
        return boundary_counts_figure(entries, path)
    keys = list(entries)
    width = 0.8 / max(len(keys), 1)
    fig, ax = plt.subplots(figsize=(max(6.0, 0.9 * len(designs) + 2), 3.8))
    x = np.arange(len(designs))
    top = max([e.boundary for v in entries.values() for e in v] + [1e-3])
    for i, k in enumerate(keys):
        by = {e.design: e for e in entries[k]}
        xs = x + (i - (len(keys) - 1) / 2) * width
        ax.bar(xs, [by[d].boundary if d in by else np.nan for d in designs], width, label=k)
        for xi, d in zip(xs, designs):
            e = by.get(d)
            if e is not None and (e.at_top or e.at_bottom):
                ax.text(xi, e.boundary + 0.01 * top, ">=" if e.at_top else e.text, ha="center",
                        va="bottom", fontsize=6, rotation=90 if e.at_bottom else 0)
    ax.set_xticks(x, designs, rotation=20, ha="right", fontsize=8)
    ax.set_ylabel("push boundary [m/s]")
    ax.set_ylim(0, top * 1.15)
    ax.grid(alpha=0.3, axis="y")
    if any(e.at_top or e.at_bottom for v in entries.values() for e in v):
        ax.set_title(">=: every push tried survived (top of the ladder); < x: the smallest "
                     "push x already failed", fontsize=7)
    ax.legend(fontsize=7)
    fig.tight_layout()
    save_png(fig, path, dpi=100)
    plt.close(fig)
    return path


def boundary_counts_figure(entries: dict, path: Path) -> Path:
    """Grouped bars: for each push boundary a design reached (x, as the ladder bounds it:
    "< 0.1", "0.16", ">= 1.2", in the order of the boundaries), how many designs reached it
    (y), one bar per stage and direction (`entries`: key -> its `analysis.Boundary`
    entries). The push-boundary figure of a study of many designs: the report's tables name
    every design."""
    slots = sorted({(e.boundary, e.at_bottom, e.text) for v in entries.values() for e in v},
                   key=lambda s: (s[0], not s[1]))
    index = {s: i for i, s in enumerate(slots)}
    keys = list(entries)
    width = 0.8 / max(len(keys), 1)
    fig, ax = plt.subplots(figsize=(max(6.0, 0.45 * len(slots) + 2), 3.8))
    x = np.arange(len(slots))
    for i, k in enumerate(keys):
        counts = np.zeros(len(slots), int)
        for e in entries[k]:
            counts[index[(e.boundary, e.at_bottom, e.text)]] += 1
        ax.bar(x + (i - (len(keys) - 1) / 2) * width, counts, width, label=k)
    ax.set_xticks(x, [s[2] for s in slots], rotation=45, ha="right", fontsize=8)
    ax.set_xlabel("push boundary [m/s]")
    ax.set_ylabel("designs")
    ax.grid(alpha=0.3, axis="y")
    n = len({e.design for v in entries.values() for e in v})
    ax.set_title(f"{n} designs: how many reach each push boundary (the tables name them; "
                 ">= x: every push tried survived, < x: the smallest push x already failed)",
                 fontsize=7)
    ax.legend(fontsize=7)
    fig.tight_layout()
    save_png(fig, path, dpi=100)
    plt.close(fig)
    return path


def filmstrip_figure(points: np.ndarray, segments: list, labels: list, trace: dict,
                     frames: np.ndarray, title: str, path: Path,
                     marks: dict | None = None) -> Path:
    """The walk as a filmstrip: the stick figure (`replay_robot.skeleton`: points (k, p, 3),
    segments, labels) at the replay samples `frames`, seen from the side (x-z, top row) and
    from the front (y-z, bottom row), with the soles in contact, the CP (red) and the push
    arrow while it acts. `marks`: frame -> what happens there ("push", "fell"), written under
    its time (in red)."""
    marks = marks or {}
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
                mark = marks.get(int(k))
                ax.set_title(f"{tk:.2f} s" + (f"\n{mark}" if mark else ""), fontsize=8,
                             color="C3" if mark else "k")
            if c == 0:
                ax.set_ylabel(f"{'side (x)' if h == 0 else 'front (y)'}: z [m]", fontsize=8)
    layout_titled(fig, title, fontsize=9)
    save_png(fig, path, dpi=80, bbox_inches="tight", pad_inches=0.1)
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
    ladder (every push tried survived) is a triangle marked ">=", one below its smallest push
    (that push already failed) a triangle down marked "< x"."""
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
                elif e.at_bottom:
                    ax.plot(e.t, e.boundary, "v", color=colour, ms=10, mfc="none", mew=1.3)
                    ax.annotate(e.text, (e.t, e.boundary), xytext=(5, -10),
                                textcoords="offset points", fontsize=7, color=colour)
        ax.set_title(f"push {DIRECTIONS.get(direction, direction)}", fontsize=9)
        ax.set_xlabel("push time [s]")
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("push boundary [m/s]")
    axes[0, -1].legend(fontsize=7, loc="center left", bbox_to_anchor=(1.02, 0.5))
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    save_png(fig, path, dpi=90)
    plt.close(fig)
    return path


def _foot(ax, corners: np.ndarray, colour: str, filled: bool) -> None:
    poly = plt.Polygon(corners, closed=True, fill=filled, lw=0.8 if filled else 1.0,
                       ec=colour if filled else "k", fc=colour, alpha=0.45 if filled else 1.0,
                       ls="-" if filled else "--")
    ax.add_patch(poly)


def fit_title(fig, text: str, fontsize: float = 9.0, y: float | None = None):
    """The figure's suptitle, wrapped onto as many lines as it needs to fit the figure's
    width (measured with the renderer)."""
    import textwrap

    from matplotlib.font_manager import FontProperties

    renderer = fig.canvas.get_renderer()
    width = fig.get_figwidth() * fig.dpi * 0.96
    w, _, _ = renderer.get_text_width_height_descent(text, FontProperties(size=fontsize),
                                                     ismath=False)
    if w > width:
        chars = max(10, int(len(text) * width / w))
        text = "\n".join(textwrap.wrap(text, chars))
    kw = {} if y is None else {"y": y}
    return fig.suptitle(text, fontsize=fontsize, **kw)


def footprints_figure(panels: list[list[dict | None]], title: str, path: Path) -> Path:
    """The footprints figure (`footprints_canvas`) written to `path` (80 dpi, the empty
    margins cut off)."""
    fig = footprints_canvas(panels, title)
    save_png(fig, path, dpi=80, bbox_inches="tight", pad_inches=0.1)
    plt.close(fig)
    return path


def footprints_canvas(panels: list[list[dict | None]], title: str):
    """Top views of the footprints, planned (dashed outlines) against executed (filled; left
    foot blue, right red), with the CP path, the ZMP and the push as the CP jump it causes
    (magenta arrow). `panels` is a grid (rows of panels, None: an empty cell); a panel holds
    "title", "plan" and "exec" ((n, 2) centres [m]), "corners_plan" and "corners_exec"
    ((n, 4, 2)), "sides" (n,), "td_plan" and "td_exec" ((n,) touchdown times [s]), "xi" and
    "p" ((k, 2)), "push" ((2,) CP before the push, (2,) its jump) or None, and "note"; a
    panel with only "title" and "note" is a cell that says why nothing is drawn.

    Readable at any grid size: the axes in metres (x [m] under the bottom row, y [m] left of
    the first column), the title wrapped to the figure's width, the legend inside the first
    drawn panel, at least `FOOTPRINT_MIN_WIDTH` inches wide. Returns the matplotlib figure
    (laid out at 80 dpi; the caller saves and closes it)."""
    n_rows, n_cols = len(panels), max(len(r) for r in panels)
    lo, hi, w, h = _footprints_frame(panels, n_cols)
    fig, axes = plt.subplots(n_rows, n_cols, figsize=(w * n_cols, h * n_rows + 0.9),
                             squeeze=False, dpi=80)
    legend_ax = None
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
            _footprints_panel(ax, q, lo, hi)
            if not any(_drawn(panels, k, j) for k in range(i + 1, n_rows)):
                ax.set_xlabel("x [m]", fontsize=7)  # the lowest panel of its column
            if not any(_drawn(panels, i, k) for k in range(j)):
                ax.set_ylabel("y [m]", fontsize=7)  # the first panel of its row
            if q.get("note"):
                ax.text(0.02, 0.03, q["note"], transform=ax.transAxes, fontsize=6)
            legend_ax = legend_ax or ax
    _footprints_legend(legend_ax)
    layout_titled(fig, title)
    return fig


def _footprints_frame(panels: list, n_cols: int) -> tuple:
    """(lo, hi) [m], the corners of the area every drawn panel shows (all feet and CP paths,
    5 cm around, room above for the legend, a short walk as high as `FOOTPRINT_MIN_WIDTH`
    allows), and the size (w, h) [in] of one panel."""
    pts = np.vstack([np.vstack([q["corners_exec"].reshape(-1, 2), q["corners_plan"]
                                .reshape(-1, 2), q["xi"]]) for r in panels for q in r
                     if q and "plan" in q])
    lo, hi = pts.min(axis=0) - 0.05, pts.max(axis=0) + 0.05
    w = max(3.4, FOOTPRINT_MIN_WIDTH / n_cols)
    per_m = (w - 1.0) / (hi[0] - lo[0])  # inches per metre (less the tick and axis labels)
    hi[1] += LEGEND_ROOM / per_m  # room above the walk for the legend of the first panel
    h_axes = max(1.2, per_m * (hi[1] - lo[1]))
    extra = h_axes / per_m - (hi[1] - lo[1])  # a short walk: its panels as high as that
    lo[1], hi[1] = lo[1] - extra / 2, hi[1] + extra / 2
    return lo, hi, w, h_axes + 0.75


def _footprints_panel(ax, q: dict, lo, hi) -> None:
    """One panel of `footprints_canvas`: the feet executed and planned, how far [mm] and how
    late [ms] each landed off its plan, the ZMP and CP paths, the push's CP jump, the area
    (lo, hi) [m] at equal aspect, the title."""
    for c_plan, c_exec, side in zip(q["corners_plan"], q["corners_exec"], q["sides"]):
        _foot(ax, c_exec, "C0" if side == "left" else "C3", True)
        _foot(ax, c_plan, "k", False)
    for f in range(len(q["plan"])):
        moved = float(np.linalg.norm(q["exec"][f] - q["plan"][f]))
        dt = q["td_exec"][f] - q["td_plan"][f]
        text = ([f"{moved * 1e3:.0f} mm"] if moved > 1e-3 else []) + \
            ([f"{dt * 1e3:+.0f} ms"] if abs(dt) > 1e-3 else [])
        if text:
            ax.annotate("\n".join(text), q["exec"][f], fontsize=6, ha="center", va="center")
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


def _footprints_legend(ax) -> None:
    """The legend of `footprints_canvas` inside ax (the first drawn panel)."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = [Patch(fc="C0", alpha=0.45, label="executed (left)"),
               Patch(fc="C3", alpha=0.45, label="executed (right)"),
               Patch(fill=False, ls="--", label="planned"), Line2D([], [], color="C2", label="CP"),
               Line2D([], [], color="0.5", lw=0.5, label="ZMP"),
               Line2D([], [], color="m", marker=">", label="push (CP jump)")]
    ax.legend(handles=handles, loc="upper left", ncol=3, fontsize=5.5, framealpha=0.85,
              borderpad=0.3, handlelength=1.5, columnspacing=0.8, labelspacing=0.2)


def layout_titled(fig, title: str, fontsize: float = 9.0):
    """Tight layout under a title that fits the figure's width (`fit_title`), the title just
    above the axes (equal-aspect panels leave their cells higher than they are); save with
    ``bbox_inches="tight"`` to cut the empty margins. Returns the title."""
    sup = fit_title(fig, title, fontsize)
    fig.tight_layout(rect=(0, 0, 1, 1.0 - (0.25 + 0.16 * title_lines(fig)) / fig.get_figheight()))
    renderer = fig.canvas.get_renderer()
    top = max(ax.get_tightbbox(renderer).y1 for ax in fig.axes if ax.axison)
    sup.set_y(min(top / (fig.get_figheight() * fig.dpi) + 0.01, 0.995))
    sup.set_va("bottom")
    return sup


def _drawn(panels, i: int, j: int) -> bool:
    """Whether the grid's cell (i, j) is a drawn panel."""
    q = panels[i][j] if j < len(panels[i]) else None
    return q is not None and "plan" in q


#: room above the walk in each footprints panel [in], for the legend (two rows)
LEGEND_ROOM = 0.32
#: the footprints figure is at least this wide [in] (a single panel's title fits)
FOOTPRINT_MIN_WIDTH = 6.0


def title_lines(fig) -> int:
    """Lines of the figure's suptitle (0 without one)."""
    t = fig._suptitle
    return 0 if t is None else t.get_text().count("\n") + 1


def cp_error_figure(panels: list[dict], title: str, path: Path) -> Path:
    """The CP error norm |xi - xi_ref| [mm] over time, one panel per entry of `panels`: a
    panel holds "title", "pushes" ([(t0, t1)] [s], shaded magenta) and "runs", each
    {"label", "t" (k,), "err_mm" (k,), "dashed" (a run that failed), "end" (None, or the
    text of how it ended: "fell at 2.31 s", marked with an x at its last sample)}."""
    n = len(panels)
    cols = min(n, 2)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(6.0 * cols, 3.0 * rows + 0.6), squeeze=False)
    for ax in axes.flat[n:]:
        ax.axis("off")
    for ax, q in zip(axes.flat, panels):
        for k, (t0, t1) in enumerate(q["pushes"]):
            ax.axvspan(t0, max(t1, t0 + 0.01), color="m", alpha=0.25, lw=0,
                       label="push" if k == 0 else None)
        for c, run in enumerate(q["runs"]):
            colour = run.get("colour", f"C{c % 10}")
            ax.plot(run["t"], run["err_mm"], "--" if run.get("dashed") else "-", color=colour,
                    lw=1.0, label=run["label"])
            if run.get("end") and len(run["t"]):
                ax.plot(run["t"][-1], run["err_mm"][-1], "x", color=colour, ms=7, mew=1.5)
                ax.annotate(run["end"], (run["t"][-1], run["err_mm"][-1]), xytext=(-6, -3),
                            textcoords="offset points", fontsize=6, ha="right", va="top",
                            color=colour)
        ax.set_title(q["title"], fontsize=8)
        ax.set_xlabel("t [s]", fontsize=8)
        ax.set_ylabel("CP error [mm]", fontsize=8)
        ax.set_yscale("symlog", linthresh=10.0)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, loc="upper left", framealpha=0.85)
    layout_titled(fig, title, fontsize=10)
    save_png(fig, path, dpi=90, bbox_inches="tight", pad_inches=0.1)
    plt.close(fig)
    return path
