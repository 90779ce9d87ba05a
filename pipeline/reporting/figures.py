"""Matplotlib figures of scene panels: one colour per L, or per ``group`` where curves have one
(Okabe-Ito, colour-blind safe)."""

from __future__ import annotations

import math
from pathlib import Path


OKABE_ITO = ["#0072B2", "#E69F00", "#009E73", "#D55E00", "#CC79A7", "#56B4E9", "#F0E442", "#000000"]
DPI = 160


def _colour(L, sizes):
    return OKABE_ITO[sizes.index(L) % len(OKABE_ITO)] if L in sizes else "#444444"


_SUPERSCRIPT = str.maketrans("-0123456789", "\u207b\u2070\u00b9\u00b2\u00b3\u2074\u2075\u2076\u2077\u2078\u2079")


def power_of_ten(x: float) -> str:
    """``x`` as ``10\u207f`` or ``m\u00d710\u207f`` in plain text (Unicode superscripts): a log axis's
    tick label without mathtext, whose parser costs more than the rest of a figure's text."""
    if x == 0 or not math.isfinite(x):
        return f"{x:g}"
    e = math.floor(math.log10(abs(x)) + 1e-9)
    m = x / 10.0**e
    power = "10" + str(e).translate(_SUPERSCRIPT)
    return power if abs(m - round(m)) < 1e-6 and round(m) == 1 else f"{m:.2g}\u00d7{power}"


def _log_formatters():
    from matplotlib import ticker

    class PlainLogFormatter(ticker.LogFormatter):
        def _num_to_string(self, x, vmin, vmax):
            return power_of_ten(x)

    # the same labels as matplotlib's defaults for a log axis: decades, and minor ticks where
    # the axis spans few decades
    return PlainLogFormatter(), PlainLogFormatter(labelOnlyBase=False)


def _decades(axis, limits) -> float:
    """Decades a log axis spans (0 for a linear one)."""
    lo, hi = limits
    return math.log10(hi / lo) if axis.get_scale() == "log" and lo > 0 else 0.0


WIDE_LOG_DECADES = 3
"""Over more decades a log axis has no minor ticks or grid lines: they would be unlabelled
clutter, and each is an artist drawn in every output format (most of a figure's drawing time)."""


def tidy_log_axes(ax) -> None:
    """Plain-text labels on log axes (:func:`power_of_ten`); minor ticks and grid lines only on a
    log axis of at most :data:`WIDE_LOG_DECADES` decades; the major grid everywhere.  Call once
    the data are plotted (the decades are read from the limits)."""
    from matplotlib import ticker

    wide = []
    for axis, limits in ((ax.xaxis, ax.get_xlim()), (ax.yaxis, ax.get_ylim())):
        decades = _decades(axis, limits)
        if axis.get_scale() == "log":
            major, minor = _log_formatters()
            axis.set_major_formatter(major)
            axis.set_minor_formatter(minor)
            if decades > WIDE_LOG_DECADES:
                axis.set_minor_locator(ticker.NullLocator())
        wide.append(decades)
    ax.grid(alpha=0.3, which="both" if 0 < wide[1] <= WIDE_LOG_DECADES else "major")


def figure_paths(stem: Path) -> list[Path]:
    """The files :func:`draw_panels` writes for ``stem``: PNG (shown) and SVG (vector)."""
    return [stem.with_suffix(".png"), stem.with_suffix(".svg")]


def panels_digest(panels: list[dict], metadata: dict | None = None) -> str:
    """SHA-256 of everything a figure is drawn from (titles, labels, scales, every curve's data
    and style, the ``metadata`` its files record, and this module's drawing code): the same
    digest draws the same figure."""
    import hashlib

    import numpy as np

    h = hashlib.sha256(Path(__file__).read_bytes())
    h.update(repr(DPI).encode())
    h.update(repr(sorted((metadata or {}).items())).encode())
    for panel in panels:
        h.update(repr(sorted((k, v) for k, v in panel.items() if k not in ("curves", "map"))).encode())
        if panel.get("map"):
            m = panel["map"]
            h.update(repr(m.get("label")).encode())
            for k in ("x", "y", "c"):
                h.update(np.ascontiguousarray(np.asarray(m[k], dtype=float)).tobytes())
        for c in panel["curves"]:
            h.update(repr((c.label, c.L, c.style, c.group, c.err is None)).encode())
            for a in (c.x, c.y) + (() if c.err is None else (c.err,)):
                h.update(np.ascontiguousarray(np.asarray(a, dtype=float)).tobytes())
    return h.hexdigest()


def _fit_y_to_x_range(ax, curves, lo: float, hi: float) -> None:
    """The y range of what the curves draw within ``[lo, hi]`` in x (a log axis: the positive values)."""
    import numpy as np

    ys = [np.asarray(c.y)[(np.asarray(c.x) >= lo) & (np.asarray(c.x) <= hi)] for c in curves]
    ys = np.concatenate([y[np.isfinite(y) & (y > 0)] for y in ys]) if ys else np.array([])
    if ys.size:
        ax.set_ylim(ys.min() / 1.3, ys.max() * 1.3)


