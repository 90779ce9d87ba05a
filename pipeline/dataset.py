"""Merged statistics of every point -> one labelled :class:`xarray.Dataset` per sweep.

Layout (``POINT_DIMS`` = lattice, L, boundary, q_dist, w0 first on every variable):

- depth-resolved variables have dim ``depth_index``; the depth itself is the coordinate
  ``depth`` (layers) and ``scaled_depth`` (``t/L_s^2``, as every figure scales it), both per point because schedules given in
  units of ``L^2`` differ between sizes.  Unused slots are NaN.
- profiles have dims ``(parity, site)``: layers alternate their offset (see the lattice docs), so
  the two parities have their own bead positions, the coordinates ``position`` and
  ``scaled_position`` (``x/L``); sizes differ, so ``site`` is padded with NaN to the largest.
- ``realisation`` is padded to the largest count in the sweep.

Loading: ``ds = xr.open_dataset("data/<sweep>/dataset.nc")``; one point:
``p = ds.sel(lattice="chain", L=100, boundary="absorbing", q_dist="uniform", w0=1.0)``;
then ``p.mean_weight`` against ``p.depth`` (``dropna("depth_index")``).
"""

from __future__ import annotations

import dataclasses
import json
import re
from typing import TYPE_CHECKING

import numpy as np

from .model.records import Statistics
from .inputs import InputError, readable_file
from .plan import Plan, PointPlan, point_coords
from .model.continuum import Noise
from .spec import q_dist_label, q_dist_of, sweep_hash
from .store import dataset_to_stats, open_dataset, read_manifest, read_task_file, task_files
from . import units
from .variables import POINT_DIMS, VARIABLES, attrs_for

if TYPE_CHECKING:  # xarray is imported where a dataset is built or read: planning needs none of it
    import xarray as xr


def _index(coords, pp: PointPlan) -> tuple[int, ...]:
    p = pp.point
    return (coords["lattice"].index(p.lattice), coords["L"].index(p.L),
            coords["boundary"].index(p.boundary_label), coords["q_dist"].index(p.q_dist.label),
            coords["w0"].index(p.w0))


def derived(st: Statistics) -> dict[str, np.ndarray]:
    """Means, variances and standard errors of one point's merged statistics."""
    R = st.n_realisations
    W = st.mean_weight
    out: dict[str, np.ndarray] = {}
    mean = W.mean(axis=0)
    out["mean_weight"] = mean
    out["mean_weight_se"] = W.std(axis=0, ddof=1) / np.sqrt(R) if R > 1 else np.full_like(mean, np.nan)
    if R > 1:
        dev = W - mean
        var = (dev**2).sum(axis=0) / (R - 1)
        m4 = (dev**4).mean(axis=0)
        out["weight_variance"] = var
        out["weight_variance_se"] = np.sqrt(np.maximum(m4 - var**2, 0.0) / R)
    else:
        out["weight_variance"] = out["weight_variance_se"] = np.full_like(mean, np.nan)
    out["mean_absorbed"] = st.absorbed.mean(axis=0)
    layers = st.window_layers.astype(float)
    if layers.sum() > 0:
        s1, s2, rm2 = st.window_w.total(), st.window_w2.total(), st.window_rmean2.total()
        with np.errstate(invalid="ignore", divide="ignore"):
            prof = s1 / (R * layers[:, None])
            out["profile_sum"], out["profile_sum_sq"], out["profile_rmean_sum_sq"] = s1, s2, rm2
            out["profile"] = prof
            out["local_variance"] = s2 / (R * layers[:, None]) - prof**2
            out["profile_se"] = (np.sqrt(np.maximum(rm2 / R - prof**2, 0.0) / (R - 1))
                                 if R > 1 else np.full_like(prof, np.nan))
    return out


def _geometry(arr, ix, lat, pp: PointPlan) -> None:
    """The point's lattice constants, bead positions and window."""
    arr("continuum_gamma")[ix] = lat.gamma
    arr("wall_span")[ix] = lat.wall_span
    arr("scale_length")[ix] = lat.scale_length
    arr("dimension", dtype=np.int64, fill=0)[ix] = lat.d
    arr("neighbours", dtype=np.int64, fill=0)[ix] = lat.N
    P, n = lat.n_parity, lat.n_sites
    arr("position")[ix][:P, :n, : lat.d] = lat.positions
    arr("scaled_position")[ix][:P, :n, : lat.d] = lat.positions / lat.scale_length
    if pp.window is not None:
        arr("window_stride")[ix] = pp.observables.window_stride
        arr("window_start")[ix] = pp.window[0]
        arr("window_stop")[ix] = pp.window[1]
    if pp.mc_scenes and pp.sampled_window is not None:
        arr("mc_window_start")[ix] = pp.sampled_window[0]
        arr("mc_window_stop")[ix] = pp.sampled_window[1]


REALISATION_ARRAYS = ("realisation_weight", "realisation_absorbed", "realisation_profile",
                      "realisation_mean_sq", "realisation_histogram")
"""The per-realisation arrays a dataset may hold (``keep.realisations``)."""

UNREAD = ("realisation_absorbed",)
"""Per-realisation arrays no analysis reads (``keep.realisations: auto`` leaves them in the task files)."""


def dropped_realisation_arrays(keep) -> tuple[str, ...]:
    """The per-realisation arrays ``dataset.nc`` leaves out under ``keep.realisations``: auto the
    unread ones, true none, false all."""
    return () if keep is True else REALISATION_ARRAYS if keep is False else UNREAD


