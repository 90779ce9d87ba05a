"""Figure drawing details (pipeline/reporting/figures.py)."""

import numpy as np
import pytest

from pipeline.reporting.figures import WIDE_LOG_DECADES, power_of_ten, tidy_log_axes


@pytest.mark.parametrize("x,label", [(1.0, "10\u2070"), (100.0, "10\u00b2"), (1e-10, "10\u207b\u00b9\u2070"),
                                     (0.002, "2\u00d710\u207b\u00b3"), (3e5, "3\u00d710\u2075"),
                                     (1000.0, "10\u00b3"), (0.3, "3\u00d710\u207b\u00b9")])
def test_log_tick_labels_are_plain_text_powers_of_ten(x, label):
    assert power_of_ten(x) == label


def _axes(y):
    from matplotlib.figure import Figure

    ax = Figure().subplots()
    ax.plot(np.arange(y.size) + 1.0, y)
    ax.set_yscale("log")
    tidy_log_axes(ax)
    ax.figure.canvas.draw()  # ticks exist once drawn
    return ax


def test_a_wide_log_axis_has_no_minor_ticks_and_a_narrow_one_keeps_its_minor_grid():
    wide = _axes(np.geomspace(1e-8, 1e2, 30))  # 10 decades
    assert wide.yaxis.get_minor_locator()() == []  # no minor tick at all
    assert any(t.gridline.get_visible() for t in wide.yaxis.get_major_ticks())
    narrow = _axes(np.geomspace(0.05, 2.0, 30))  # under 2 decades
    assert np.log10(narrow.get_ylim()[1] / narrow.get_ylim()[0]) <= WIDE_LOG_DECADES
    minor = narrow.yaxis.get_minor_ticks()
    assert minor and all(t.gridline.get_visible() for t in minor)
    labels = [t.get_text() for t in narrow.yaxis.get_majorticklabels() if t.get_text()]
    assert labels and not any("$" in s for s in labels), labels  # no mathtext


def test_a_figures_svg_keeps_its_text_as_text_and_matplotlibs_settings_are_left_alone(tmp_path):
    """The SVG's labels are ``<text>`` (searchable, editable), not one path per glyph; matplotlib's
    global settings are left as they were (a notebook drawing its own figures keeps its own)."""
    import re

    import matplotlib

    from pipeline.analysis.scenes import Curve
    from pipeline.reporting.figures import draw_panels

    before = matplotlib.rcParams["svg.fonttype"]
    panel = {"title": "ΔW² against depth", "xlabel": "t / L²", "ylabel": "ΔW² / L³",
             "curves": [Curve("L = 8", np.arange(1.0, 9.0), np.arange(1.0, 9.0) ** 2, L=8)]}
    png, svg = draw_panels([panel], tmp_path / "f")
    text = svg.read_text()
    assert re.search(r"<text[^>]*>[^<]*ΔW² against depth", text), "the title is not SVG text"
    assert "L = 8" in text  # the legend too
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert matplotlib.rcParams["svg.fonttype"] == before
