"""The dataset as a product: a tidy per-point view, sweeps that combine, index coordinates on
every dimension, strings as char arrays, files readable by colleagues, and the README's
loading recipe executed as written."""

import os
import re
import stat
import subprocess
import sys
from pathlib import Path

import netCDF4
import numpy as np
import pytest
import xarray as xr
import yaml

import pipeline
from pipeline.dataset import combine, point
from pipeline.errors import InputError
from pipeline.plan import plan_sweep
from pipeline.run import run_in_memory
from pipeline.spec import load_sweep, parse_sweep
from pipeline.store import write_netcdf

ROOT = Path(__file__).parents[1]
TINY = ROOT / "tests" / "data" / "tiny.yaml"


@pytest.fixture(scope="module")
def tiny():
    return run_in_memory(plan_sweep(load_sweep(TINY)[0]))


@pytest.fixture(scope="module")
def other():
    """Another sweep: other sizes, another depth schedule, more realisations."""
    d = yaml.safe_load(TINY.read_text())
    d.update(name="other", axes={"lattice": ["chain"], "L": [12, 16], "boundary": ["absorbing"]},
             realisations=96, depths={"max": 2, "unit": "L2", "points": 9})
    return run_in_memory(plan_sweep(parse_sweep(d)))


def test_point_view_indexes_depth_and_trims_the_padding(tiny):
    p = point(tiny, L=8, boundary="absorbing")
    assert p.depth.dims == ("depth",) and np.all(np.diff(p.depth.values) > 0)
    t = int(p.depth[3])
    assert float(p.mean_weight.sel(depth=t)) == float(p.mean_weight[3])
    assert np.isfinite(p.mean_weight.interp(depth=t + 0.5)).all()
    R = int(p.n_realisations)
    assert p.sizes["realisation"] == R and np.isfinite(p.realisation_weight).all()
    se = p.realisation_weight.std("realisation", ddof=1) / np.sqrt(R)
    np.testing.assert_allclose(se, p.mean_weight_se, rtol=1e-10)
    # both parities as one profile, sorted by position, no padding
    x = p.scaled_position.values
    assert p.profile.dims == ("bead",) and np.all(np.diff(x) >= 0) and np.isfinite(p.profile).all()
    lat = pipeline.exact("chain", 8)
    assert p.sizes["bead"] == sum(np.isfinite(lat.profile.values).sum(axis=1))
    import matplotlib

    matplotlib.use("Agg")
    p.profile.plot(x="scaled_position")
    p.mean_weight.plot(x="depth")


def test_point_view_of_a_periodic_point_says_what_was_not_computed(tiny):
    q = point(tiny, L=8, boundary="periodic")
    assert "mean_weight" not in q and "periodic" in q.attrs["not_computed"]
    assert np.isfinite(q.pdf).all() and int(q.n_realisations) == 70
    with pytest.raises(InputError, match="boundary: give one of"):
        point(tiny, L=8)
    with pytest.raises(InputError, match="L = 9"):
        point(tiny, L=9, boundary="absorbing")


def test_every_dimension_has_an_index_and_sweeps_combine(tiny, other):
    for ds in (tiny, other):
        assert set(ds.dims) <= set(ds.coords), set(ds.dims) - set(ds.coords)
    both = combine([tiny, other])
    assert list(both.sweep.values) == ["tiny", "other"]
    assert sorted(both.L.values) == [8, 12, 16]
    for name, ds in (("tiny", tiny), ("other", other)):
        for L in ds.L.values:
            a = point(ds, L=int(L), boundary="absorbing")
            b = point(both.sel(sweep=name), L=int(L), boundary="absorbing")
            np.testing.assert_array_equal(a.mean_weight.values, b.mean_weight.values)
            np.testing.assert_array_equal(a.realisation_weight.values, b.realisation_weight.values)
        assert str(both.sweep_hash.sel(sweep=name).values) == ds.attrs["sweep_hash"]
        assert str(both.sweep_yaml.sel(sweep=name).values) == ds.attrs.get("sweep_yaml", "")
    assert int(both.sel(sweep="tiny", L=16, boundary="absorbing").squeeze().n_realisations.fillna(0)) == 0