def build_dataset(plan: Plan, merged: dict[int, Statistics], attrs: dict, *,
                  exact: dict[int, dict] | None = None) -> xr.Dataset:
    """One dataset for the sweep; ``merged[i]`` holds the Monte Carlo statistics of
    ``plan.points[i]`` and ``exact[i]`` its exact moments (variables ``exact_*``)."""
    import xarray as xr

    exact = exact or {}
    coords = point_coords(plan)
    plans = [(pp, merged[i]) for i, pp in enumerate(plan.points) if i in merged]
    hist = next((pp.observables.histogram for pp, _ in plans if pp.observables.histogram), None)
    arrays = _PointArrays(plan, coords, plans, hist)
    for pp, st in plans:
        _fill_monte_carlo(arrays, _index(coords, pp), pp, st)
    scene_names = list(plan.sweep.scenes)
    methods = np.full(arrays.shape + (len(scene_names),), "", dtype=object)  # "" where the scene does not run
    initial = np.full(arrays.shape, "", dtype=object)
    arrays("n_realisations", dtype=np.int64, fill=0)  # 0 where nothing was simulated
    for i, pp in enumerate(plan.points):
        ix = _index(coords, pp)
        for s in pp.scenes:
            methods[ix + (scene_names.index(s),)] = "exact" if s in pp.exact_scenes else "monte_carlo"
        if pp.mc_scenes:
            initial[ix] = pp.initial
        if i in exact:
            _fill_exact(arrays, ix, pp, exact[i])

    data_vars, coord_vars = {}, {}
    coordinate_names = {"depth", "scaled_depth", "position", "scaled_position"}
    for name, a in arrays.arrays.items():
        target = coord_vars if name in coordinate_names else data_vars
        target[name] = xr.Variable(POINT_DIMS + VARIABLES[name].dims, a, attrs=attrs_for(name))
    all_coords = {d: (d, coords[d]) for d in POINT_DIMS}
    if hist is not None:
        all_coords.update(_v_coords(hist.edges))
    all_coords["axis"] = ("axis", ["x", "y", "z", "u"][:arrays.sizes["axis"]])
    all_coords.update(_q_dist_coords(plan, coords["q_dist"]))
    all_coords.update(coord_vars)
    ds = xr.Dataset(data_vars, coords=all_coords)
    ds["scene_method"] = xr.Variable(POINT_DIMS + ("scene",), methods.astype(str), attrs={
        "long_name": "method that served each scene", "description": "exact or monte_carlo ('' where "
                                                                     "the scene does not run at this point)"})
    ds["initial_layer"] = xr.Variable(POINT_DIMS, initial.astype(str), attrs={
        "long_name": "top layer of the Monte Carlo runs",
        "description": "empty (w0 on every bead, the paper) or stationary_mean (the exact stationary mean "
                       "profile, parity 0: the mean is stationary at every depth, W(t) shows no transient); "
                       "'' where nothing was simulated"})
    ds.coords["scene"] = ("scene", scene_names, {"long_name": "scene of the sweep",
                                                 "description": "a figure or table of the report (pipeline.scene_registry)"})
    _label_axes(ds)
    ds.attrs.update(attrs)
    ds.attrs["schema_version"] = DATASET_SCHEMA
    ds.attrs["keep_realisations"] = str(plan.sweep.keep.realisations).lower()
    ds.attrs.setdefault("sweep_hash", sweep_hash(plan.sweep))
    ds.attrs["method"] = ("mixed" if exact and merged else "exact" if exact else "monte_carlo")
    ds.attrs["scenes"] = json.dumps({f"{pp.point.lattice}/{pp.point.L}/{pp.point.boundary_label}/"
                                     f"{pp.point.q_dist.label}/{pp.point.w0:g}": list(pp.scenes) for pp in plan.points})
    return ds


class _PointArrays:
    """The dataset's arrays, dense over the point axes and allocated on first use:
    ``arrays(name)`` is variable ``name`` (:data:`~pipeline.variables.VARIABLES`), NaN (or
    ``fill``) where a point has no value."""

    def __init__(self, plan: Plan, coords: dict, plans: list, hist):
        self.shape = tuple(len(coords[d]) for d in POINT_DIMS)
        every = [pp.point.build_lattice() for pp in plan.points]
        n_bins = hist.n_bins if hist else 0
        self.sizes = {"depth_index": max([st.depths.size for _, st in plans] + [len(pp.schedule) for pp in plan.points]
                                         + [1]),
                      "realisation": max([st.n_realisations for _, st in plans] + [1]), "parity": 2,
                      "site": max([lat.n_sites for lat in every] + [1]), "axis": max([lat.d for lat in every] + [1]),
                      "v_edge": n_bins + 1, "v_bin": n_bins, "side": 2}
        self.arrays: dict[str, np.ndarray] = {}
        # never allocated, rather than built and dropped: they are most of a dataset's memory
        self.dropped = set(dropped_realisation_arrays(plan.sweep.keep.realisations))

    def __call__(self, name: str, dtype=float, fill=np.nan) -> np.ndarray:
        if name not in self.arrays:
            self.arrays[name] = np.full(self.shape + tuple(self.sizes[d] for d in VARIABLES[name].dims), fill,
                                        dtype=dtype)
        return self.arrays[name]


