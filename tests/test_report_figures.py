"""The report's figures are light: palette PNGs that look like matplotlib's own rendering, and
a push-boundary figure whose width does not grow with a search's hundreds of designs."""

from __future__ import annotations

import io

import numpy as np
from PIL import Image


def _figure():
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3))
    t = np.linspace(0, 11, 11000)  # a dense trace, as a 1 ms full-body run's
    rng = np.random.default_rng(0)
    ax.fill_between(t, -0.1, 0.1, color="0.85")
    ax.plot(t, 0.08 * np.sin(3 * t) + 0.01 * rng.standard_normal(t.size), "C2", lw=0.5,
            alpha=0.7, label="measured")
    ax.plot(t, 0.08 * np.sin(3 * t), "C3", lw=1.0, label="desired")
    ax.legend()
    ax.set_title("a title of small text")
    return fig


def test_saved_figures_are_palette_pngs_close_to_matplotlibs_and_lighter(tmp_path):
    import matplotlib.pyplot as plt

    from workbench.report.figures import PALETTE, save_png

    fig = _figure()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)  # matplotlib's own file, the reference
    path = save_png(fig, tmp_path / "f.png", dpi=100)
    plt.close(fig)
    ref = np.asarray(Image.open(io.BytesIO(buf.getvalue())).convert("RGB"), dtype=float)
    im = Image.open(path)
    assert im.mode == "P" and len(im.getcolors()) <= PALETTE
    got = np.asarray(im.convert("RGB"), dtype=float)
    assert got.shape == ref.shape
    err = np.abs(got - ref).max(axis=2)
    # the palette keeps the picture: on average a few levels of 255, no pixel far off
    assert err.mean() < 3.0 and err.max() <= 40, (err.mean(), err.max())
    assert path.stat().st_size < 0.6 * len(buf.getvalue())


def _entry(design: str, boundary: float, key: str = "nominal +y at 2.0 s", top: bool = False):
    from workbench.report.analysis import Boundary

    return Boundary(key=key, stage="nominal", direction="+y", t=2.0, design=design,
                    boundary=boundary, first_fail=None if top else (boundary + 0.02, None),
                    largest=object())


def _drawn_axes(fn, *args, **kwargs):
    """The axes `fn` draws on (plt.subplots watched), and fn's return value."""
    import matplotlib.pyplot as plt

    drawn, real = [], plt.subplots

    def spy(*a, **kw):
        fig, ax = real(*a, **kw)
        drawn.append(ax)
        return fig, ax

    plt.subplots = spy
    try:
        out = fn(*args, **kwargs)
    finally:
        plt.subplots = real
    return drawn[0], out


def test_the_push_boundary_figure_of_a_search_counts_the_designs_at_each_boundary(tmp_path):
    """A search's hundreds of designs made a figure 68870 px wide: now, past
    MAX_BOUNDARY_DESIGNS, the bars count the designs at each boundary of each group (against
    numpy's count of the same draws), and the figure stays a page wide."""
    from workbench.report import figures

    n = 300
    rng = np.random.default_rng(1)
    rungs = np.round(np.arange(0.02, 0.22, 0.02), 2)
    draws = {k: rng.choice(rungs, n) for k in ("nominal +y at 2.0 s", "nominal -y at 2.0 s")}
    entries = {k: [_entry(f"d{i:03d}", float(v), k, top=(v == rungs[-1]))
                   for i, v in enumerate(vals)] for k, vals in draws.items()}
    ax, png = _drawn_axes(figures.push_boundary_figure, entries,
                          tmp_path / "push_boundary.png")
    labels = [t.get_text() for t in ax.get_xticklabels()]
    assert labels == [f"{v:g}" for v in rungs[:-1]] + [f">= {rungs[-1]:g}"]
    heights = np.array([p.get_height() for p in ax.patches]).reshape(2, len(rungs))
    for row, vals in zip(heights, draws.values()):
        np.testing.assert_array_equal(row, [np.sum(vals == r) for r in rungs])
    assert f"{n} designs" in ax.get_title()
    w, h = Image.open(png).size
    assert w <= 1600 and h <= 400, (w, h)
    # a study of few designs: a bar per design, in its order
    few = {"k": [_entry(d, v, "k") for d, v in (("B", 0.2), ("A", 0.3))]}
    ax, _ = _drawn_axes(figures.push_boundary_figure, few, tmp_path / "few.png")
    assert [t.get_text() for t in ax.get_xticklabels()] == ["B", "A"]
    np.testing.assert_allclose([p.get_height() for p in ax.patches], [0.2, 0.3])