def test_files_hold_strings_as_char_arrays_and_respect_the_umask(tmp_path, tiny):
    path = tmp_path / "d.nc"
    old = os.umask(0o022)
    try:
        write_netcdf(tiny, path)
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644
    with netCDF4.Dataset(path) as nc:
        kinds = {name: v.dtype for name, v in nc.variables.items()}
    assert kinds["scene_method"] == np.dtype("S1") and kinds["lattice"] == np.dtype("S1"), kinds
    assert not any(k is str for k in kinds.values())  # no variable-length strings
    back = xr.open_dataset(path).load()
    xr.testing.assert_equal(back, tiny)
    assert back.attrs["seed"] == 7 and isinstance(tiny.attrs["seed"], int)
    assert all(k.count("/") == 4 for k in __import__("json").loads(tiny.attrs["scenes"]))  # every axis
    # the open -> write a copy -> reopen both sequence that crashed with vlen strings
    code = (f"import xarray as xr\nds = xr.open_dataset({str(path)!r})\nds.to_netcdf({str(tmp_path / 'c.nc')!r})\n"
            f"c = xr.open_dataset({str(tmp_path / 'c.nc')!r}); c.load()\nd = xr.open_dataset({str(path)!r}); d.load()\n"
            "c.close(); d.close(); ds.close()\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr


def test_the_readme_loading_recipe_runs_as_written(tmp_path, monkeypatch):
    pipeline.run_sweep("smoke", out=tmp_path / "data", scheduler="sync")  # dataset.nc and task files
    text = (ROOT / "README.md").read_text()
    section = text.split("### Loading the data", 1)[1].split("\n## ", 1)[0]
    (code,) = re.findall(r"```python\n(.*?)```", section, re.S)
    import matplotlib

    matplotlib.use("Agg")
    monkeypatch.chdir(tmp_path)
    scope = {}
    exec(compile(code, "README.md", "exec"), scope)
    np.testing.assert_allclose(scope["se"], scope["p"].mean_weight_se, rtol=1e-10)
    np.testing.assert_array_equal(scope["rt_p"].realisation_weight, scope["p"].realisation_weight)


def _units_of(ds):
    return {name: v.attrs.get("units") for name, v in ds.variables.items()}


def test_every_number_has_units_that_parse_and_dimensions_that_check(tiny):
    import pint_xarray  # noqa: F401  (registers the .pint accessor)

    from pipeline.units import registry

    ureg = registry()
    exact = pipeline.exact("chain", 8)
    sim = pipeline.simulate("chain", 8, realisations=4, depths=[0, 5])
    for ds in (tiny, exact, sim):
        for name, u in _units_of(ds).items():
            v = ds[name]
            if v.dtype.kind in "fiu" and name not in ds.dims or name in ("depth", "L", "w0"):
                assert u is not None, f"{name} has no units"
            if u is not None:
                ureg.parse_units(u)  # raises on a unit pint does not know
        ds.pint.quantify(unit_registry=ureg)
    q = tiny.pint.quantify(unit_registry=ureg)
    w = ureg.parse_units("weight_unit")
    assert q.mean_weight.pint.units == w == q.w0.pint.units  # absolute weights: w0's unit
    assert q.weight_variance.pint.units == w**2 and q.local_variance.pint.units == w**2
    assert (q.v_scale * q.mean_weight).pint.units.dimensionless
    assert (q.depth.pint.units, q.position.pint.units) == (ureg.layer, ureg.bead_spacing)
    assert q.continuum_gamma.pint.units == ureg.bead_spacing**2 / ureg.layer
    # and the weights are absolute, in w0's unit: w0 = 2 doubles every weight, exactly
    sim2 = pipeline.simulate("chain", 8, realisations=4, depths=[0, 5], w0=2.0)
    np.testing.assert_array_equal(sim2.realisation_weight, 2 * sim.realisation_weight)
    assert "Conventions" not in tiny.attrs  # the model's units are not UDUNITS: no CF claim


TINY_BLOCKS = {**yaml.safe_load(TINY.read_text()), "task_seconds": 1e-9}  # blocks of 32 realisations


@pytest.fixture(scope="module")
def on_disk(tmp_path_factory):
    """tiny (3 blocks of realisations per point: 32 + 32 + 6) and "other" written to disk."""
    out = tmp_path_factory.mktemp("data")
    a = pipeline.run_sweep(TINY_BLOCKS, out=out, scheduler="sync")
    d = yaml.safe_load(TINY.read_text())
    d.update(name="other", axes={"lattice": ["chain"], "L": [12, 16], "boundary": ["absorbing"]},
             realisations=40, depths={"max": 2, "unit": "L2", "points": 9})
    b = pipeline.run_sweep(d, out=out, scheduler="sync")
    return out, a, b


def test_open_tasks_returns_every_realisation_of_a_multi_block_sweep(on_disk):
    out, ds, _ = on_disk
    files = sorted((out / "tiny" / "tasks").glob("*.nc"))
    assert len(files) == 4 * 3  # four points, three blocks each
    for f in files:  # no zero-length dimension in a task file (they broke open_mfdataset)
        with netCDF4.Dataset(f) as nc:
            assert all(len(d) > 0 for d in nc.dimensions.values()), f
    rt = pipeline.open_tasks(out / "tiny")
    assert int(rt.n_realisations.max()) == 70 == rt.sizes["realisation"]
    for b in ("periodic", "absorbing"):
        for L in (8, 12):
            p, q = point(rt, L=L, boundary=b), point(ds, L=L, boundary=b)
            np.testing.assert_array_equal(p.realisation_number, np.arange(70))
            np.testing.assert_array_equal(p.realisation_histogram, q.realisation_histogram)
            if b == "absorbing":  # the very numbers of the dataset, realisation by realisation
                np.testing.assert_array_equal(p.depth, q.depth)
                np.testing.assert_array_equal(p.realisation_weight, q.realisation_weight)
                # A_r(t), which no analysis reads, is in the task files, not in dataset.nc (keep: auto)
                assert "realisation_absorbed" in p and "realisation_absorbed" not in q
    np.testing.assert_array_equal(rt.v_edge, ds.v_edge)
    assert "units" in rt.realisation_weight.attrs and rt.attrs["task_files"] == 12


def test_open_tasks_of_two_sweeps_combine_and_versions_are_not_mixed(on_disk, tmp_path):
    import shutil

    out, ds_a, ds_b = on_disk
    a, b = pipeline.open_tasks(out / "tiny"), pipeline.open_tasks(out / "other" / "tasks")
    both = combine([a, b])
    assert sorted(both.L.values) == [8, 12, 16] and both.sizes["sweep"] == 2
    p, q = point(b, L=16), point(ds_b, L=16)
    assert p.sizes["realisation"] == 40
    np.testing.assert_array_equal(p.realisation_weight, q.realisation_weight)
    # L = 12 in both sweeps, other depth schedules: both kept, each on its own depths
    for k, ds in enumerate((ds_a, ds_b)):
        t = both.depth.sel(L=12, boundary="absorbing").isel(sweep=k)
        np.testing.assert_array_equal(t.squeeze().dropna("depth_index"), point(ds, L=12, boundary="absorbing").depth)
    # tasks of two versions of a point in one folder: refused, unless the spec picks one
    mixed = tmp_path / "mixed"
    shutil.copytree(out / "tiny" / "tasks", mixed)
    for f in (out / "other" / "tasks").glob("*.nc"):
        shutil.copy(f, mixed)
    with pytest.raises(InputError, match="chain/12/absorbing.*versions"):
        pipeline.open_tasks(mixed, every_version=True)
    assert pipeline.open_tasks(mixed).attrs["task_files"] == 12  # the folder's current version (its manifest)
    picked = pipeline.open_tasks(mixed, spec=TINY_BLOCKS)
    assert picked.attrs["task_files"] == 12
    (mixed / "current.json").unlink()  # a folder without a manifest (older code): every file
    with pytest.raises(InputError, match="chain/12/absorbing.*versions"):
        pipeline.open_tasks(mixed)
    # a file renamed to another task's name is refused
    f = sorted(mixed.glob("task-*.nc"))
    f[0].replace(mixed / ("task-" + "0" * 32 + ".nc"))
    with pytest.raises(InputError, match="does not match its name"):
        pipeline.open_tasks(mixed, every_version=True)


def test_open_tasks_of_an_unfinished_sweep_packs_what_is_there(on_disk, tmp_path):
    import shutil

    out, _, _ = on_disk
    part = tmp_path / "part"
    shutil.copytree(out / "tiny" / "tasks", part)
    first = next(t for t in plan_sweep(parse_sweep(TINY_BLOCKS)).tasks
                 if t.start == 0 and t.point.L == 8 and t.point.is_absorbing)
    (part / first.filename).unlink()  # realisations 0-31 of one point never ran
    p = point(pipeline.open_tasks(part), L=8, boundary="absorbing")
    np.testing.assert_array_equal(p.realisation_number, np.arange(32, 70))
    assert p.sizes["realisation"] == 38 and np.isfinite(p.realisation_weight).all()


def test_the_dataset_says_which_top_layer_each_point_s_monte_carlo_started_from():
    """``initial_layer``: ``stationary_mean`` where the planner started the window-only Monte
    Carlo at the exact stationary mean (absorbing walls), ``empty`` (the paper) elsewhere; the
    window profile from that start equals the exact stationary profile (z < 4.5, max over sites)."""
    from pipeline.analysis.scenes.points import PointData

    d = yaml.safe_load(TINY.read_text())
    d.update(realisations=256, window={"start": "auto", "length": 1, "unit": "L2", "points": 6},
             scenes={"fig2_profile": {"method": "monte_carlo"}, "fig5_distribution": {"method": "monte_carlo"}})
    ds = run_in_memory(plan_sweep(parse_sweep(d)))
    for L in (8, 12):
        for b, want in (("absorbing", "stationary_mean"), ("periodic", "empty")):
            p = ds.sel(lattice="chain", L=L, boundary=b, q_dist="uniform", w0=1.0)
            assert str(p.initial_layer.values) == want
            assert PointData("chain", L, b, "uniform", 1.0, p).initial == want
        p = ds.sel(lattice="chain", L=L, boundary="absorbing", q_dist="uniform", w0=1.0)
        z = (p.profile.values - p.exact_profile.values) / p.profile_se.values
        assert np.nanmax(np.abs(z)) < 4.5 and np.isfinite(z).sum() == 2 * L
    assert "initial_layer" in ds and ds.initial_layer.attrs["long_name"].startswith("top layer")


def test_keep_realisations_chooses_the_per_realisation_arrays_of_dataset_nc():
    """``keep.realisations``: auto (the default) stores the per-realisation arrays the analyses
    read and leaves A_r(t) in the task files; true stores them all, the same numbers; false
    stores none and is refused, naming the key and the scenes, where a Monte Carlo scene needs
    them. A sweep file that does not name ``keep`` keeps its sweep hash."""
    from pipeline.dataset import REALISATION_ARRAYS
    from pipeline.errors import PlanError
    from pipeline.spec import sweep_hash

    d = yaml.safe_load(TINY.read_text())
    d["axes"]["boundary"] = ["absorbing"]
    d["axes"]["L"] = [8]
    auto = pipeline.run_sweep(d)
    assert auto.attrs["keep_realisations"] == "auto"
    assert "realisation_absorbed" not in auto
    assert {"realisation_weight", "realisation_histogram", "realisation_profile", "realisation_mean_sq"} <= set(auto)
    every = pipeline.run_sweep({**d, "keep": {"realisations": True}})
    assert set(REALISATION_ARRAYS) <= set(every) and every.attrs["keep_realisations"] == "true"
    for name in set(REALISATION_ARRAYS) - {"realisation_absorbed"}:
        np.testing.assert_array_equal(every[name].values, auto[name].values)
    with pytest.raises(PlanError, match=r"keep.realisations: false, but chain L = 8 absorbing runs fig1_mean_weight"):
        pipeline.run_sweep({**d, "keep": {"realisations": False}})
    exact = {**d, "keep": {"realisations": False},
             "scenes": {"fig1_mean_weight": {"method": "exact"}, "fig4_fluctuations": {"method": "exact"}}}
    none = pipeline.run_sweep(exact)
    assert not set(REALISATION_ARRAYS) & set(none) and none.attrs["keep_realisations"] == "false"
    plain, named = parse_sweep(d), parse_sweep({**d, "keep": {"realisations": "auto"}})
    assert sweep_hash(plain) == sweep_hash(named) != sweep_hash(parse_sweep({**d, "keep": {"realisations": True}}))


@pytest.mark.parametrize("keep, says", [
    ({"realisations": "maybe"}, r"keep\.realisations.*got 'maybe'"),
    ({"realisations": 3}, r"keep\.realisations.*got 3"),
    ({"realisation": True}, r"keep\.realisation: unknown key 'realisation'; did you mean 'realisations'\?"),
    ("all", r"keep: Input should be a valid dictionary"),
])
def test_a_bad_keep_is_refused_naming_the_field(keep, says):
    from pipeline.errors import SpecError

    with pytest.raises(SpecError, match=says):
        parse_sweep({**yaml.safe_load(TINY.read_text()), "keep": keep})


def test_the_content_digest_is_the_numbers_not_the_file(tmp_path, tiny):
    """The same dataset in memory and read back from its file has one digest (strings come back as
    bytes, integer attributes as numpy integers); any changed value, attribute or name changes it."""
    from pipeline.dataset import content_digest

    path = tmp_path / "d.nc"
    write_netcdf(tiny, path)
    back = xr.load_dataset(path)
    d = content_digest(tiny)
    assert len(d) == 64 and content_digest(back) == d
    changed = tiny.copy(deep=True)
    name = next(v for v in tiny.data_vars if tiny[v].dtype.kind == "f" and tiny[v].size)
    flat = changed[name].values.reshape(-1)
    k = int(np.flatnonzero(np.isfinite(flat))[0])
    flat[k] += 1e-12 * max(abs(flat[k]), 1.0)
    assert content_digest(changed) != d
    assert content_digest(tiny.assign_attrs(extra=1)) != d
    v = tiny.copy()
    v[name].attrs = {**v[name].attrs, "units": "something else"}
    assert content_digest(v) != d
    assert content_digest(tiny.rename({name: name + "_x"})) != d
    assert content_digest(tiny.assign_attrs(n=np.int64(7))) == content_digest(tiny.assign_attrs(n=7))


def test_values_from_a_file_are_shown_short_and_inert():
    from pipeline.dataset import _shown

    assert _shown("abc") == "'abc'"
    assert _shown(np.arange(3)) == "[0, 1, 2]" and _shown(np.int64(4)) == "4"
    long = _shown("x" * 100)
    assert len(long) == 60 and long.endswith("...") and long.startswith("'xxx")
    assert len(_shown("x" * 57)) == 59 and not _shown("x" * 57).endswith("...")  # 'x...x' fits in 60
    assert "\x1b" not in _shown("\x1b[2Jboom") and "\n" not in _shown("a\nb")


def test_load_dataset_refuses_what_is_not_this_sweeps_dataset(tmp_path, tiny):
    """A folder, a text file, a netCDF file that is no sweep dataset, another sweep version: each a
    one-line InputError naming the file and the reason; the dataset itself loads unchanged."""
    from pipeline.dataset import load_dataset

    path = tmp_path / "dataset.nc"
    write_netcdf(tiny, path)
    good = load_dataset(path, tiny.attrs["sweep_hash"])
    xr.testing.assert_identical(good, xr.load_dataset(path))
    with pytest.raises(InputError, match="made from another version of sweep .*rerun the sweep"):
        load_dataset(path, "0" * 16)
    (tmp_path / "text.nc").write_text("hello")
    with pytest.raises(InputError, match=r"text.nc: not a netCDF dataset"):
        load_dataset(tmp_path / "text.nc")
    write_netcdf(xr.Dataset({"x": ("i", np.arange(3.0))}), tmp_path / "other.nc")
    with pytest.raises(InputError, match=r"other.nc: not a q-model sweep dataset \(missing"):
        load_dataset(tmp_path / "other.nc")
    with pytest.raises(InputError):
        load_dataset(tmp_path)
    hdf = tmp_path / "fake.nc"
    hdf.write_bytes(b"\x89HDF\r\n\x1a\n" + b"\0" * 100)  # the signature, then nothing
    with pytest.raises(InputError, match=r"fake.nc: not a readable netCDF dataset \(\w+"):
        load_dataset(hdf)


def test_one_sweep_of_a_combined_dataset_gets_its_own_attributes_back(tiny, other):
    both = combine([tiny, other])
    with pytest.raises(InputError, match="combines 2 sweeps; give one of"):
        point(both, L=8)
    with pytest.raises(InputError, match=r"sweep = 'nope' is not in this dataset"):
        point(both, L=8, sweep="nope")
    p = point(both, L=8, boundary="absorbing", sweep=tiny.attrs["sweep_name"])
    assert p.attrs["sweep_hash"] == tiny.attrs["sweep_hash"] and p.attrs["schema_version"] == tiny.attrs["schema_version"]
    assert isinstance(p.attrs["schema_version"], int)
    assert not [v for v in p.variables if str(v).startswith("sweep_")]
