"""Results as data: every row every scene reports, as one tidy :class:`xarray.Dataset`.

One record per (scene, quantity, family, size): what the report's tables, ``tables.csv`` and its
summary show, and what a script selects, e.g. the Dirichlet family's zeta::

    t = pipeline.analyse(ds)
    t.sel(scene="fig4_fluctuations", quantity="zeta", q_dist="dirichlet(3)")

Knows nothing of how the dataset was produced; reads the scenes' rows only.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import xarray as xr

    from .scenes import SceneResult

ALL_SIZES = 0
"""The ``L`` of a record that fits or collapses several sizes (an exponent, a collapse)."""

INDEX = ("scene", "quantity", "lattice", "boundary", "q_dist", "w0", "L")
"""What identifies a record: no two share these (:func:`results_table` checks it)."""

COLUMNS = {
    "scene": "the scene (figure or table of the report) the record belongs to",
    "quantity": "the quantity's short name (what accuracy targets name: b, zeta, tail_rate, W_s, ...)",
    "lattice": "lattice of the family (chain, chain3, box, disk, hcp)",
    "d": "dimension of the lattice's layers",
    "boundary": "boundary of the family (absorbing, periodic, or per axis joined by '+')",
    "q_dist": "q-distribution of the family (or the continuum noise)",
    "w0": "grain weight of the family",
    "L": f"the one size L the record is measured at ({ALL_SIZES}: a fit or collapse over several sizes)",
    "method": "how the record was obtained: exact, monte_carlo, or mixed (some sizes of each)",
    "label": "what is measured, in words",
    "value": "the measured (Monte Carlo) or exact value; weights in units of w0, depths in layers",
    "error": "one standard error of value, from resampling whole realisations (0: an exact value)",
    "exact": "the exact value at the record's own size, depths, window and fit protocol (NaN: none); "
             "deviation_sigma and flagged compare with it alone",
    "asymptotic": "the law as L -> infinity (a finite-size gap to it is a reading, never a flag)",
    "paper": "the number the paper gives, where it gives one",
    "systematic": "a protocol systematic (e.g. a fit's spread over windows), beside the statistical error",
    "deviation_sigma": "(value - exact) / error; for a variance the error it would have if the exact "
                       "value held",
    "flagged": "True where |deviation_sigma| > 3 and the error is not known to be a lower bound",
    "error_is_lower_bound": "True where the error is known to be a lower bound (independent sites): never flagged",
    "note": "how the value was obtained",
}
"""The records' fields, in the order of ``tables.csv``, with what each means."""


def _method(ds: xr.Dataset, scene: str, family: tuple, L: int) -> str:
    """The method that served ``scene`` at the family's point of size ``L`` (every size: the
    methods of all its points, ``mixed`` where they differ)."""
    if family is None or "scene_method" not in ds or scene not in ds.scene.values:
        return ""
    lattice, boundary, q_dist, w0 = family
    m = ds.scene_method.sel(scene=scene, lattice=lattice, boundary=boundary, q_dist=q_dist, w0=w0)
    if L != ALL_SIZES and L in m.L.values:
        m = m.sel(L=L)
    found = {str(x) for x in np.atleast_1d(m.values).ravel() if str(x)}
    return found.pop() if len(found) == 1 else "mixed" if found else ""


def records(ds: xr.Dataset, results: list[SceneResult]) -> list[dict]:
    """Every row of ``results`` (the scenes' analysis of ``ds``) as a record of :data:`COLUMNS`."""
    out = []
    for res in results:
        for r in res.rows:
            fam = r.family
            L = r.L if r.L is not None else (r.size if r.size is not None else ALL_SIZES)
            lattice, boundary, q_dist, w0 = fam if fam is not None else ("", "", "", math.nan)
            d = 0
            if fam is not None and "dimension" in ds:
                dims = ds.dimension.sel(lattice=lattice, boundary=boundary, q_dist=q_dist, w0=w0).values
                d = int(np.max(dims))
            dev = r.deviation
            out.append({
                "scene": res.name, "quantity": r.key, "lattice": lattice, "d": d, "boundary": boundary,
                "q_dist": q_dist, "w0": float(w0), "L": int(L), "method": r.method or _method(ds, res.name, fam, int(L)),
                "label": r.quantity, "value": _num(r.value), "error": _num(r.error), "exact": _num(r.prediction),
                "asymptotic": _num(r.asymptotic), "paper": r.paper, "systematic": _num(r.systematic),
                "deviation_sigma": _num(dev), "flagged": bool(r.flagged), "error_is_lower_bound": not r.flaggable,
                "note": r.note})
    return out


