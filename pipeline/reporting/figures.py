"""Matplotlib figures of scene panels: one colour per L, or per ``group`` where curves have one
(Okabe-Ito, colour-blind safe)."""

from __future__ import annotations

from pathlib import Path


OKABE_ITO = ["#0072B2", "#E69F00", "#009E73", "#D55E00", "#CC79A7", "#56B4E9", "#F0E442", "#000000"]
DPI = 160


def _colour(L, sizes):
    return OKABE_ITO[sizes.index(L) % len(OKABE_ITO)] if L in sizes else "#444444"


def figure_paths(stem: Path) -> list[Path]:
    """The files :func:`draw_panels` writes for ``stem``: PNG (shown) and SVG (vector)."""
    return [stem.with_suffix(".png"), stem.with_suffix(".svg")]


def panels_digest(panels: list[dict]) -> str:
    """SHA-256 of everything a figure is drawn from (titles, labels, scales, every curve's data
    and style, and this module's drawing code): the same digest draws the same figure."""
    import hashlib

    import numpy as np

    h = hashlib.sha256(Path(__file__).read_bytes())
    h.update(repr(DPI).encode())
    for panel in panels:
        h.update(repr(sorted((k, v) for k, v in panel.items() if k != "curves")).encode())
        for c in panel["curves"]:
            h.update(repr((c.label, c.L, c.style, c.group, c.err is None)).encode())
            for a in (c.x, c.y) + (() if c.err is None else (c.err,)):
                h.update(np.ascontiguousarray(np.asarray(a, dtype=float)).tobytes())
    return h.hexdigest()


def draw_panels(panels: list[dict], stem: Path) -> list[Path]:
    """Draw ``panels`` side by side; write ``stem.png`` (DPI) and ``stem.svg``; return the paths."""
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
        for c in panel["curves"]:
            col = _colour(c.group if grouped else c.L, sizes)
            if c.style == "data":
                if c.err is not None and len(c.x) > 60:
                    ax.plot(c.x, c.y, "-", color=col, lw=1.3, label=c.label)
                    ax.fill_between(c.x, c.y - c.err, c.y + c.err, color=col, alpha=0.25, lw=0)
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
        ax.set_xlabel(panel["xlabel"])
        ax.set_ylabel(panel["ylabel"])
        ax.set_title(panel["title"], fontsize=10)
        ax.grid(alpha=0.3, which="both" if panel.get("yscale") == "log" else "major")
        handles, labels = ax.get_legend_handles_labels()
        if len(labels) > 12:  # keep the legend readable: data and theory, not every fit line
            keep = [i for i, l in enumerate(labels) if not l.startswith(("Janssen", "exp fit"))]
            handles, labels = [handles[i] for i in keep], [labels[i] for i in keep]
        ax.legend(handles, labels, fontsize=7, frameon=False)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    fig.tight_layout()
    out = figure_paths(stem)
    from ..store import atomic_path

    for path in out:  # atomic: an interrupted report leaves no half-drawn figure
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format=path.suffix[1:], **({"dpi": DPI} if path.suffix == ".png" else {}))
    return out
