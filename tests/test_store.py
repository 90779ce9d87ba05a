"""Storage (pipeline.store, issue 39): a task's statistics survive the file unchanged, every part
the task has and none it has not; a write is atomic and checksummed; a file of another task, a
corrupted one or one with non-finite weights is refused with the error the runner acts on."""

import json
import os
import stat

import netCDF4
import numpy as np
import pytest
import xarray as xr

from pipeline import store
from pipeline.errors import InputError, OutputWriteError, TaskFileInvalid
from pipeline.model import Observables, QDist, make_lattice, simulate
from pipeline.model.records import Histogram


def _stats(*, depths=(0, 3, 8), profile=(4, 8), window=(2, 9), histogram=True, keep=True, R=40):
    lat = make_lattice("chain", 5, "absorbing")
    obs = Observables(depths=depths, profile_depths=profile, window=window,
                      histogram=Histogram(0.0, 2.0, 7, 1 / 25, False) if histogram else None)
    return simulate(lat, QDist("uniform"), 1.0, obs, range(R), seed=3, keep_realisation_profiles=keep)


def _same(a, b):
    for name in ("realisations", "depths", "mean_weight", "absorbed", "residual", "profile_depths",
                 "window_layers", "histogram", "realisation_histogram"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape and np.array_equal(x, y), name
        assert x.dtype.kind == y.dtype.kind, name
    for name in ("profile_w", "profile_w2", "window_w", "window_w2", "window_rmean2"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape, name
        assert np.array_equal(x.total(), y.total()), name
        for u, v in zip(x.as_arrays(), y.as_arrays()):
            assert np.array_equal(u, v), name
    assert a.site_updates == b.site_updates
    for name in ("realisation_profile", "realisation_mean_sq"):
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None), name
        if x is not None:
            assert np.array_equal(x, y), name


@pytest.mark.parametrize("parts", [{}, {"keep": False}, {"histogram": False},
                                   {"depths": (), "profile": (), "keep": False},
                                   {"profile": (), "window": None, "histogram": False, "keep": False}],
                         ids=["all", "no realisation profiles", "no histogram", "histogram only", "depths only"])
def test_a_tasks_statistics_survive_the_file_unchanged(tmp_path, parts):
    """Every array, dtype and dyadic sum (its nodes too, so later merges round the same) read back
    as written, whatever parts the task has; the parts it lacks read back empty."""
    stats = _stats(**parts)
    path = tmp_path / "task-abc.nc"
    store.write_task(path, "abc", {"seed": 3}, stats, {"extra": "x"}, point_coords={"L": 5})
    back = store.read_task(path, "abc")
    _same(stats, back)
    attrs = store.read_attrs(path)
    assert attrs["task_hash"] == "abc" and json.loads(attrs["task_identity"]) == {"seed": 3}
    assert attrs["extra"] == "x"
    with store.open_dataset(path) as ds:
        assert int(ds.L) == 5
        assert all(n > 0 for n in ds.sizes.values())  # no zero-length dimension (netCDF4 trouble)
    if not stats.depths.size:
        assert back.mean_weight.shape == (stats.n_realisations, 0)


def test_every_number_is_compressed_and_checksummed_and_strings_are_char_arrays(tmp_path):
    ds = xr.Dataset({"x": ("i", np.arange(5.0)), "n": ("i", np.arange(5)), "s": ((), "label"),
                     "k": ((), 3.0)})
    path = tmp_path / "f.nc"
    store.write_netcdf(ds, path)
    with netCDF4.Dataset(path) as nc:
        for name in ("x", "n"):
            f = nc[name].filters()
            assert f["zlib"] and f["fletcher32"], (name, f)
        assert nc["s"].dtype == np.dtype("S1")
    assert str(store.read_dataset(path).s.values) == "label"


def test_a_write_is_atomic_and_readable_by_colleagues(tmp_path):
    """On success only the final name exists, with the umask's permissions (not mkstemp's 0600);
    on failure neither the final name nor a temporary file is left."""
    final = tmp_path / "sub" / "out.txt"
    with store.atomic_path(final) as tmp:
        assert tmp.parent == final.parent and tmp.name != final.name and not final.exists()
        tmp.write_text("done")
    assert final.read_text() == "done" and os.listdir(final.parent) == ["out.txt"]
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(final.stat().st_mode) == 0o666 & ~umask
    with pytest.raises(RuntimeError):
        with store.atomic_path(tmp_path / "sub" / "other.txt") as tmp:
            tmp.write_text("half")
            raise RuntimeError("interrupted")
    assert os.listdir(final.parent) == ["out.txt"]
    with store.atomic_path(final) as tmp:  # replaces the old file whole
        tmp.write_text("new")
    assert final.read_text() == "new"


def test_a_write_that_fails_says_where_and_why(tmp_path):
    (tmp_path / "blocker").write_text("a file where a folder should be")
    with pytest.raises(OutputWriteError, match="cannot write .*blocker.*(free|unknown)"):
        store.write_netcdf(xr.Dataset({"x": ("i", np.arange(3.0))}), tmp_path / "blocker" / "f.nc")


def test_a_file_of_another_task_or_a_corrupted_one_is_refused(tmp_path):
    stats = _stats()
    path = tmp_path / "task-abc.nc"
    store.write_task(path, "abc", {}, stats, {})
    with pytest.raises(TaskFileInvalid, match="does not match 'xyz'"):
        store.read_task(path, "xyz")
    # one flipped byte at 80 places through the file: each read either refuses the file or (a byte
    # of padding, or of metadata nothing reads) returns exactly the statistics written; never others
    raw = path.read_bytes()
    refused = 0
    for k in np.linspace(0, len(raw) - 1, 80).astype(int):
        bad = tmp_path / f"task-bad{k}.nc"
        bad.write_bytes(raw[:k] + bytes([raw[k] ^ 0xFF]) + raw[k + 1:])
        try:
            _same(stats, store.read_task(bad, "abc"))
        except TaskFileInvalid:
            refused += 1
    assert refused >= 10, refused  # (21 of 80 here): the flips do reach checked data
    (tmp_path / "task-empty.nc").write_bytes(b"")
    with pytest.raises(TaskFileInvalid):
        store.read_task(tmp_path / "task-empty.nc", "abc")


def test_a_task_file_with_non_finite_weights_is_refused(tmp_path):
    stats = _stats()
    stats.mean_weight[1, 2] = np.inf
    path = tmp_path / "task-abc.nc"
    store.write_task(path, "abc", {}, stats, {})
    with pytest.raises(TaskFileInvalid, match="non-finite"):
        store.read_task(path, "abc")


def test_attributes_of_a_missing_or_foreign_file_are_none(tmp_path):
    assert store.read_attrs(tmp_path / "nothing.nc") is None
    (tmp_path / "text.nc").write_text("not netCDF")
    assert store.read_attrs(tmp_path / "text.nc") is None


def test_the_manifest_names_the_current_versions_task_files(tmp_path):
    store.write_manifest(tmp_path, "h1", ["task-b.nc", "task-a.nc"])
    assert store.read_manifest(tmp_path) == {"task-a.nc", "task-b.nc"}
    assert json.loads((tmp_path / store.MANIFEST).read_text()) == {"sweep_hash": "h1", "tasks": ["task-a.nc", "task-b.nc"]}
    assert store.read_manifest(tmp_path / "elsewhere") is None
    for garbage in ("{", "[]", '{"sweep_hash": "h"}', '{"tasks": 3}'):
        (tmp_path / store.MANIFEST).write_text(garbage)
        assert store.read_manifest(tmp_path) is None, garbage


def test_task_files_are_found_in_the_sweep_folder_or_its_tasks_folder(tmp_path):
    for name in ("task-b.nc", "task-a.nc", "exact-c.nc", "notes.txt"):
        (tmp_path / name).write_text("")
    assert [p.name for p in store.task_files(tmp_path)] == ["task-a.nc", "task-b.nc"]
    (tmp_path / "tasks").mkdir()
    (tmp_path / "tasks" / "task-z.nc").write_text("")
    assert [p.name for p in store.task_files(tmp_path)] == ["task-z.nc"]
    with pytest.raises(InputError, match="is not a folder"):
        store.task_files(tmp_path / "task-a.nc")


def test_a_task_file_read_for_the_user_must_carry_its_names_hash(tmp_path):
    stats = _stats()
    good = tmp_path / "task-abc.nc"
    store.write_task(good, "abcdef", {}, stats, {})
    assert store.read_task_file(good).attrs["task_hash"] == "abcdef"  # the name is a prefix of the hash
    other = tmp_path / "task-xyz.nc"
    store.write_task(other, "abcdef", {}, stats, {})
    with pytest.raises(InputError, match="does not match its name"):
        store.read_task_file(other)
    (tmp_path / "task-junk.nc").write_text("junk")
    with pytest.raises(InputError, match="unreadable task file"):
        store.read_task_file(tmp_path / "task-junk.nc")


def test_an_exact_moment_file_is_read_only_for_its_own_point(tmp_path):
    ds = xr.Dataset({"exact_mean_weight": ("depth", [1.0, 2.0]), "exact_saturation_weight": ((), 3.0)},
                    coords={"depth": [0, 5]}, attrs={"task_hash": "e1"})
    path = tmp_path / "exact-e1.nc"
    store.write_netcdf(ds, path)
    got = store.read_exact(path, "e1")
    assert set(got) == {"exact_mean_weight", "exact_saturation_weight", "depth"}
    np.testing.assert_array_equal(got["depth"], [0, 5])
    np.testing.assert_array_equal(got["exact_mean_weight"], [1.0, 2.0])
    with pytest.raises(TaskFileInvalid, match="does not match"):
        store.read_exact(path, "e2")
    (tmp_path / "exact-bad.nc").write_text("junk")
    with pytest.raises(TaskFileInvalid, match="unreadable exact-moment file"):
        store.read_exact(tmp_path / "exact-bad.nc", "e1")


def test_task_files_of_the_earlier_layout_still_read(tmp_path):
    """Before the dyadic sums' shapes moved to the ``sum_shapes`` attribute they were variables
    ``<name>_shape``: such a file reads back to the same statistics."""
    stats = _stats()
    ds = store.stats_to_dataset(stats, {"task_hash": "abc"})
    shapes = json.loads(ds.attrs.pop("sum_shapes"))
    for name, shape in shapes.items():
        ds[f"{name}_shape"] = (f"{name}_rank", np.array(shape, dtype=np.int64))
    _same(stats, store.dataset_to_stats(ds))


LAYOUT = {  # a task file's variables and their dimensions, as pipeline.dataset.open_tasks and users read them
    "window_layers": ("parity",), "site_updates": (), "realisation_weight": ("realisation", "depth"),
    "realisation_absorbed": ("realisation", "depth"), "realisation_residual": ("realisation", "depth"),
    "histogram": ("hist_bin",), "realisation_histogram": ("realisation", "hist_bin"),
    "realisation_profile": ("realisation", "parity", "site"), "realisation_mean_sq": ("realisation",),
    "profile_w_level": ("profile_w_node",), "profile_w_value": ("profile_w_node", "profile_w_dim0", "profile_w_dim1"),
    "window_w_value": ("window_w_node", "window_w_dim0", "window_w_dim1"),
}


def test_a_task_files_layout_is_the_documented_one(tmp_path):
    """Every variable over its named dimensions, each dimension with its index coordinate (the
    profile's depths over ``profile_index``), as a reader of the task files relies on."""
    stats = _stats()
    path = tmp_path / "task-abc.nc"
    store.write_task(path, "abc", {}, stats, {})
    ds = store.read_dataset(path)
    for name, dims in LAYOUT.items():
        assert ds[name].dims == dims, (name, ds[name].dims)
    assert ds["profile_depth"].dims == ("profile_index",)
    np.testing.assert_array_equal(ds["profile_depth"].values, stats.profile_depths)
    for dim in ("realisation", "parity", "depth", "hist_bin", "site"):
        assert dim in ds.coords, dim
    np.testing.assert_array_equal(ds["depth"].values, stats.depths)
    np.testing.assert_array_equal(ds["realisation"].values, stats.realisations)
    np.testing.assert_array_equal(ds["parity"].values, np.arange(stats.window_layers.size))
    np.testing.assert_array_equal(ds["site"].values, np.arange(stats.realisation_profile.shape[2]))


def test_the_stored_identity_is_the_same_text_whatever_the_order_of_its_keys(tmp_path):
    stats = _stats()
    store.write_task(tmp_path / "task-a.nc", "a", {"seed": 1, "L": 5, "point": ["chain"]}, stats, {})
    store.write_task(tmp_path / "task-b.nc", "b", {"point": ["chain"], "L": 5, "seed": 1}, stats, {})
    a, b = (store.read_attrs(tmp_path / n)["task_identity"] for n in ("task-a.nc", "task-b.nc"))
    assert a == b == '{"L": 5, "point": ["chain"], "seed": 1}'


def test_a_task_without_a_histogram_reads_back_without_one(tmp_path):
    """Statistics with no histogram at all (not even the two overflow bins) are stored without
    one and read back with an empty int64 histogram, and per-realisation counts of zero bins."""
    import dataclasses

    stats = _stats()
    R = stats.n_realisations
    bare = dataclasses.replace(stats, histogram=np.zeros(0, np.int64), realisation_histogram=np.zeros((R, 0), np.int64))
    path = tmp_path / "task-abc.nc"
    store.write_task(path, "abc", {}, bare, {})
    assert "histogram" not in store.read_dataset(path)
    back = store.read_task(path, "abc")
    _same(bare, back)
    assert back.histogram.dtype == np.int64 and back.realisation_histogram.shape == (R, 0)
    assert back.final_weights is None


def test_the_errors_say_what_was_found(tmp_path):
    """The refusal of another task's file names the hash it holds; an unreadable file's refusal
    names the error the library gave."""
    stats = _stats()
    path = tmp_path / "task-abc.nc"
    store.write_task(path, "abc", {}, stats, {})
    with pytest.raises(TaskFileInvalid, match="stored task hash 'abc' does not match 'xyz'"):
        store.read_task(path, "xyz")
    (tmp_path / "task-junk.nc").write_text("junk")
    for read in (lambda p: store.read_task(p, "abc"), lambda p: store.read_exact(p, "abc"), store.read_task_file):
        with pytest.raises((TaskFileInvalid, InputError), match=r"unreadable .*\((OSError|ValueError|FileNotFoundError)"):
            read(tmp_path / "task-junk.nc")


def test_a_file_without_a_hash_is_no_tasks_file_whatever_its_name(tmp_path):
    ds = xr.Dataset({"x": ("i", np.arange(3.0))})
    for name in ("task-.nc", "task-None.nc", "task-XXXX.nc"):
        store.write_netcdf(ds, tmp_path / name)
        with pytest.raises(InputError, match="does not match its name"):
            store.read_task_file(tmp_path / name)


def test_a_failed_write_reports_the_free_space_or_that_it_is_unknown(tmp_path, monkeypatch):
    from collections import namedtuple

    def full(self, *args, **kwargs):
        raise OSError("No space left on device")

    monkeypatch.setattr(xr.Dataset, "to_netcdf", full)
    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(store.shutil, "disk_usage", lambda p: usage(0, 0, 5 * 2**20))
    ds = xr.Dataset({"x": ("i", np.arange(3.0))})
    with pytest.raises(OutputWriteError, match=r"OSError: No space left on device \(5 MiB free there; a full disk"):
        store.write_netcdf(ds, tmp_path / "f.nc")

    def unknown(p):
        raise OSError("gone")

    monkeypatch.setattr(store.shutil, "disk_usage", unknown)
    with pytest.raises(OutputWriteError, match=r"\(free space unknown; a full disk"):
        store.write_netcdf(ds, tmp_path / "f.nc")
    assert os.listdir(tmp_path) == []  # and nothing left behind


def test_a_write_on_a_dask_worker_does_not_go_through_the_scheduler(tmp_path, monkeypatch):
    """With a distributed client as the default scheduler (as on a worker), a write still runs on
    the synchronous scheduler: xarray then takes a local lock, not a cluster-wide one held through
    the scheduler, so a task's write does not depend on the scheduler staying up."""
    import dask
    import dask.local
    from dask.base import get_scheduler
    from distributed import Client

    seen = []
    real = xr.Dataset.to_netcdf

    def spy(self, *args, **kwargs):
        seen.append(get_scheduler())
        return real(self, *args, **kwargs)

    monkeypatch.setattr(xr.Dataset, "to_netcdf", spy)
    with Client(processes=False, n_workers=1, threads_per_worker=1, dashboard_address=None):
        assert get_scheduler() is not dask.local.get_sync  # the client is the default here
        store.write_netcdf(xr.Dataset({"x": ("i", np.arange(3.0))}), tmp_path / "f.nc")
    assert seen == [dask.local.get_sync]
