"""Dataset access for the scenes: one :class:`PointData` per simulated point, grouped in families."""

from __future__ import annotations

import math
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .result import SEED, SceneResult, resamples

if TYPE_CHECKING:
    import xarray as xr


@dataclass
class PointData:
    lattice: str
    L: int
    boundary: str
    q_dist: str
    w0: float
    ds: xr.Dataset  # the point's slice

    @property
    def span(self) -> float:
        return float(self.ds.wall_span)

    @property
    def scale_length(self) -> float:
        """``L_s``: wall span (chain, box) or effective radius ``R_eff`` (disk), the one length every
        scene scales by (``Lattice.scale_length``)."""
        if "scale_length" in self.ds and np.isfinite(self.ds.scale_length):
            return float(self.ds.scale_length)
        return self.span / 2 if self.lattice == "disk" else self.span

    def scalar(self, var: str) -> float | None:
        """A scalar variable of the point, or None where absent or not finite."""
        if var not in self.ds:
            return None
        v = float(self.ds[var])
        return v if math.isfinite(v) else None

    def exact_at(self, var: str, t: np.ndarray) -> np.ndarray | None:
        """A depth-resolved exact variable at depths ``t`` (None unless every depth has it)."""
        te, ve = self.exact(var)
        if not te.size:
            return None
        idx = np.searchsorted(te, t)
        idx = np.minimum(idx, te.size - 1)
        if not np.all(te[idx] == t):
            return None
        return ve[idx]

    def depths(self) -> tuple[np.ndarray, np.ndarray]:
        t = self.ds.depth.values
        ok = np.isfinite(t)
        return t[ok], ok

    def realisation_weight(self) -> np.ndarray:
        t, ok = self.depths()
        R = int(self.ds.n_realisations)
        if "realisation_weight" not in self.ds:
            return np.zeros((0, t.size))
        return self.ds.realisation_weight.values[:R][:, ok]

    def mc(self) -> tuple[np.ndarray, np.ndarray]:
        """Depths and per-realisation ``W_r(t)`` where Monte Carlo recorded them."""
        t, _ = self.depths()
        Wr = self.realisation_weight()
        good = np.all(np.isfinite(Wr), axis=0) if Wr.shape[0] else np.zeros(t.size, bool)
        return t[good], Wr[:, good]

    def exact(self, var: str) -> tuple[np.ndarray, np.ndarray]:
        """Depths and values of a depth-resolved exact variable where present."""
        t = self.ds.depth.values
        v = self.ds[var].values if var in self.ds else np.full(t.shape, np.nan)
        ok = np.isfinite(t) & np.isfinite(v)
        return t[ok], v[ok]

    def has(self, var: str) -> bool:
        """Whether the point carries any finite value of ``var``."""
        return var in self.ds and bool(np.any(np.isfinite(self.ds[var].values)))

    def method(self, scene: str) -> str:
        """The method the planner chose for ``scene`` at this point (``scene_method``)."""
        if "scene_method" in self.ds and scene in self.ds.scene.values:
            m = str(self.ds.scene_method.sel(scene=scene).values)
            if m:
                return m
        return "monte_carlo"

    @property
    def initial(self) -> str:
        """The Monte Carlo runs' top layer (``initial_layer``): ``empty`` (the paper, and datasets
        from before the variable) or ``stationary_mean``."""
        if "initial_layer" in self.ds:
            v = str(self.ds.initial_layer.values)
            if v:
                return v
        return "empty"

    def window_mask(self, t: np.ndarray) -> np.ndarray:
        """Which Monte Carlo depths ``t`` lie in the window the Monte Carlo sampled
        (``mc_window_*``; datasets from before it: ``window_*``)."""
        for a_name, b_name in (("mc_window_start", "mc_window_stop"), ("window_start", "window_stop")):
            if a_name in self.ds and np.isfinite(self.ds[a_name]):
                a, b = float(self.ds[a_name]), float(self.ds[b_name])
                return (t >= a) & (t < b)
        return np.zeros(t.shape, bool)


