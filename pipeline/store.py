"""Storage: every read and write of a netCDF file -- task files (one per task, named by the task's
hash), exact-moment files and the merged dataset -- goes through this module (``tests/test_layers.py``
finds any other).  Every write goes to a temporary name in the same folder and is renamed into
place, so a file that exists under its final name is complete.  HDF5 Fletcher-32 checksums on every
variable make a corrupted chunk fail to read instead of being merged.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .errors import InputError, OutputWriteError, TaskFileInvalid
from .model.records import Statistics
from .model.stats import DyadicSum

if TYPE_CHECKING:
    import xarray as xr

_UMASK = os.umask(0o022)
os.umask(_UMASK)  # read once: the process's umask, applied to every file written here

_SUMS = ("profile_w", "profile_w2", "window_w", "window_w2", "window_rmean2")


@contextlib.contextmanager
def atomic_path(final: Path):
    """Yield a temporary path beside ``final``; on success rename it to ``final``."""
    final = Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{final.name}.", suffix=".tmp", dir=final.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp's 0600 would keep the output from colleagues
        os.replace(tmp, final)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _encoding(ds: xr.Dataset) -> dict:
    """Compressed, checksummed numbers; strings as char arrays (``S1``): variable-length string
    variables trip an upstream netCDF4/HDF5 crash when files are reopened."""
    enc = {}
    for name, var in ds.variables.items():
        if var.dtype.kind in "fiu" and var.ndim > 0:
            enc[name] = {"zlib": True, "complevel": 1, "fletcher32": True}
        elif var.dtype.kind in "OUS":
            enc[name] = {"dtype": "S1"}
    return enc


MANIFEST = "current.json"
"""In a sweep's ``tasks/`` folder: the sweep hash and the task files of the version last run
there (written before its tasks run), so that the files another version left behind (after
``--replace``) are never read as this one's."""


def write_manifest(task_dir: Path, sweep_hash: str, filenames: list[str]) -> None:
    with atomic_path(Path(task_dir) / MANIFEST) as tmp:
        tmp.write_text(json.dumps({"sweep_hash": sweep_hash, "tasks": sorted(filenames)}))


def read_manifest(task_dir: Path) -> set[str] | None:
    """The task files of the folder's current version (:data:`MANIFEST`); ``None`` where there
    is no readable manifest (folders of earlier versions of this code)."""
    try:
        data = json.loads((Path(task_dir) / MANIFEST).read_text())
        return {str(f) for f in data["tasks"]}
    except (OSError, ValueError, KeyError, TypeError):
        return None


def write_netcdf(ds: xr.Dataset, path: Path) -> None:
    """Write ``ds`` atomically with checksums; :class:`OutputWriteError` if the write fails
    (HDF5 reports a full disk only as "HDF error", so the free space is added to the message)."""
    import dask

    path = Path(path)
    try:
        # the "synchronous" scheduler: on a Dask worker xarray would otherwise take a
        # cluster-wide lock through the scheduler for a file no other task touches, and a write
        # would then depend on the scheduler staying up (and log errors when it goes)
        with atomic_path(path) as tmp, dask.config.set(scheduler="synchronous"):
            ds.to_netcdf(tmp, engine="netcdf4", format="NETCDF4", encoding=_encoding(ds))
    except (OSError, RuntimeError) as e:
        try:
            free = f"{shutil.disk_usage(path.parent).free / 2**20:.0f} MiB free there"
        except OSError:
            free = "free space unknown"
        raise OutputWriteError(f"cannot write {path}: {type(e).__name__}: {e} ({free}; a full disk, "
                               f"a quota or a file-size limit?)") from e