def _fill_monte_carlo(arr: _PointArrays, ix: tuple, pp: PointPlan, st: Statistics) -> None:
    """One point's Monte Carlo statistics into the arrays at index ``ix``."""
    lat = pp.point.build_lattice()
    D, R = st.depths.size, st.n_realisations
    # depth-resolved arrays go to their depth's slot of the point's schedule (shared with the
    # exact moments, if any)
    unified = np.array(pp.schedule if pp.schedule else st.depths, dtype=np.int64)
    cols = np.searchsorted(unified, st.depths)
    if D:
        arr("depth")[ix][: unified.size] = unified
        arr("scaled_depth")[ix][: unified.size] = unified / lat.scale_length**2
        for name, values in (("realisation_weight", st.mean_weight), ("realisation_absorbed", st.absorbed)):
            if name not in arr.dropped:
                arr(name)[ix][:R][:, cols] = values
    arr("n_realisations", dtype=np.int64, fill=0)[ix] = R
    if st.realisation_profile is not None and "realisation_profile" not in arr.dropped:
        Pp, nn = st.realisation_profile.shape[1:]
        arr("realisation_profile")[ix][:R, :Pp, :nn] = st.realisation_profile
    if st.realisation_mean_sq is not None and "realisation_mean_sq" not in arr.dropped:
        arr("realisation_mean_sq")[ix][:R] = st.realisation_mean_sq
    arr("site_updates")[ix] = st.site_updates
    arr("conservation_residual")[ix] = float(np.max(np.abs(st.residual))) if st.residual.size else np.nan
    for name, val in derived(st).items():
        a = arr(name)
        if VARIABLES[name].dims == ("depth_index",):
            a[ix][cols] = val
        else:
            P, n = val.shape
            a[ix][:P, :n] = val
    _geometry(arr, ix, lat, pp)
    if st.window_layers.sum():
        arr("window_layers", dtype=np.int64, fill=0)[ix][:lat.n_parity] = st.window_layers
    h = pp.observables.histogram
    if h is not None and st.histogram.size:
        c = st.histogram
        arr("histogram_counts", dtype=np.int64, fill=0)[ix] = c[1:-1]
        arr("histogram_outside", dtype=np.int64, fill=0)[ix] = [c[0], c[-1]]
        total = c.sum()
        width = (h.hi - h.lo) / h.n_bins
        arr("pdf")[ix] = c[1:-1] / (total * width)
        arr("pdf_se")[ix] = np.sqrt(c[1:-1]) / (total * width)
        arr("v_scale")[ix] = h.scale
        if st.realisation_histogram is not None and "realisation_histogram" not in arr.dropped:
            arr("realisation_histogram", dtype=np.int64, fill=0)[ix][:R] = st.realisation_histogram[:, 1:-1]


def _fill_exact(arr: _PointArrays, ix: tuple, pp: PointPlan, ex: dict) -> None:
    """One point's exact moments (``exact_*`` variables and their depths) into the arrays."""
    lat = pp.point.build_lattice()
    t = np.asarray(ex["depth"], dtype=float)
    if t.size:
        arr("depth")[ix][: t.size] = t
        arr("scaled_depth")[ix][: t.size] = t / lat.scale_length**2
    for name, val in ex.items():
        if name == "depth":
            continue
        a = arr(name)
        if VARIABLES[name].dims == ("depth_index",):
            a[ix][: val.size] = val
        elif VARIABLES[name].dims == ():
            a[ix] = val
        else:
            P, n = val.shape
            a[ix][:P, :n] = val
    _geometry(arr, ix, lat, pp)


def _q_dist_coords(plan: Plan, labels: list[str]) -> dict:
    """What each ``q_dist`` entry is, beside its label: its model, its q-distribution and parameter,
    a continuum entry's noise, so that an analysis reads them and never parses a label back."""
    noises = {q_dist_label(q): q_dist_of(q) for q in plan.sweep.axes.q_dist}
    return {
        "model": ("q_dist", [noises[q].model for q in labels], {
            "long_name": "model of each q_dist entry",
            "description": "qmodel (eqs. 1-2) or continuum (eq. 7; the q_dist label names its noise)"}),
        "q_dist_name": ("q_dist", ["" if isinstance(noises[q], Noise) else noises[q].name for q in labels], {
            "long_name": "q-distribution of each q_dist entry",
            "description": "pipeline.model.qdist.Q_DISTS ('' for a continuum entry)"}),
        "q_dist_parameter": ("q_dist", np.array([
            np.nan if isinstance(noises[q], Noise) or noises[q].param is None else float(noises[q].param)
            for q in labels], dtype=float), {
            "long_name": "parameter of each q_dist entry", "units": units.DIMENSIONLESS,
            "description": "Dirichlet alpha, weak epsilon or two-valued p (pipeline.model.qdist.PARAMETERS); "
                           "NaN where the entry has none"}),
        "continuum_noise": ("q_dist", [
            json.dumps(dataclasses.asdict(noises[q])) if isinstance(noises[q], Noise) else "" for q in labels], {
            "long_name": "continuum noise parameters (JSON)",
            "description": "parameters of a continuum entry's noise (JSON; pipeline.model.continuum.Noise), "
                           "empty for the q-model"}),
    }


def _v_coords(edges: np.ndarray) -> dict:
    """The histogram's bin edges ``v_edge`` and bin centres ``v`` (over ``v_bin``) as coordinates."""
    return {"v_edge": ("v_edge", edges, attrs_for("v_edge")),
            "v": ("v_bin", 0.5 * (edges[1:] + edges[:-1]),
                  {"long_name": "bin centre of the normalised weight", "units": units.DIMENSIONLESS})}


