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


def _entry(design: str, boundary: float, key: str = "nominal +y at 2.0 s"):
    from workbench.report.analysis import Boundary

    return Boundary(key=key, stage="nominal", direction="+y", t=2.0, design=design,
                    boundary=boundary, first_fail=(boundary + 0.05, None), largest=object())


def test_the_push_boundary_figure_of_a_search_shows_its_largest_boundaries(tmp_path):
    import matplotlib.pyplot as plt

    from workbench.report import figures

    n, cap = 200, figures.MAX_BOUNDARY_DESIGNS
    rng = np.random.default_rng(1)
    values = rng.uniform(0.05, 0.5, n)
    entries = {"nominal +y at 2.0 s": [_entry(f"d{i:03d}", v) for i, v in enumerate(values)]}
    drawn = []
    real_subplots = plt.subplots

    def spy(*args, **kwargs):
        fig, ax = real_subplots(*args, **kwargs)
        drawn.append(ax)
        return fig, ax

    plt.subplots = spy
    try:
        png = figures.push_boundary_figure(entries, tmp_path / "push_boundary.png")
    finally:
        plt.subplots = real_subplots
    ax = drawn[0]
    labels = [t.get_text() for t in ax.get_xticklabels()]
    best = [f"d{i:03d}" for i in np.argsort(-values)[:cap]]
    assert labels == best  # the largest boundaries, largest first
    heights = [p.get_height() for p in ax.patches]
    np.testing.assert_allclose(heights, np.sort(values)[::-1][:cap])
    assert f"the {cap} designs of the largest boundaries, of {n}" in ax.get_title()
    w, h = Image.open(png).size
    assert w <= (0.9 * cap + 2) * 100 + 1 and h <= 400
    # a study of few designs: every one drawn, in its order, no note
    few = {"k": [_entry(d, v, "k") for d, v in (("B", 0.2), ("A", 0.3))]}
    drawn.clear()
    plt.subplots = spy
    try:
        figures.push_boundary_figure(few, tmp_path / "few.png")
    finally:
        plt.subplots = real_subplots
    assert [t.get_text() for t in drawn[0].get_xticklabels()] == ["B", "A"]
    assert "designs of the largest" not in drawn[0].get_title()