_SHARED_POINTS: ContextVar[dict | None] = ContextVar("shared_points", default=None)


@contextmanager
def shared_points():
    """Within this context :func:`points` selects each dataset's points once (the scenes of one
    analysis all ask for them; each selection is an xarray ``sel`` per point)."""
    token = _SHARED_POINTS.set({})
    try:
        yield
    finally:
        _SHARED_POINTS.reset(token)


def points(ds: xr.Dataset, boundary: str | None = None) -> list[PointData]:
    """The points of ``ds`` that were simulated or computed exactly (any, or one boundary's)."""
    shared = _SHARED_POINTS.get()
    if shared is not None:
        held = shared.get((id(ds), boundary))
        if held is not None and held[0] is ds:
            return list(held[1])
    out = _select_points(ds, boundary)
    if shared is not None:
        shared[(id(ds), boundary)] = (ds, out)
    return list(out)


def _select_points(ds: xr.Dataset, boundary: str | None) -> list[PointData]:
    out = []
    for lat in ds.lattice.values:
        for L in ds.L.values:
            for b in ds.boundary.values:
                if boundary is not None and b != boundary:
                    continue
                for q in ds.q_dist.values:
                    for w0 in ds.w0.values:
                        p = ds.sel(lattice=lat, L=L, boundary=b, q_dist=q, w0=w0)
                        exact = any(v.startswith("exact_") and np.any(np.isfinite(p[v].values))
                                    for v in p.data_vars)
                        if int(p.n_realisations) > 0 or exact:
                            out.append(PointData(str(lat), int(L), str(b), str(q), float(w0), p))
    return out


def family_of(p: PointData) -> tuple:
    """The family ``(lattice, boundary, q_dist, w0)`` a point belongs to (every size of it)."""
    return (p.lattice, p.boundary, p.q_dist, p.w0)


def point_families(pts: list[PointData]) -> dict[tuple, list[PointData]]:
    fam: dict[tuple, list[PointData]] = {}
    for p in pts:
        fam.setdefault(family_of(p), []).append(p)
    return {k: sorted(v, key=lambda p: p.L) for k, v in fam.items()}


def family_label(key) -> str:
    lat, b, q, w0 = key
    return f"{lat}, {b}, q: {q}, w0 = {w0:g}"


def points_with(ds: xr.Dataset, variables: tuple[str, ...], r: SceneResult, missing: str,
                 boundary: str | None = "absorbing"):
    """The points that carry any of ``variables``; none: ``r.missing`` says so, ``None`` is returned."""
    pts = [p for p in points(ds, boundary) if any(p.has(v) for v in variables)]
    if not pts:
        r.missing = missing
        return None
    return pts


def bootstrap_indices(R: int, *, B: int | None = None, seed: int = SEED) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, R, size=(resamples(B), R))


def bootstrap_moments(x: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per resample (rows of ``idx``, realisation indices) the mean and the ``ddof = 1`` variance
    over realisations of ``x`` ``(R, ...)``, for every column at once: each resample is its count
    vector, so both are two matrix products (``x`` centred first, so that the variance keeps its
    digits).  Equal to looping ``x[i].mean(0)``, ``x[i].var(0, ddof=1)`` to rounding."""
    R = x.shape[0]
    flat = x.reshape(R, -1)
    centre = flat.mean(axis=0)
    d = flat - centre
    counts = np.zeros((idx.shape[0], R))
    np.add.at(counts, (np.repeat(np.arange(idx.shape[0]), idx.shape[1]), idx.ravel()), 1.0)
    n = idx.shape[1]
    s1 = counts @ d / n
    var = (counts @ (d * d) - n * s1 * s1) / (n - 1)
    shape = (idx.shape[0],) + x.shape[1:]
    return (s1 + centre).reshape(shape), var.reshape(shape)