def _label_axes(ds: xr.Dataset) -> None:
    """Names and units of the point axes ``L`` and ``w0``, and an index coordinate on every
    dimension that has none (so that datasets align when combined), in place."""
    ds["L"].attrs.update(long_name="linear size L (disk: radius R)", units=units.LENGTH)
    ds["w0"].attrs.update(long_name="grain weight", units=units.WEIGHT)
    for dim in ds.dims:
        if dim not in ds.coords:
            ds.coords[dim] = (dim, ["below", "above"] if dim == "side" else np.arange(ds.sizes[dim]),
                              {"long_name": _INDEX_NAMES.get(dim, dim)})


_NETCDF_MAGIC = (b"\x89HDF\r\n\x1a\n", b"CDF\x01", b"CDF\x02", b"CDF\x05")
_INDEX_NAMES = {"depth_index": "slot of the point's depth schedule (the depth is the coordinate depth)",
                "realisation": "realisation number (its random stream; slots beyond n_realisations are padding)",
                "parity": "layer parity (layers alternate their offset)", "site": "bead slot of a layer",
                "v_bin": "bin of the normalised weight (centre: v)", "side": "outside the binned range"}
DATASET_SCHEMA = 6
"""Layout version of ``dataset.nc`` (6: ``scene_method`` over a ``scene`` dimension, strings as
char arrays, ``seed`` an integer); the task files have their own (``plan.SCHEMA_VERSION``)."""
REQUIRED = ("n_realisations", "scene_method")  # what every sweep dataset has, whatever its scenes


_SAFE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")
"""A sweep name as the spec accepts it: it names folders (``data/<name>``, ``reports/<name>``)."""


def check_sweep_dataset(ds, what: str, *, whole: bool = True) -> None:
    """Refuse (:class:`~pipeline.inputs.InputError`, one line naming ``what``) anything that is
    not a dataset of this pipeline's schema: not an :class:`xarray.Dataset`, missing the point
    dimensions or the variables every sweep has, another schema version (or none that reads as
    one), a sweep name that is not a plain name (it names the report's folder), or an
    ``accuracy`` record that is not the JSON a sweep writes.  A :func:`combine`d dataset (a
    ``sweep`` dimension) carries no single name.  ``whole=False``: any dataset of this
    pipeline's layout, :func:`open_tasks`' per-realisation data too (the point dimensions and
    ``n_realisations``; a schema version, where it has one, this one's)."""
    import xarray as xr

    if not isinstance(ds, xr.Dataset):
        raise InputError(f"{what}: an xarray.Dataset of a sweep, got {type(ds).__name__}")
    if not whole:
        missing = [d for d in POINT_DIMS if d not in ds.dims] + [v for v in ("n_realisations",) if v not in ds]
        if missing:
            raise InputError(f"{what}: not a q-model sweep dataset (missing {', '.join(missing)})")
        if "schema_version" not in ds.attrs:
            return
    combined = "sweep" in ds.dims
    missing = [a for a in (("schema_version",) if combined or not whole else ("sweep_name", "schema_version"))
               if a not in ds.attrs]
    missing += [v for v in REQUIRED if v not in ds.variables and whole]
    missing += [d for d in POINT_DIMS if d not in ds.dims]
    if missing:
        raise InputError(f"{what}: not a q-model sweep dataset (missing {', '.join(missing)})")
    version = ds.attrs["schema_version"]
    try:
        number = int(np.asarray(version).ravel()[0])
    except (TypeError, ValueError, IndexError, OverflowError):
        number = None
    if number != DATASET_SCHEMA:
        raise InputError(f"{what}: written with dataset schema {_shown(version)}, this version reads schema "
                         f"{DATASET_SCHEMA}; rerun the sweep to rebuild it (its task files are reused)")
    if not combined and "sweep_name" in ds.attrs and not _SAFE_NAME.fullmatch(str(ds.attrs["sweep_name"])):
        raise InputError(f"{what}: sweep_name {_shown(ds.attrs['sweep_name'])} is not a plain name (letters, "
                         f"digits, '_', '.', '-', as a sweep file's name): it would name the report's folder")
    if "accuracy" in ds.attrs:
        try:
            acc = json.loads(str(ds.attrs["accuracy"]))
            ok = isinstance(acc, dict) and {"status", "targets", "rounds"} <= set(acc)
        except ValueError:
            ok = False
        if not ok:
            raise InputError(f"{what}: its accuracy attribute {_shown(ds.attrs['accuracy'])} is not the record an "
                             f"accuracy-driven sweep writes (JSON with status, targets, rounds)")


def _shown(value, limit: int = 60) -> str:
    """``repr`` of a value read from a file, shortened, with control characters escaped (a
    crafted attribute must not drive the terminal)."""
    from .errors import printable

    if isinstance(value, (np.ndarray, np.generic)):
        value = value.tolist()
    text = printable(repr(value))
    return text if len(text) <= limit else text[: limit - 3] + "..."