def stats_to_dataset(stats: Statistics, attrs: dict, point_coords: dict | None = None) -> xr.Dataset:
    """A task's raw sufficient statistics as a self-describing dataset.

    Every dimension has an index coordinate and none has length zero (a part the task does not
    have -- depths of a histogram-only task, per-realisation profiles not kept, an empty dyadic
    sum -- is left out, and :func:`dataset_to_stats` reads its absence as empty); the dyadic sums'
    shapes are the attribute ``sum_shapes``.  ``point_coords`` (lattice, L, ...) become scalar
    coordinates; :func:`pipeline.dataset.open_tasks` opens a sweep's task files together.
    """
    data: dict = {"window_layers": ("parity", stats.window_layers), "site_updates": ((), np.int64(stats.site_updates))}
    coords: dict = {"realisation": stats.realisations, "parity": np.arange(stats.window_layers.size)}
    if stats.depths.size:
        coords["depth"] = stats.depths
        data["realisation_weight"] = (("realisation", "depth"), stats.mean_weight)
        data["realisation_absorbed"] = (("realisation", "depth"), stats.absorbed)
        data["realisation_residual"] = (("realisation", "depth"), stats.residual)
    if stats.histogram.size:
        coords["hist_bin"] = np.arange(stats.histogram.size)
        data["histogram"] = ("hist_bin", stats.histogram)
        if stats.realisation_histogram is not None:
            data["realisation_histogram"] = (("realisation", "hist_bin"), stats.realisation_histogram)
    if stats.profile_depths.size:
        coords["profile_depth"] = ("profile_index", stats.profile_depths)
    rp = stats.realisation_profile
    if rp is not None and rp.size:
        coords["site"] = np.arange(rp.shape[2])
        data["realisation_profile"] = (("realisation", "parity", "site"), rp)
        data["realisation_mean_sq"] = ("realisation", stats.realisation_mean_sq)
    shapes = {}
    for name in _SUMS:
        total = getattr(stats, name)
        shapes[name] = list(total.shape)
        levels, ks, values = total.as_arrays()
        if values.size == 0:
            continue
        dims = tuple(f"{name}_dim{k}" for k in range(values.ndim - 1))
        node = f"{name}_node"
        data[f"{name}_level"] = (node, levels)
        data[f"{name}_k"] = (node, ks)
        data[f"{name}_value"] = ((node, *dims), values)
        coords[node] = np.arange(levels.size)
        for k, dim in enumerate(dims):
            coords[dim] = np.arange(values.shape[k + 1])
    import xarray as xr

    ds = xr.Dataset(data, coords=coords)
    for k, v in (point_coords or {}).items():
        ds.coords[k] = v
    ds.attrs.update(attrs)
    ds.attrs["sum_shapes"] = json.dumps(shapes)
    return ds


def _sum_shapes(ds: xr.Dataset) -> dict[str, tuple[int, ...]]:
    if "sum_shapes" in ds.attrs:
        return {k: tuple(v) for k, v in json.loads(ds.attrs["sum_shapes"]).items()}
    # files written before the shapes moved to an attribute: a variable over a rank dimension
    return {name: tuple(int(x) for x in ds[f"{name}_shape"].values) for name in _SUMS}


def dataset_to_stats(ds: xr.Dataset) -> Statistics:
    """The :class:`Statistics` of a task file's dataset (absent parts read as empty)."""
    R = ds.sizes["realisation"]
    sums = {}
    for name, shape in _sum_shapes(ds).items():
        if f"{name}_level" in ds:
            levels, ks = ds[f"{name}_level"].values, ds[f"{name}_k"].values
            values = ds[f"{name}_value"].values.reshape(levels.size, *shape)
        else:
            levels = ks = np.zeros(0, np.int64)
            values = np.zeros((0, *shape))
        sums[name] = DyadicSum.from_arrays(levels, ks, values, shape)
    depths = ds["depth"].values.astype(np.int64) if "depth" in ds.coords else np.zeros(0, np.int64)

    def per_depth(name):
        return ds[name].values if name in ds else np.zeros((R, depths.size))

    kept = ds.sizes.get("site", 0) > 0  # per-realisation profiles were kept
    histogram = ds["histogram"].values.astype(np.int64) if "histogram" in ds else np.zeros(0, np.int64)
    return Statistics(
        realisations=ds["realisation"].values.astype(np.int64), depths=depths,
        mean_weight=per_depth("realisation_weight"), absorbed=per_depth("realisation_absorbed"),
        residual=per_depth("realisation_residual"),
        profile_depths=(ds["profile_depth"].values.astype(np.int64) if "profile_depth" in ds.coords
                        else np.zeros(0, np.int64)),
        profile_w=sums["profile_w"], profile_w2=sums["profile_w2"],
        window_layers=ds["window_layers"].values.astype(np.int64), window_w=sums["window_w"],
        window_w2=sums["window_w2"], window_rmean2=sums["window_rmean2"],
        histogram=histogram, final_weights=None,
        site_updates=int(ds["site_updates"].values),
        realisation_profile=ds["realisation_profile"].values if kept else None,
        realisation_mean_sq=ds["realisation_mean_sq"].values if kept else None,
        realisation_histogram=(ds["realisation_histogram"].values.astype(np.int64)
                               if "realisation_histogram" in ds else np.zeros((R, histogram.size), np.int64)),
    )


