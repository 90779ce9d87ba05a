"""The smoke sweep's report end to end, and the page in a real browser."""

import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from pipeline.analysis.scenes import analyse
import pipeline
from pipeline.store import write_netcdf

ROOT = Path(__file__).parents[2]
SCENES = ["fig1_mean_weight", "fig2_profile", "fig3_transient", "fig4_fluctuations", "fig5_distribution", "table_scaling"]


class _Collect(HTMLParser):
    def __init__(self):
        super().__init__()
        self.imgs, self.ids, self.stack = [], set(), []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            self.imgs.append(a["src"])
        if "id" in a:
            self.ids.add(a["id"])


@pytest.fixture(scope="module")
def smoke_report(tmp_path_factory):
    """The smoke sweep built in memory, in this process (no Dask), its dataset file and report."""
    tmp = tmp_path_factory.mktemp("smoke")
    ds = pipeline.run_sweep(ROOT / "sweeps" / "smoke.yaml")
    write_netcdf(ds, tmp / "data" / "smoke" / "dataset.nc")
    pipeline.report(ds, tmp / "report")
    return tmp


def test_smoke_report_has_every_figure_and_parses(smoke_report):
    rep = smoke_report / "report"
    html = (rep / "index.html").read_text()
    p = _Collect()
    p.feed(html)
    p.close()
    for s in SCENES:
        assert s in p.ids
        if s != "table_scaling":
            assert (rep / f"{s}.png").stat().st_size > 10_000 and (rep / f"{s}.svg").exists()
            assert f"{s}.png" in p.imgs
    for src in p.imgs:
        assert (rep / src).exists()
    assert (rep / "tables.csv").exists() and (rep / "table_scaling_per_L.csv").exists()
    assert "git_commit" in html and "sweep_yaml" not in html.split("Provenance")[0]


def test_smoke_physics_is_consistent_with_theory(smoke_report):
    """The smoke sizes are small, but b, c and zeta are within 4 of their errors of theory."""
    import xarray as xr

    ds = xr.open_dataset(smoke_report / "data" / "smoke" / "dataset.nc").load()
    rows = {r.quantity: r for s in analyse(ds) for r in s.rows}
    for q in ("b (all L, collapse)", "c (all L, collapse)", "zeta (collapse)"):
        assert abs(rows[q].deviation) < 4, (q, rows[q])


def test_partial_dataset_reports_missing_scene(smoke_report, tmp_path):
    import xarray as xr

    from pipeline.reporting import make_report

    ds = xr.open_dataset(smoke_report / "data" / "smoke" / "dataset.nc").load()
    ds = ds.drop_vars(["pdf", "pdf_se", "histogram_counts", "histogram_outside"])
    ds.to_netcdf(tmp_path / "partial.nc")
    index = make_report(tmp_path / "partial.nc", tmp_path / "rep")
    html = index.read_text()
    assert "No result: no histogram in this dataset" in html
    assert (tmp_path / "rep" / "fig2_profile.png").exists()


def _chromium():
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