def load_dataset(path, expected_sweep_hash: str | None = None) -> xr.Dataset:
    """Open, check and load a sweep's ``dataset.nc``.

    Refused with :class:`~pipeline.inputs.InputError` (one line naming the file and the
    reason): not a regular readable file, not netCDF, a netCDF file that is not a sweep
    dataset, a schema other than this version's (``SCHEMA_VERSION``), another sweep's dataset
    (``expected_sweep_hash``), or a checksum failure while reading (corrupted data).
    """
    path = readable_file(path, "dataset")
    with open(path, "rb") as f:
        head = f.read(8)
    if not any(head.startswith(m) for m in _NETCDF_MAGIC):
        raise InputError(f"{path}: not a netCDF dataset (the file does not start with a netCDF/HDF5 signature)")
    try:
        ds = open_dataset(path)
    except Exception as e:  # noqa: BLE001 - any failure to open is the same answer to the user
        raise InputError(f"{path}: not a readable netCDF dataset ({type(e).__name__}: {e})") from None
    with ds:
        check_sweep_dataset(ds, str(path))
        if expected_sweep_hash is not None and ds.attrs.get("sweep_hash") != expected_sweep_hash:
            raise InputError(f"{path}: made from another version of sweep {ds.attrs['sweep_name']!r} "
                             f"(sweep hash {ds.attrs.get('sweep_hash')!r}, the sweep file's is "
                             f"{expected_sweep_hash!r}); rerun the sweep")
        try:
            return ds.load()  # every chunk's Fletcher-32 checksum is verified here
        except Exception as e:  # noqa: BLE001
            raise InputError(f"{path}: corrupted dataset ({type(e).__name__}: {e}); rerun the sweep "
                             f"to rebuild it from its task files") from None


def point(ds: xr.Dataset, *, lattice: str | None = None, L: int | None = None, boundary: str | None = None,
          q_dist: str | None = None, w0: float | None = None, sweep: str | None = None) -> xr.Dataset:
    """A tidy view of one parameter point of a sweep dataset.

    Parameters left out may be omitted where the sweep has a single value.  The view has ``depth``
    (layers) as an indexed dimension (``p.mean_weight.sel(depth=1000)``, ``interp(depth=...)``),
    the realisations trimmed to those simulated (no NaN padding: ``std("realisation")`` is the
    spread of real runs), and for d = 1 the two parities' beads as one profile along ``bead``,
    sorted by ``position`` (``p.profile.plot(x="scaled_position")``); for d = 2 each bead's ``x``, ``y``
    (and ``scaled_x``, ``scaled_y`` over L_s) as coordinates over ``(parity, site)``, so that
    ``p.profile.plot.scatter(x="x", y="y", hue=...)`` draws the layer as a map.  Depth-resolved variables
    that were not computed at this point (periodic walls: W(t) = w0 (t + 1) exactly, so nothing
    is simulated there but P(v)) are left out, and ``attrs["not_computed"]`` says why.  Of a
    :func:`combine`d dataset, ``sweep`` names the sweep (needed where it combines several).
    """
    check_sweep_dataset(ds, "point", whole=False)
    if "sweep" in ds.dims:
        ds = _one_sweep(ds, sweep)
    elif sweep is not None and str(sweep) != str(ds.attrs.get("sweep_name")):
        raise InputError(f"sweep = {sweep!r}: this is the dataset of sweep {ds.attrs.get('sweep_name')!r}")
    given = {"lattice": lattice, "L": L, "boundary": boundary, "q_dist": q_dist, "w0": w0}
    sel = {}
    for dim in POINT_DIMS:
        if given[dim] is not None:
            if given[dim] not in ds[dim].values:
                raise InputError(f"{dim} = {given[dim]!r} is not in this dataset (it has {list(ds[dim].values)})")
            sel[dim] = given[dim]
        elif ds.sizes[dim] == 1:
            sel[dim] = ds[dim].values[0]
        else:
            raise InputError(f"{dim}: give one of {list(ds[dim].values)}")
    p = ds.sel(sel)
    # depth: the valid slots of this point's schedule, as an index
    depth = p["depth"].values if "depth" in p.coords else np.array([])
    ok = np.flatnonzero(np.isfinite(depth))
    if "depth_index" in p.dims:
        p = p.isel(depth_index=ok)
        p = p.swap_dims(depth_index="depth").reset_coords("scaled_depth") if ok.size else p
        p = p.set_coords("scaled_depth") if "scaled_depth" in p.data_vars else p
        if "depth_index" in p.coords:
            p = p.drop_vars("depth_index")
        p = p.assign_coords(depth=p["depth"].astype(np.int64)) if ok.size else p
    if not ok.size:
        dropped = [v for v in p.data_vars if "depth_index" in p[v].dims or "depth" in p[v].dims]
        p = p.drop_vars(dropped + [c for c in ("depth", "scaled_depth") if c in p.coords])
        if dropped:
            p.attrs["not_computed"] = ("no depth-resolved variable at this point: " + (
                "with periodic walls W(t) = w0 (t + 1) exactly, so only P(v) was simulated"
                if str(p["boundary"].values) == "periodic" else "no scene read W(t) here"))
    R = int(p["n_realisations"].values)
    if "realisation" in p.dims:
        p = p.isel(realisation=slice(0, R))
    if "position" in p.coords and {"site", "axis"} <= set(p["position"].dims):
        # the bead slots and axes this point has (the sweep's, or a combination's, are padded to the largest)
        known = np.isfinite(p["position"].values)
        p = p.isel(axis=np.flatnonzero(known.any(axis=(0, 1))))
        sites = np.flatnonzero(known.any(axis=(0, 2)))
        p = p.isel(site=np.arange(sites.max() + 1) if sites.size else sites)
    if p.sizes.get("axis", 0) == 1:
        p = p.isel(axis=0, drop=True)
    if "position" in p.coords and p["position"].ndim == 2:  # d = 1: both parities, one profile
        bead_vars = [v for v in p.variables if p[v].dims[-2:] == ("parity", "site")]
        stacked = p[bead_vars].stack(bead=("parity", "site"))
        keep = np.flatnonzero(np.isfinite(stacked["position"].values))
        stacked = stacked.isel(bead=keep).reset_index("bead")
        order = np.argsort(stacked["position"].values, kind="stable")
        stacked = stacked.isel(bead=order)
        p = p.drop_vars(bead_vars).drop_dims(["parity", "site"], errors="ignore")
        p = p.merge(stacked.rename({"parity": "bead_parity", "site": "bead_site"}), compat="override")
    elif "position" in p.coords and p.sizes.get("axis", 0) == 2:  # d = 2: every bead at its (x, y), a map
        pos, Ls = p["position"].values, p["scale_length"].values if "scale_length" in p else np.nan
        bead = ("parity", "site")
        p = p.assign_coords(
            x=(bead, pos[..., 0], {"long_name": "bead position x", "units": units.LENGTH}),
            y=(bead, pos[..., 1], {"long_name": "bead position y", "units": units.LENGTH}),
            scaled_x=(bead, pos[..., 0] / Ls, {"long_name": "x / L_s", "units": units.DIMENSIONLESS}),
            scaled_y=(bead, pos[..., 1] / Ls, {"long_name": "y / L_s", "units": units.DIMENSIONLESS}))
    return p


