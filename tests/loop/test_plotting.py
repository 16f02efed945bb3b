"""``save_figure`` writes what matplotlib's own ``bbox_inches="tight"`` save writes, laid out once."""

from __future__ import annotations

import io

import numpy as np
import pytest


def _figure(layout: str | None):
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(5, 2.5), layout=layout)
    axes = fig.subplots(1, 2)
    for i, ax in enumerate(axes):
        ax.plot(np.arange(10) * 10.0 ** (3 * i), label=f"line {i}")
        ax.set_title(f"panel {i}")
        ax.set_ylabel("a long label (N m)")
    axes[1].legend(loc="center left", bbox_to_anchor=(1.0, 0.5))  # outside the axes: the crop must hold it
    fig.suptitle("a title")
    if layout is None:
        fig.tight_layout()  # leaves a placeholder engine, as the studies' figures do
    return fig


@pytest.mark.parametrize("layout", ["constrained", None])
def test_save_figure_is_matplotlibs_tight_save_pixel_for_pixel(layout, tmp_path):
    """A constrained layout is run before the crop is measured (measured before it, the crop cut the figure's
    left and bottom off); a figure laid out by ``tight_layout`` is not laid out again."""
    import matplotlib.pyplot as plt
    from PIL import Image

    from mmbc_casadi.loop.plotting import DPI, save_figure

    ours, theirs = _figure(layout), _figure(layout)
    try:
        engine = ours.get_layout_engine()
        save_figure(ours, tmp_path / "ours.png", tmp_path / "ours.svg")
        assert ours.get_layout_engine() is engine  # handed back as it came
        buf = io.BytesIO()
        theirs.savefig(buf, format="png", dpi=DPI, bbox_inches="tight")
    finally:
        plt.close(ours)
        plt.close(theirs)
    got, want = np.asarray(Image.open(tmp_path / "ours.png")), np.asarray(Image.open(buf))
    assert got.shape == want.shape
    assert np.array_equal(got, want)
    assert (tmp_path / "ours.svg").read_text().lstrip().startswith("<?xml")
