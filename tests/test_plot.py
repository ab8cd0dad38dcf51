"""Figures: drawn with Agg, asserted on what was drawn."""

import matplotlib

from simcache import simulated_copy as _sim

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from nlosloc.viz import plot_scene, plot_signals, save_simulation_figure  # noqa: E402


@pytest.fixture(scope="module")
def sim():
    return _sim("chamber:7")


def test_scene_plot_draws_walls_targets_and_paths(sim):
    ax = plot_scene(sim, max_paths=5)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "target" in labels
    assert "diffraction" in labels
    assert "reflection" in labels
    # two thin walls drawn as lines from their end points
    walls = [ln for ln in ax.lines if ln.get_linewidth() == 3]
    assert len(walls) == 2
    np.testing.assert_allclose(walls[0].get_xydata(), [[2.0, 0.5], [2.0, -3.5]])
    # the nine numbered positions are annotated
    texts = {t.get_text() for t in ax.texts}
    assert {str(k) for k in range(1, 10)} <= texts
    # the first path drawn ends at the array centre and passes the diffraction edge
    paths = [ln for ln in ax.lines if ln.get_linewidth() == 1 and len(ln.get_xydata()) >= 3]
    assert any(np.allclose(ln.get_xydata()[1], [2.0, 0.5]) for ln in paths)
    plt.close("all")


def test_signal_plot_has_one_trace_per_mic_and_arrival_marks(sim):
    ax = plot_signals(sim, channels=[0, 4])
    traces = [ln for ln in ax.lines if len(ln.get_xdata()) > 10]
    assert len(traces) == 2
    marks = [ln for ln in ax.lines if len(ln.get_xdata()) == 2]
    c = sim.scene.speed_of_sound
    rec = sim.events[0]
    first = min(p.length for p in rec.paths[0]) / c * 1e3
    assert min(m.get_xdata()[0] for m in marks) == pytest.approx(first, abs=1e-9)
    plt.close("all")


def test_saved_figure_is_the_drawn_figure(sim, tmp_path):
    import matplotlib.image as mpimg

    out = save_simulation_figure(sim, tmp_path / "scene.png")
    img = mpimg.imread(out)
    # (15, 6.5) inches at 110 dpi, RGBA, and not blank: the walls are drawn in black
    assert img.shape == (715, 1650, 4)
    assert (img[..., :3].max(axis=2) < 0.1).sum() > 500


@pytest.mark.slow
def test_localization_figures_have_colour_bars_the_array_and_vector_output(tmp_path):
    import xml.etree.ElementTree as ET

    from nlosloc.localizer import localize
    from nlosloc.viz import save_localization_figures

    s = _sim("chamber:6")
    res = localize(s.session, keep_beliefs=True)
    paths = save_localization_figures(res, tmp_path / "svg", truth=s.session.truth, fmt="svg")
    names = sorted(p.name for p in paths)
    assert names == ["final.svg", *(f"likelihood-0{k}.svg" for k in range(3)),
                     *(f"update-0{k}.svg" for k in range(3))]  # fmt: skip
    text = (tmp_path / "svg" / "final.svg").read_text()
    root = ET.fromstring(text)
    assert root.tag.endswith("svg")
    # two images (the belief, its colour bar), and the words of the bar and the legend
    assert len(root.findall(".//{http://www.w3.org/2000/svg}image")) == 2
    for word in ("belief / its maximum", "array", "truth", "estimate"):
        assert f"<!-- {word} -->" in text
    pdf = save_localization_figures(res, tmp_path / "pdf", fmt="pdf")
    assert all(p.read_bytes()[:5] == b"%PDF-" for p in pdf)
    plt.close("all")