def combine(datasets) -> xr.Dataset:
    """Several sweeps' datasets as one, along a new ``sweep`` dimension (an outer join on the
    parameter axes and on every index: points, depths and sizes a sweep lacks are NaN there, 0
    for counts, ``""`` for text).  Every coordinate that is not an index (a point's ``depth``,
    bead ``position``, ...) gains the ``sweep`` dimension, and so do the histogram's bin edges
    (``v_edge`` becomes a slot index, the edges ``v_edge_value``), since two sweeps may bin v
    differently.  Each sweep's provenance is kept as variables over ``sweep`` (``sweep_yaml``,
    ``sweep_hash``, ``sweep_history``, ``sweep_git_commit``, ``sweep_code_hash``, ``sweep_seed``,
    ``sweep_precision``).  ``point(combined, sweep=NAME, ...)`` gives one sweep's point back."""
    import xarray as xr

    datasets = list(datasets)
    if not datasets:
        raise InputError("combine: no dataset given")
    for i, d in enumerate(datasets):
        check_sweep_dataset(d, f"combine: dataset {i}", whole=False)
        if "sweep" in d.dims:
            raise InputError(f"combine: dataset {i} is already a combination (dimension sweep); "
                             f"combine the sweeps' own datasets")
    names = [str(d.attrs.get("sweep_name", f"sweep{i}")) for i, d in enumerate(datasets)]
    if len(set(names)) != len(names):
        names = [f"{n}#{i}" for i, n in enumerate(names)]
    prov = {_PROVENANCE[k]: ("sweep", [str(d.attrs.get(k, "")) for d in datasets]) for k in _PROVENANCE}
    prepared = [_slotted_edges(d.drop_attrs()) for d in datasets]
    fill: dict = {}
    for d in prepared:
        for name, v in d.variables.items():
            if name not in d.indexes:
                fill.setdefault(name, 0 if v.dtype.kind in "iub" else "" if v.dtype.kind in "OUS" else np.nan)
    aligned = _with_every_variable(xr.align(*prepared, join="outer", fill_value=fill), fill)
    out = xr.concat(aligned, dim="sweep", data_vars="all", coords="all", compat="equals", join="outer",
                    combine_attrs="drop", fill_value=fill)
    out = out.assign_coords(sweep=("sweep", names, {"long_name": "the sweep each slice comes from"})).assign(prov)
    out.attrs = {"title": "combined q-model sweeps: " + ", ".join(names), "schema_version": DATASET_SCHEMA,
                 "combined_sweeps": ",".join(names)}
    return out


def _with_every_variable(datasets, fill: dict) -> list:
    """Each dataset with every variable any of them has (a sweep without a histogram gains
    ``v``, ``pdf``, ... as fill values, and the index of a dimension it lacks), so that they
    concatenate whatever scenes each sweep ran."""
    import xarray as xr

    index: dict = {}
    template: dict = {}
    for d in datasets:
        for name in d.indexes:
            index.setdefault(name, d[name].variable)
        for name, v in d.variables.items():
            if name not in d.indexes:
                template.setdefault(name, (v, name in d.coords))
    out = []
    for d in datasets:
        extra_coords, extra_vars = {}, {}
        for name, (v, is_coord) in template.items():
            if name in d.variables:
                continue
            for dim in v.dims:
                if dim not in d.dims and dim not in extra_coords and dim in index:
                    extra_coords[dim] = index[dim]
            shape = tuple(d.sizes[dim] if dim in d.dims else index[dim].size if dim in index else v.sizes[dim]
                          for dim in v.dims)
            value = fill[name]
            dtype = v.dtype if v.dtype.kind not in "OUS" else object
            var = xr.Variable(v.dims, np.full(shape, value, dtype=dtype), attrs=v.attrs)
            (extra_coords if is_coord else extra_vars)[name] = var
        if extra_coords or extra_vars:
            d = d.assign_coords(extra_coords).assign(extra_vars)
        out.append(d)
    return out


_PROVENANCE = {k: k if k.startswith("sweep_") else f"sweep_{k}" for k in (
    "sweep_name", "sweep_yaml", "sweep_hash", "sweep_scenes", "history", "git_commit", "code_hash", "seed",
    "precision", "schema_version")}