def draw_panels(panels: list[dict], stem: Path, metadata: dict | None = None) -> list[Path]:
    """Draw ``panels`` side by side; write ``stem.png`` (DPI) and ``stem.svg`` (text as text,
    :data:`SVG_RC`); return the paths.
    ``metadata``: ``Title``, ``Description``, ``Source`` (strings), kept in both files (PNG text
    chunks, SVG Dublin Core), so that a figure copied elsewhere still says where it came from."""
    # matplotlib's object API, not pyplot: no backend is switched (a notebook keeps its own) and
    # nothing is imported until a figure is drawn
    from matplotlib.figure import Figure

    n = len(panels)
    cols = min(n, 2)
    rows = (n + cols - 1) // cols
    fig = Figure(figsize=(6.2 * cols, 4.4 * rows))
    axes = fig.subplots(rows, cols, squeeze=False)
    for ax, panel in zip(axes.ravel(), panels):
        grouped = any(getattr(c, "group", None) is not None for c in panel["curves"])
        if grouped:  # one colour per group (e.g. model), in order of appearance
            sizes = list(dict.fromkeys(c.group for c in panel["curves"] if c.group is not None))
        else:  # one colour per L
            sizes = sorted({c.L for c in panel["curves"] if c.L is not None})
        if panel.get("map"):  # a d = 2 layer: the value at each bead's (x, y), one square per bead
            m = panel["map"]
            side = max(1.0, float(len(m["x"])) ** 0.5)
            dots = ax.scatter(m["x"], m["y"], c=m["c"], s=(220.0 / side) ** 2, marker="s", cmap="viridis",
                              linewidths=0)
            fig.colorbar(dots, ax=ax, label=m.get("label", ""))
            ax.set_aspect("equal")
        for c in panel["curves"]:
            col = _colour(c.group if grouped else c.L, sizes)
            if c.style == "data":
                if c.err is not None and len(c.x) > 60:
                    # a dense curve: the line, its band, and error bars on every k-th point, so that every
                    # size shows its errors (a band narrower than the line read as a curve without any)
                    k = -(-len(c.x) // 30)
                    ax.plot(c.x, c.y, "-", color=col, lw=1.3, label=c.label)
                    ax.fill_between(c.x, c.y - c.err, c.y + c.err, color=col, alpha=0.25, lw=0)
                    ax.errorbar(c.x[::k], c.y[::k], yerr=c.err[::k], fmt="none", ecolor=col, capsize=2, lw=0.8)
                elif c.err is not None:
                    ax.errorbar(c.x, c.y, yerr=c.err, fmt="o", ms=3, color=col, capsize=2, lw=1, label=c.label)
                else:
                    ax.plot(c.x, c.y, "o-", ms=2.5, color=col, lw=1, label=c.label)
            elif c.style == "fit":
                ax.plot(c.x, c.y, "--", color=col if c.L is not None else "#000000", lw=1.2, label=c.label)
            else:
                ax.plot(c.x, c.y, ":", color=col if grouped else "#000000", lw=2.0, label=c.label)
        ax.set_xscale(panel.get("xscale", "linear"))
        ax.set_yscale(panel.get("yscale", "linear"))
        if panel.get("xlim"):  # the range the scene reads (fig4: the collapse's), not every recorded depth
            ax.set_xlim(*panel["xlim"])
            _fit_y_to_x_range(ax, panel["curves"], *panel["xlim"])
        ax.set_xlabel(panel["xlabel"])
        ax.set_ylabel(panel["ylabel"])
        ax.set_title(panel["title"], fontsize=10)
        tidy_log_axes(ax)
        handles, labels = ax.get_legend_handles_labels()
        if len(labels) > 12:  # keep the legend readable: data and theory, not every fit line
            keep = [i for i, l in enumerate(labels) if not l.startswith(("Janssen", "exp fit"))]
            handles, labels = [handles[i] for i in keep], [labels[i] for i in keep]
        ax.legend(handles, labels, fontsize=7, frameon=False)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    fig.tight_layout()
    out = figure_paths(stem)
    from matplotlib import rc_context

    from ..store import atomic_path

    for path in out:  # atomic: an interrupted report leaves no half-drawn figure
        with atomic_path(path) as tmp, rc_context(SVG_RC):
            fig.savefig(tmp, format=path.suffix[1:], metadata=dict(metadata or {}),
                        **({"dpi": DPI} if path.suffix == ".png" else {}))
    return out


SVG_RC = {"svg.fonttype": "none"}
"""The SVG keeps its text as text (searchable, editable, ~15 % smaller), not one path per glyph
(matplotlib's default, ~15 % of the drawing time).  Every label is plain Unicode (no mathtext), which any
sans-serif font shows."""


def warm_up() -> None:
    """Load matplotlib, its Agg and SVG backends and the font, by drawing a tiny figure in
    memory: what a process pays before its first figure (~0.3 s), paid ahead of time."""
    import io

    from matplotlib.figure import Figure

    fig = Figure(figsize=(1, 1))
    ax = fig.subplots()
    ax.plot([1, 2], [1, 2], label="x")
    ax.set_title("x")
    ax.legend()
    for fmt in ("png", "svg"):
        fig.savefig(io.BytesIO(), format=fmt)