def write_task(path: Path, task_hash: str, identity: dict, stats: Statistics, extra_attrs: dict,
               point_coords: dict | None = None) -> None:
    attrs = {"task_hash": task_hash, "task_identity": json.dumps(identity, sort_keys=True), **extra_attrs}
    write_netcdf(stats_to_dataset(stats, attrs, point_coords), path)


def read_task(path: Path, expected_hash: str) -> Statistics:
    """Load a task file; :class:`TaskFileInvalid` if it is unreadable, corrupted or not this task's."""
    try:
        with open_dataset(path) as ds:
            if ds.attrs.get("task_hash") != expected_hash:
                raise TaskFileInvalid(f"{path}: stored task hash {ds.attrs.get('task_hash')!r} "
                                      f"does not match {expected_hash!r}")
            ds = ds.load()
        stats = dataset_to_stats(ds)
    except TaskFileInvalid:
        raise
    except Exception as e:  # corrupted HDF5, checksum failure, missing variables
        raise TaskFileInvalid(f"{path}: unreadable task file ({type(e).__name__}: {e})") from e
    if not np.all(np.isfinite(stats.mean_weight)):
        raise TaskFileInvalid(f"{path}: non-finite weights stored")
    return stats


def read_attrs(path: Path) -> dict | None:
    """The global attributes of a netCDF file, read without its data (``None``: no such file, or
    not readable as netCDF)."""
    import netCDF4

    path = Path(path)
    if not path.exists():
        return None
    try:
        with netCDF4.Dataset(path) as nc:
            return {k: nc.getncattr(k) for k in nc.ncattrs()}
    except OSError:
        return None


def open_dataset(path: Path) -> xr.Dataset:
    """A netCDF file opened lazily (to check its attributes before reading its data); the caller
    closes it.  Errors are the netCDF library's."""
    import xarray as xr

    return xr.open_dataset(path, engine="netcdf4")


def read_dataset(path: Path) -> xr.Dataset:
    """A netCDF file read whole into memory (every chunk's checksum verified) and closed."""
    with open_dataset(path) as ds:
        return ds.load()


def read_exact(path: Path, expected_hash: str) -> dict:
    """The arrays of an exact-moment file; :class:`TaskFileInvalid` if it is unreadable,
    corrupted or another point's."""
    try:
        with open_dataset(path) as ds:
            if ds.attrs.get("task_hash") != expected_hash:
                raise TaskFileInvalid(f"{path}: stored hash does not match")
            return exact_arrays(ds)
    except TaskFileInvalid:
        raise
    except Exception as e:
        raise TaskFileInvalid(f"{path}: unreadable exact-moment file ({type(e).__name__}: {e})") from e


def exact_arrays(ds: xr.Dataset) -> dict:
    """An exact-moment dataset (:func:`pipeline.execute.compute_exact`) as the arrays the dataset
    builder reads: its variables and its depths."""
    return {k: ds[k].values for k in ds.data_vars} | {"depth": ds["depth"].values}


def task_files(folder: Path) -> list[Path]:
    """The task files of a sweep's folder (``data/<sweep>`` or its ``tasks/``), sorted by name."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"open_tasks: {folder} is not a folder")
    tasks = folder / "tasks" if (folder / "tasks").is_dir() else folder
    return sorted(tasks.glob("task-*.nc"))


def read_task_file(path: Path) -> xr.Dataset:
    """One task file as stored (checksums verified), for :func:`pipeline.dataset.open_tasks`;
    :class:`~pipeline.errors.InputError` if it is unreadable or its hash is not its name's."""
    try:
        ds = read_dataset(path)
    except Exception as e:  # noqa: BLE001
        raise InputError(f"{path}: unreadable task file ({type(e).__name__}: {e})") from None
    named = Path(path).stem.removeprefix("task-")
    if not named or not str(ds.attrs.get("task_hash", "")).startswith(named):
        raise InputError(f"{path}: its task_hash attribute does not match its name")
    return ds