@pytest.mark.browser
def test_report_renders_in_headless_chromium(smoke_report, tmp_path):
    browser = _chromium()
    if browser is None:
        pytest.skip("Chromium is not installed (Debian package 'chromium'; .ci/run installs it)")
    rep = smoke_report / "report"
    # a copy of the page with a probe that lists images that failed to load
    probe = (rep / "index.html").read_text().replace(
        "</body>", "<script>window.addEventListener('load',()=>{const bad=[...document.images]"
        ".filter(i=>!(i.complete&&i.naturalWidth>0)).length;document.body.insertAdjacentHTML('beforeend',"
        "`<div id=probe>images=${document.images.length} broken=${bad}</div>`)});</script></body>")
    (rep / "probe.html").write_text(probe)
    flags = [browser, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=10000"]
    dom = subprocess.run(flags + ["--dump-dom", (rep / "probe.html").as_uri()], capture_output=True,
                         text=True, timeout=120).stdout
    m = re.search(r"images=(\d+) broken=(\d+)", dom)
    assert m, dom[-2000:]
    assert int(m.group(1)) >= 5 and int(m.group(2)) == 0
    shot = tmp_path / "shot.png"
    subprocess.run(flags + ["--window-size=1200,2000", f"--screenshot={shot}", (rep / "index.html").as_uri()],
                   capture_output=True, timeout=120)
    import matplotlib.image as mpimg

    img = mpimg.imread(shot)
    assert img.shape[0] > 500 and np.std(img[..., :3]) > 0.05  # not blank


def test_the_report_tables_hold_the_scene_results(smoke_report):
    """tables.csv is the analysis, number for number (value, error, exact prediction,
    deviation, flag), and the HTML shows every row and every scene's figure."""
    import csv

    import xarray as xr

    from pipeline.analysis.table import scene_results

    ds = xr.open_dataset(smoke_report / "data" / "smoke" / "dataset.nc").load()
    results = scene_results(ds)  # the scenes' rows and each point's stationary estimates
    with open(smoke_report / "report" / "tables.csv") as f:
        rows = list(csv.DictReader(f))
    expected = [(s.name, r) for s in results for r in s.rows]
    assert len(rows) == len(expected) > 20

    def num(text):
        return float(text) if text not in ("", "None") else None

    for got, (scene, r) in zip(rows, expected):
        assert got["scene"] == scene and got["label"] == r.quantity and got["quantity"] == r.key
        assert (got["lattice"], got["boundary"], got["q_dist"], float(got["w0"])) == r.family
        for col, want in (("value", r.value), ("error", r.error), ("exact", r.prediction),
                          ("deviation_sigma", r.deviation)):
            g = num(got[col])
            if want is None or (isinstance(want, float) and not np.isfinite(want)):
                assert g is None or not np.isfinite(g), (scene, r.quantity, col, got[col])
            else:
                assert g is not None and np.isclose(g, want, rtol=1e-9, atol=1e-12), (scene, r.quantity, col, g, want)
        assert got["flagged"] == str(r.flagged)
    html = (smoke_report / "report" / "index.html").read_text()
    import html as html_mod

    for scene, r in expected:
        assert html_mod.escape(r.quantity) in html, r.quantity


def test_an_unchanged_report_is_not_rebuilt_and_unchanged_figures_are_not_redrawn(tmp_path, monkeypatch):
    import xarray as xr

    from pipeline.reporting import build, is_current, make_report

    ds = pipeline.run_sweep(ROOT / "tests" / "data" / "tiny.yaml")
    out = tmp_path / "rep"
    make_report(ds, out)
    assert is_current(ds, out)
    stamps = {f.name: f.stat().st_mtime_ns for f in out.iterdir()}
    # the same dataset, read back from its file: the same content, nothing rewritten
    write_netcdf(ds, tmp_path / "dataset.nc")
    with xr.open_dataset(tmp_path / "dataset.nc") as back:
        make_report(back.load(), out)
    assert {f.name: f.stat().st_mtime_ns for f in out.iterdir()} == stamps
    # one number changed: the report is rebuilt, but only the figures drawn from it are redrawn
    changed = ds.copy(deep=True)
    changed["pdf"][...] = changed["pdf"] * 1.5
    assert not is_current(changed, out)
    drawn = []
    original = build.draw_panels
    monkeypatch.setattr(build, "draw_panels", lambda panels, stem, metadata=None:
                        drawn.append(stem.name) or original(panels, stem, metadata=metadata))
    make_report(changed, out)
    assert drawn == ["fig5_distribution"]
    assert (out / "index.html").stat().st_mtime_ns > stamps["index.html"] and is_current(changed, out)
    # an interrupted rebuild never passes for current, not even for the data it replaced
    def broken(panels, stem, metadata=None):
        raise KeyboardInterrupt

    monkeypatch.setattr(build, "draw_panels", broken)
    with pytest.raises(KeyboardInterrupt):
        make_report(ds, out)
    assert not is_current(changed, out) and not is_current(ds, out)


def test_a_rebuilt_report_with_every_figure_current_redraws_none_in_drawing_processes(tmp_path):
    """With drawing processes (``jobs=2``, started before the analysis), a report rebuilt for a
    change that no figure shows (a line of the dataset's history) stops them unused and redraws
    nothing; the page is current for the changed dataset."""
    from pipeline.reporting import is_current, make_report

    ds = pipeline.run_sweep(ROOT / "tests" / "data" / "tiny.yaml")
    out = tmp_path / "rep"
    make_report(ds, out, jobs=2)
    figures = {f.name: f.stat().st_mtime_ns for f in out.iterdir() if f.suffix in (".png", ".svg")}
    assert figures
    changed = ds.copy()
    changed.attrs["history"] = ds.attrs["history"] + "\n2026-12-24T00:00:00+00:00: a later command"
    assert not is_current(changed, out)
    make_report(changed, out, jobs=2)
    assert {f.name: f.stat().st_mtime_ns for f in out.iterdir() if f.suffix in (".png", ".svg")} == figures
    assert is_current(changed, out)


def test_a_figure_digest_changes_with_its_data_only():
    from pipeline.analysis.scenes import Curve
    from pipeline.reporting.figures import panels_digest

    def panel(y):
        return [{"title": "t", "xlabel": "x", "ylabel": "y", "curves": [Curve("c", np.arange(3.0), y, L=8)]}]

    a = panels_digest(panel(np.array([1.0, 2.0, 3.0])))
    assert a == panels_digest(panel(np.array([1.0, 2.0, 3.0])))
    assert a != panels_digest(panel(np.array([1.0, 2.0, 3.0 + 1e-12])))  # same labels, other data


def test_figures_drawn_in_parallel_are_the_figures_drawn_in_turn(smoke_report, tmp_path):
    """``make_report(..., jobs=2)`` (what the command line does) forks processes to draw the
    figures: the same files, the same PNG bytes and the same page as drawing them in turn."""
    import xarray as xr

    from pipeline.reporting import make_report

    with xr.open_dataset(smoke_report / "data" / "smoke" / "dataset.nc") as ds:
        ds = ds.load()
    make_report(ds, tmp_path / "one", jobs=1)
    make_report(ds, tmp_path / "two", jobs=2)
    one, two = (sorted(f.name for f in (tmp_path / d).iterdir()) for d in ("one", "two"))
    assert one == two and sum(n.endswith(".png") for n in one) >= 5
    stamp = re.compile(rb"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\+00:00")  # when the page was made
    for name in one:
        if name.endswith((".png", ".html", ".csv")):
            a, b = ((tmp_path / d / name).read_bytes() for d in ("one", "two"))
            assert stamp.sub(b"", a) == stamp.sub(b"", b), name


def test_every_report_file_says_where_it_came_from(smoke_report):
    """Provenance in every output file: each figure (PNG text chunks, SVG Dublin Core) names its
    scene, the sweep file's version and the code that computed and drew it; each CSV has a W3C
    CSV-on-the-Web sidecar that describes every column and names the dataset it was made from."""
    import json

    import xarray as xr
    from PIL import Image

    rep = smoke_report / "report"
    with xr.open_dataset(smoke_report / "data" / "smoke" / "dataset.nc") as ds:
        attrs = dict(ds.attrs)
    state = json.loads((rep / "report_inputs.json").read_text())
    for scene in SCENES[:5]:
        info = Image.open(rep / f"{scene}.png").info
        assert info["Title"].startswith(f"{scene}: ")
        for part in (f"sweep smoke (sweep file hash {attrs['sweep_hash']})", f"at git {attrs['git_commit']}",
                     "drawn by qmodel-pipeline"):
            assert part in info["Description"]
        svg = (rep / f"{scene}.svg").read_text()
        assert f"<dc:title>{scene}: " in svg and attrs["sweep_hash"] in svg
    for table in ("tables.csv", "table_scaling_per_L.csv"):
        meta = json.loads((rep / f"{table}-metadata.json").read_text())
        assert meta["@context"] == "http://www.w3.org/ns/csvw" and meta["url"] == table
        header = (rep / table).read_text().splitlines()[0].split(",")
        assert [c["name"] for c in meta["tableSchema"]["columns"]] == header
        assert all(c["dc:description"] for c in meta["tableSchema"]["columns"])
        assert state["inputs"]["dataset"] in meta["prov:wasDerivedFrom"]
        assert f"{table}-metadata.json" in state["files"]
    page = (rep / "index.html").read_text()
    assert state["inputs"]["dataset"] in page and "tables.csv-metadata.json" in page


def test_figures_of_another_sweep_version_are_redrawn_to_say_so(tmp_path, monkeypatch):
    """A figure's files record the sweep file's version: the same curves from another version of
    the sweep are redrawn, so that the file never names the version it was not made from."""
    from pipeline.reporting import build
    from pipeline.reporting.build import make_report

    ds = pipeline.run_sweep(ROOT / "tests" / "data" / "tiny.yaml")
    make_report(ds, tmp_path)
    other = ds.copy()
    other.attrs = {**ds.attrs, "sweep_hash": "0" * 32}
    drawn = []
    original = build.draw_panels
    monkeypatch.setattr(build, "draw_panels", lambda panels, stem, metadata=None:
                        drawn.append(stem.name) or original(panels, stem, metadata=metadata))
    make_report(other, tmp_path)
    assert drawn and all("0" * 32 in open(tmp_path / f"{n}.svg").read() for n in drawn)
    assert sorted(drawn) == sorted(p.stem for p in tmp_path.glob("*.png"))