"""A sweep's global attributes that :func:`combine` keeps as variables over ``sweep``."""


def _slotted_edges(ds: xr.Dataset) -> xr.Dataset:
    """``ds`` with the histogram's edges moved off the ``v_edge`` index (to ``v_edge_value``)
    onto integer slots, so that sweeps binned differently line up slot by slot."""
    if "v_edge" not in ds.indexes:
        return ds
    edges = ds["v_edge"]
    return ds.drop_vars("v_edge").assign_coords(
        v_edge=("v_edge", np.arange(edges.size), {"long_name": "slot of a bin edge (the edge: v_edge_value)"}),
        v_edge_value=("v_edge", edges.values, edges.attrs))


def _one_sweep(ds: xr.Dataset, sweep: str | None) -> xr.Dataset:
    """One sweep's slice of a :func:`combine`d dataset, with its own bins and edges."""
    names = [str(x) for x in ds["sweep"].values]
    if sweep is None:
        if len(names) > 1:
            raise InputError(f"sweep: this dataset combines {len(names)} sweeps; give one of {names}")
        sweep = names[0]
    if sweep not in names:
        raise InputError(f"sweep = {sweep!r} is not in this dataset (it has {names})")
    p = ds.sel(sweep=sweep)
    p.attrs = {k: str(p[v].values) for k, v in _PROVENANCE.items() if v in p and str(p[v].values)}
    if p.attrs.get("schema_version", "").isdigit():
        p.attrs["schema_version"] = int(p.attrs["schema_version"])
    p = p.drop_vars([v for v in _PROVENANCE.values() if v in p])
    if "scene" in p.dims and "sweep_scenes" in p.attrs:  # the scenes of this sweep, in its order
        p = p.sel(scene=[x for x in p.attrs["sweep_scenes"].split(",") if x in p.scene.values])
    if "v_edge_value" in p.coords:
        edges = p["v_edge_value"]
        ok = np.flatnonzero(np.isfinite(edges.values))
        p = p.isel(v_edge=ok, v_bin=ok[:-1] if ok.size else ok) if "v_bin" in p.dims else p.isel(v_edge=ok)
        p = p.drop_vars(["v_edge", "v_edge_value"]).assign_coords(v_edge=("v_edge", edges.values[ok], edges.attrs))
    return p


def content_digest(ds: xr.Dataset) -> str:
    """SHA-256 (hex) of a dataset's content: every variable's name, dims, dtype, values and
    attributes, and the global attributes (the same numbers give the same digest, whether the
    dataset was built in memory or read from its file)."""
    import hashlib

    h = hashlib.sha256()
    for name in sorted(map(str, ds.variables)):
        v = ds.variables[name]
        a = np.asarray(v.values)
        if a.dtype.kind in "OUS":  # strings: stored as char arrays, read back as str or bytes
            a = np.array([x.decode() if isinstance(x, bytes) else str(x) for x in a.ravel()], dtype="U").reshape(a.shape)
        h.update(json.dumps([name, list(v.dims), a.dtype.str, list(a.shape)]).encode())
        h.update(np.ascontiguousarray(a).tobytes())
        h.update(_attrs_json(v.attrs))
    h.update(_attrs_json(ds.attrs))
    return h.hexdigest()


def _attrs_json(attrs: dict) -> bytes:
    """Attributes as JSON, numpy scalars and arrays as Python numbers and lists (a file gives
    back ``numpy.int64(7)`` for an attribute written as ``7``)."""
    def plain(x):
        return x.tolist() if isinstance(x, (np.ndarray, np.generic)) else str(x)
    return json.dumps({str(k): plain(v) if isinstance(v, (np.ndarray, np.generic)) else v
                       for k, v in attrs.items()}, sort_keys=True, default=plain).encode()


def open_tasks(folder, *, spec=None, every_version: bool = False) -> xr.Dataset:
    """Every realisation stored in a sweep's task files, as one dataset (works on an unfinished
    sweep too: whatever blocks are on disk).

    Parameters
    ----------
    folder : path
        ``data/<sweep>`` or its ``tasks/`` folder.
    spec : path, mapping or :class:`~pipeline.spec.Sweep`, optional
        Read only this sweep's task files (others in the folder, from earlier versions of the
        sweep, are ignored).  Without it, the files of the version last run in the folder
        (its ``tasks/current.json``, written by every sweep), or where there is none every
        task file, a point whose files come from more than one version (other depths, seed,
        window...) being refused, naming it.
    every_version : bool
        Read every task file in the folder, whatever version of the sweep wrote it (as above:
        a point with files of several versions is refused).

    Returns
    -------
    xarray.Dataset
        The layout of ``dataset.nc`` (``POINT_DIMS`` first, ``depth_index`` with the per-point
        coordinate ``depth``, realisations packed from slot 0 and padded to the largest count):
        ``realisation_weight`` and ``realisation_absorbed`` (``W_r(t)``, ``A_r(t)``, eq. c1),
        ``realisation_histogram`` (counts of ``v`` in the window, bins ``v_bin``) and, where the
        sweep kept them, ``realisation_profile`` and ``realisation_mean_sq``;
        ``realisation_number`` (the stream of each slot, -1 where padded) and ``n_realisations``.
        :func:`point` gives one point's tidy view.  Every file's checksums are verified.
    """
    files = task_files(folder)
    if spec is not None:
        from .spec import resolve_sweep
        from .plan import plan_sweep

        wanted = {t.filename for t in plan_sweep(resolve_sweep(spec)[0]).tasks}
        files = [f for f in files if f.name in wanted]
    elif not every_version and files:
        current = read_manifest(files[0].parent)
        if current is not None:
            files = [f for f in files if f.name in current]
    if not files:
        raise InputError(f"open_tasks: no task files of {'that sweep ' if spec is not None else ''}in {folder}")
    series: dict[tuple, list] = {}  # point labels -> [(identity without realisations, stats)]
    for f in files:
        t = read_task_file(f)
        labels = tuple(t[d].values.item() for d in POINT_DIMS)
        ident = json.loads(t.attrs["task_identity"])
        ident.pop("realisations")
        series.setdefault(labels, []).append((json.dumps(ident, sort_keys=True), ident, dataset_to_stats(t)))
    merged: dict[tuple, tuple[dict, Statistics]] = {}
    for labels, blocks in series.items():
        versions = {k for k, _, _ in blocks}
        if len(versions) > 1:
            raise InputError(f"open_tasks: point {'/'.join(map(str, labels))} has task files of {len(versions)} "
                             f"versions of its sweep in {folder}; pass spec= to choose one")
        st = blocks[0][2]  # merge orders the realisations itself
        for _, _, other in blocks[1:]:
            st = st.merge(other)
        merged[labels] = (blocks[0][1], st)
    return _per_realisation_dataset(merged, files, folder)