def _num(x) -> float:
    return math.nan if x is None else float(x)


def results_table(ds: xr.Dataset, results: list[SceneResult]) -> xr.Dataset:
    """The records of :func:`records` as a dataset over ``record`` (a pandas MultiIndex of
    :data:`INDEX`, so that ``.sel(scene=..., quantity=..., q_dist=...)`` picks records), every
    field a variable with its meaning as ``description``.  The shipped scenes give every record
    its own :data:`INDEX` (tested); a plug-in scene whose rows name no family or size may not, and
    ``attrs["shared_index"]`` then counts the records that share theirs with another (a ``.sel``
    then returns them together)."""
    import xarray as xr

    rows = records(ds, results)
    counts: dict[tuple, int] = {}
    for r in rows:
        k = tuple(r[c] for c in INDEX)
        counts[k] = counts.get(k, 0) + 1
    data = {}
    for name, what in COLUMNS.items():
        values = [r[name] for r in rows]
        dtype = (bool if name in ("flagged", "error_is_lower_bound") else np.int64 if name in ("L", "d") else
                 float if name in ("w0", "value", "error", "exact", "asymptotic", "systematic",
                                   "deviation_sigma") else str)
        data[name] = ("record", np.array(values, dtype=dtype) if values else np.array([], dtype=dtype),
                      {"description": what})
    t = xr.Dataset(data)
    t = t.set_coords([c for c in (*INDEX, "d", "method") if c in t])
    if rows:
        t = t.set_index(record=list(INDEX))
    t.attrs = {"title": f"results of sweep {ds.attrs.get('sweep_name', '?')}",
               "sweep_name": str(ds.attrs.get("sweep_name", "")), "sweep_hash": str(ds.attrs.get("sweep_hash", "")),
               "records": len(rows), "flagged": int(sum(r["flagged"] for r in rows)),
               "shared_index": int(sum(n for n in counts.values() if n > 1))}
    return t


def analyse(ds: xr.Dataset, scenes: list[str] | None = None) -> xr.Dataset:
    """Every quantity every scene measures in a sweep's dataset, as data.

    Parameters
    ----------
    ds : xarray.Dataset
        A sweep's dataset (:func:`pipeline.run_sweep`, :func:`pipeline.load_dataset`).
    scenes : list of str, optional
        The scenes to analyse (default: the sweep's own).

    Returns
    -------
    xarray.Dataset
        One record per (scene, quantity, family, size) over the dimension ``record`` (the scenes' and,
        as scene ``stationary``, each absorbing point's W_s, Delta W^2 and width^2), indexed by
        ``scene, quantity, lattice, boundary, q_dist, w0, L`` (``L = 0``: a fit over several sizes),
        with the coordinates ``d`` and ``method`` and the variables of :data:`COLUMNS` (``value``,
        ``error``, ``exact``, ``asymptotic``, ``deviation_sigma``, ``flagged``, ``label``, ...), each
        with its ``description``.  It is what the report renders and ``tables.csv`` holds.

    Examples
    --------
    >>> t = pipeline.analyse(ds)
    >>> t.sel(scene="fig4_fluctuations", quantity="zeta", q_dist="dirichlet(3)").value
    """
    from ..dataset import check_sweep_dataset

    check_sweep_dataset(ds, "analyse")
    return results_table(ds, scene_results(ds, scenes))


def scene_results(ds: xr.Dataset, scenes: list[str] | None = None) -> list[SceneResult]:
    """The scenes' results on ``ds`` and, last, each point's stationary estimates
    (:func:`~pipeline.analysis.scenes.quantities.point_estimates`, scene ``stationary``)."""
    from .scenes import analyse as run_scenes, shared_points
    from .scenes.quantities import point_estimates

    with shared_points():
        results = run_scenes(ds, scenes)
        stationary = point_estimates(ds)
    return results + ([stationary] if stationary.rows else [])