def _scale_length(labels: tuple) -> float:
    """``L_s`` of the point whose coordinate labels (``POINT_DIMS``) are ``labels``."""
    from .model import make_lattice

    lattice, L, boundary = labels[0], int(labels[1]), str(labels[2])
    return make_lattice(lattice, L, tuple(boundary.split("+"))).scale_length


def _per_realisation_dataset(merged: dict, files: list, folder) -> xr.Dataset:
    import xarray as xr

    from . import provenance

    values = {d: [] for d in POINT_DIMS}
    for labels in merged:
        for d, v in zip(POINT_DIMS, labels):
            if v not in values[d]:
                values[d].append(v)
    coords = {d: sorted(v) if d in ("L", "w0") else v for d, v in values.items()}
    shape = tuple(len(coords[d]) for d in POINT_DIMS)
    stats = [st for _, st in merged.values()]
    hists = {json.dumps(ident["histogram"][:3]) for ident, _ in merged.values() if ident["histogram"]}  # lo, hi, bins
    if len(hists) > 1:
        raise InputError(f"open_tasks: the task files in {folder} bin v in {len(hists)} different ways")
    n_bins = max([st.histogram.size - 2 for st in stats] + [0])
    sizes = {"realisation": max(st.n_realisations for st in stats),
             "depth_index": max([st.depths.size for st in stats] + [1]),
             "parity": 2, "v_bin": n_bins,
             "site": max([st.realisation_profile.shape[2] for st in stats if st.realisation_profile is not None] + [0])}
    arrays: dict[str, np.ndarray] = {}

    def arr(name, dims, dtype=float, fill=np.nan):
        if name not in arrays:
            arrays[name] = (dims, np.full(shape + tuple(sizes[d] for d in dims), fill, dtype=dtype))
        return arrays[name][1]

    for labels, (ident, st) in merged.items():
        ix = tuple(coords[d].index(v) for d, v in zip(POINT_DIMS, labels))
        R, D = st.n_realisations, st.depths.size
        arr("n_realisations", (), np.int64, 0)[ix] = R
        arr("realisation_number", ("realisation",), np.int64, -1)[ix][:R] = st.realisations
        if D:
            arr("depth", ("depth_index",))[ix][:D] = st.depths
            arr("scaled_depth", ("depth_index",))[ix][:D] = st.depths / _scale_length(labels) ** 2
            arr("realisation_weight", ("realisation", "depth_index"))[ix][:R, :D] = st.mean_weight
            arr("realisation_absorbed", ("realisation", "depth_index"))[ix][:R, :D] = st.absorbed
        if n_bins and st.realisation_histogram is not None and st.histogram.size:
            arr("realisation_histogram", ("realisation", "v_bin"), np.int64, 0)[ix][:R] = st.realisation_histogram[:, 1:-1]
        if st.realisation_profile is not None:
            P, n = st.realisation_profile.shape[1:]
            arr("realisation_profile", ("realisation", "parity", "site"))[ix][:R, :P, :n] = st.realisation_profile
            arr("realisation_mean_sq", ("realisation",))[ix][:R] = st.realisation_mean_sq
    out_coords: dict = {d: (d, coords[d]) for d in POINT_DIMS}
    data = {}
    for name, (dims, a) in arrays.items():
        attrs = attrs_for(name) if name in VARIABLES else {
            "long_name": "random stream (realisation number) of each slot; -1 where padded", "units": units.DIMENSIONLESS}
        target = out_coords if name in ("depth", "scaled_depth") else data
        target[name] = xr.Variable(POINT_DIMS + dims, a, attrs=attrs)
    ds = xr.Dataset(data, coords=out_coords)
    if hists:
        lo, hi, nb = json.loads(hists.pop())[:3]
        ds = ds.assign_coords(_v_coords(np.linspace(lo, hi, nb + 1)))
    _label_axes(ds)
    ds.attrs.update(provenance.attrs(f"per-realisation data of {len(files)} task files",
                                     f"pipeline.open_tasks({str(folder)!r})"))
    ds.attrs["task_files"] = len(files)
    return ds
