"""Every command refuses bad input the same way (issue: reliability, second round): exit status
2, one ``error:`` line naming the option or file and the value, no traceback, nothing written.
Property-based over argument lists and file contents; the exit statuses are those of
:mod:`pipeline.errors`."""

import codecs
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pipeline.cli import main
from pipeline.errors import ExitStatus
from pipeline.run import run_in_memory
from pipeline.plan import plan_sweep
from pipeline.spec import load_sweep

ROOT = Path(__file__).parents[2]
TINY = ROOT / "tests" / "data" / "tiny.yaml"
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def _run(argv, capsys):
    """``python -m pipeline ARGV`` in this process: (status, stderr)."""
    try:
        rc = main([str(a) for a in argv])
    except SystemExit as e:  # argparse's own refusals (unknown option, wrong type): status 2
        rc = e.code
    return rc, capsys.readouterr().err


def _refused(rc, err, *fragments):
    assert rc == ExitStatus.INVALID, (rc, err)
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert lines and lines[-1].startswith(("error:", "python -m pipeline")) or "error:" in err, err
    for f in fragments:
        assert f in err, (f, err)


# --- exact: every numeric option validated ----------------------------------------------------

EXACT_BAD = [
    (["--L", "20", "--w0", "nan"], "--w0 must be finite and > 0"),
    (["--L", "20", "--w0", "-1"], "--w0 must be finite and > 0"),
    (["--L", "20", "--w0", "inf"], "--w0"),
    (["--L", "0"], "--L"),
    (["--L", "2"], "--L 2"),
    (["--L", "-5"], "--L"),
    (["--L", "100000"], "5000 beads"),
    (["--L", "20", "--q-dist", "dirichlet(abc)"], "--q-dist"),
    (["--L", "20", "--q-dist", "dirichlet(-1)"], "alpha"),
    (["--L", "20", "--q-dist", "gaussian"], "unknown q_dist"),
    (["--L", "20", "--d", "2", "--N", "5"], "no lattice has d = 2, N = 5"),
    (["--L", "20", "--depths", "1,-3"], "negative"),
    (["--L", "20", "--depths", "1,x"], "'x'"),
    (["--L", "20", "--depths", ","], "no depth"),
    (["--L", "20", "--depths", "100000000000"], "would take"),
    (["--L", "20", "--boundary", "periodic"], "no stationary state"),
    (["--L", "20", "--w0", "1e300"], "--w0: 1e+300 puts the weights at"),
    (["--L", "20", "--w0", "1e-320", "--depths", "10"], "--w0: 1e-320 puts the weights at"),
    (["--L", "abc"], "invalid int value"),
    (["--L", "20", "--boundary", "wall"], "--boundary 'wall': absorbing, periodic, or one per axis"),
]


@pytest.mark.parametrize("args,fragment", EXACT_BAD, ids=[" ".join(a) for a, _ in EXACT_BAD])
def test_exact_refuses_bad_options(tmp_path, capsys, args, fragment):
    json_out = tmp_path / "out.json"
    rc, err = _run(["exact", *args, "--json", json_out], capsys)
    _refused(rc, err, fragment)
    assert not json_out.exists()


def test_exact_refuses_an_unwritable_json_before_computing(tmp_path, capsys):
    rc, err = _run(["exact", "--L", "12", "--json", tmp_path / "no" / "such" / "x.json"], capsys)
    _refused(rc, err, "--json", "does not exist")
    rc, err = _run(["exact", "--L", "12", "--json", tmp_path], capsys)
    _refused(rc, err, "is a directory")


def test_exact_writes_its_json_whole(tmp_path, capsys):
    out = tmp_path / "x.json"
    rc, _ = _run(["exact", "--L", "12", "--json", out], capsys)
    assert rc == ExitStatus.OK
    import json

    assert json.loads(out.read_text())["L"] == 12
    assert not list(tmp_path.glob(".*.tmp"))


numbers = st.one_of(st.integers(-10**12, 10**12).map(str), st.floats(allow_nan=True, allow_infinity=True).map(repr),
                    st.sampled_from(["nan", "inf", "-inf", "", "1e400", "0x10", "1_000", " 3", "abc"]))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.function_scoped_fixture])
@given(L=numbers, w0=numbers, depths=st.one_of(numbers, st.lists(numbers, max_size=3).map(",".join)),
       q=st.sampled_from(["uniform", "fixed", "dirichlet(0)", "dirichlet(nan)", "dirichlet()", "x", ""]))
def test_exact_never_tracebacks_on_any_argument_list(capsys, L, w0, depths, q):
    """Any value of any option: a result (exit 0) or a clean refusal (exit 2), never a traceback
    (values that would be a valid large run are cut to the quick ones)."""
    argv = ["exact", "--L", L, "--w0", w0, "--q-dist", q, "--depths", depths]
    try:
        if 3 <= int(L) and int(L) > 40:  # a real, long computation: not what is tested here
            return
    except ValueError:
        pass
    try:
        if max(int(x) for x in depths.split(",") if x.strip()) > 10**5 and int(L) >= 3:
            return
    except ValueError:
        pass
    rc, err = _run(argv, capsys)
    assert rc in (ExitStatus.OK, ExitStatus.INVALID), (argv, rc, err)
    assert "Traceback" not in err
    if rc == ExitStatus.INVALID:
        assert "error" in err


# --- demo and bench ---------------------------------------------------------------------------

@pytest.mark.parametrize("args,fragment", [
    (["demo", "--L", "0"], "--L"), (["demo", "--L", "100000"], "--L must be <= 200"),
    (["demo", "--realisations", "-1"], "--realisations"), (["demo", "--L", "2"], "--L must be >= 3"),
    (["demo", "--L", "x"], "invalid int"), (["bench", "quantum"], "invalid choice"),
])
def test_demo_and_bench_refuse_bad_options(capsys, args, fragment):
    _refused(*_run(args, capsys), fragment)


def test_bench_checks_its_outputs_before_running(tmp_path, capsys):
    rc, err = _run(["bench", "--quick", "--json", tmp_path / "missing" / "b.json", "--out", tmp_path / "b"], capsys)
    _refused(rc, err, "--json")
    blocker = tmp_path / "file"
    blocker.write_text("x")
    rc, err = _run(["bench", "--quick", "--out", blocker / "sub"], capsys)
    _refused(rc, err, "--out", "is a file, not a folder")
    assert not (tmp_path / "b").exists()


# --- sweep and report: any file content -------------------------------------------------------

def _files(tmp_path):
    """Hostile sweep files: other encodings, a BOM, binary, NUL bytes, too large, not files."""
    tmp_path.mkdir()
    text = TINY.read_text()
    cases = {
        "utf16_bom": codecs.BOM_UTF16_LE + text.encode("utf-16-le"),
        "utf32_bom": codecs.BOM_UTF32_LE + text.encode("utf-32-le"),
        "latin1": "name: caf\xe9\n".encode("latin-1"),
        "random": np.random.default_rng(5).bytes(4000),
        "nul": b"name: a\x00b\n",
        "huge": b"# " + b"x" * (2 << 20),
        "deep": b"[" * 100_000,
        "laughs": (b"a: &a [x,x,x,x,x,x,x,x,x,x]\n" + b"".join(
            f"{c}: &{c} [{', '.join(['*' + p] * 10)}]\n".encode() for p, c in zip("abcde", "bcdef"))),
    }
    paths = {}
    for name, data in cases.items():
        p = tmp_path / f"{name}.yaml"
        p.write_bytes(data)
        paths[name] = (p, None)
    paths["directory"] = (tmp_path / "adir.yaml", "is a directory")
    paths["directory"][0].mkdir()
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    paths["fifo"] = (fifo, "not a regular file")
    (tmp_path / "l1.yaml").symlink_to(tmp_path / "l2.yaml")
    (tmp_path / "l2.yaml").symlink_to(tmp_path / "l1.yaml")
    paths["symlink_loop"] = (tmp_path / "l1.yaml", "symbolic links")
    paths["missing"] = (tmp_path / "nothing.yaml", "No such file")
    for k in ("utf16_bom", "utf32_bom", "latin1", "random"):
        paths[k] = (paths[k][0], "not a UTF-8 text file")
    paths["nul"] = (paths["nul"][0], "NUL")
    paths["huge"] = (paths["huge"][0], "bytes")
    paths["deep"] = (paths["deep"][0], "nested too deeply")
    paths["laughs"] = (paths["laughs"][0], "aliases expand")
    return paths


def test_hostile_files_are_refused_by_sweep_and_report(tmp_path, capsys):
    files = _files(tmp_path / "in")
    for name, (path, fragment) in files.items():
        out, rep = tmp_path / f"out-{name}", tmp_path / f"rep-{name}"
        rc, err = _run(["sweep", path, "--out", out, "--report-dir", rep, "--no-progress"], capsys)
        _refused(rc, err, str(path), fragment)
        assert not out.exists() and not rep.exists(), name
        # the same files as a dataset (not .yaml: read as netCDF) or as the sweep of one
        rc, err = _run(["report", path, "--out", rep], capsys)
        _refused(rc, err, str(path))
        assert not rep.exists(), name


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads any file")
def test_an_unreadable_sweep_file_is_refused(tmp_path, capsys):
    f = tmp_path / "secret.yaml"
    f.write_text(TINY.read_text())
    f.chmod(0)
    _refused(*_run(["sweep", f, "--out", tmp_path / "o"], capsys), "Permission denied")


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.binary(max_size=2000))
def test_arbitrary_bytes_are_refused_cleanly(tmp_path_factory, capsys, data):
    d = tmp_path_factory.mktemp("bytes")
    f = d / "any.yaml"
    f.write_bytes(data)
    rc, err = _run(["sweep", f, "--out", d / "out", "--dry-run"], capsys)
    assert rc == ExitStatus.INVALID, (data, err)
    assert "Traceback" not in err and str(f) in err
    assert not (d / "out").exists()
    g = d / "any.nc"
    g.write_bytes(data)
    rc, err = _run(["report", g, "--out", d / "rep"], capsys)
    assert rc == ExitStatus.INVALID and "Traceback" not in err and not (d / "rep").exists()


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory):
    """The tiny sweep's dataset, made in memory and written as the sweep writes it."""
    from pipeline.store import write_netcdf
    from pipeline.spec import sweep_hash

    sweep, _ = load_sweep(TINY)
    ds = run_in_memory(plan_sweep(sweep))
    assert ds.attrs["sweep_hash"] == sweep_hash(sweep)
    path = tmp_path_factory.mktemp("tiny") / "tiny" / "dataset.nc"
    write_netcdf(ds, path)
    return path


def test_report_refuses_what_is_not_a_sweep_dataset(tmp_path, capsys, tiny_dataset):
    other = tmp_path / "other.nc"
    xr.Dataset({"x": ("t", np.arange(3.0))}).to_netcdf(other)
    _refused(*_run(["report", other, "--out", tmp_path / "r1"], capsys), "not a q-model sweep dataset",
             "sweep_name")
    text = tmp_path / "notes.nc"
    text.write_text("hello\n")
    _refused(*_run(["report", text, "--out", tmp_path / "r2"], capsys), "not a netCDF dataset")
    with xr.open_dataset(tiny_dataset) as ds:
        old = ds.load()
    old.attrs["schema_version"] = 4
    old.to_netcdf(tmp_path / "old.nc")
    _refused(*_run(["report", tmp_path / "old.nc", "--out", tmp_path / "r3"], capsys), "schema 4")
    assert not any((tmp_path / r).exists() for r in ("r1", "r2", "r3"))


def test_report_refuses_a_dataset_of_another_version_of_the_sweep(tmp_path, capsys, tiny_dataset):
    data = tiny_dataset.parents[1]
    changed = tmp_path / "tiny.yaml"  # same name, another seed
    changed.write_text(TINY.read_text().replace("seed: 7", "seed: 8"))
    _refused(*_run(["report", changed, "--data", data, "--out", tmp_path / "r"], capsys),
             "another version of sweep 'tiny'")
    assert not (tmp_path / "r").exists()
    rc, err = _run(["report", TINY, "--data", data, "--out", tmp_path / "ok"], capsys)
    assert rc == ExitStatus.OK, err
    assert (tmp_path / "ok" / "index.html").exists()
    # its report is current, but not for the other version of the sweep file: still refused
    assert _run(["report", TINY, "--data", data, "--out", tmp_path / "ok"], capsys)[0] == ExitStatus.OK
    _refused(*_run(["report", changed, "--data", data, "--out", tmp_path / "ok"], capsys),
             "another version of sweep 'tiny'")


def test_a_damaged_dataset_is_refused_or_read_unchanged(tmp_path, capsys, tiny_dataset):
    """64 flipped bytes anywhere in the file: refused (HDF5 metadata or a chunk's Fletcher-32
    checksum), or read back identical (the bytes were free space) -- never different numbers."""
    from pipeline.dataset import load_dataset
    from pipeline.inputs import InputError

    raw = tiny_dataset.read_bytes()
    good = load_dataset(tiny_dataset)
    refused = tried = 0
    for frac in np.linspace(0.02, 0.98, 49):
        k = int(len(raw) * frac)
        if not any(raw[k:k + 64]):
            continue  # free space and chunk padding (most of a small file): nothing to damage
        tried += 1
        bad = bytearray(raw)
        bad[k:k + 64] = bytes(b ^ 0xFF for b in bad[k:k + 64])
        path = tmp_path / f"bad-{k}.nc"
        path.write_bytes(bytes(bad))
        try:
            xr.testing.assert_identical(load_dataset(path), good)
        except InputError as e:
            assert str(path) in str(e)
            refused += 1
            rc, err = _run(["report", path, "--out", tmp_path / "r"], capsys)
            _refused(rc, err, str(path))
            assert not (tmp_path / "r" / "index.html").exists()
    assert tried >= 10 and refused >= 0.75 * tried, (refused, tried)  # the rest: unused bytes


def test_sweep_refuses_bad_options_before_writing(tmp_path, capsys):
    cases = [(["--workers", "0"], "--workers"), (["--worker-memory", "lots"], "--worker-memory"),
             (["--worker-memory", "1MB"], "below 128 MiB"), (["--lost-timeout", "nan"], "--lost-timeout"),
             (["--scheduler", "garbage"], "not a scheduler address")]
    for extra, fragment in cases:
        _refused(*_run(["sweep", TINY, "--out", tmp_path / "o", "--no-report", *extra], capsys), fragment)
        assert not (tmp_path / "o").exists()


def test_an_unreachable_scheduler_is_its_own_status_and_writes_nothing(tmp_path):
    r = subprocess.run([sys.executable, "-m", "pipeline", "sweep", str(TINY), "--out", str(tmp_path / "o"),
                        "--no-report", "--scheduler", "tcp://127.0.0.1:1", "--lost-timeout", "2"],
                       env=ENV, capture_output=True, text=True, timeout=120)
    assert r.returncode == ExitStatus.SCHEDULER, r.stderr
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:1" in r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not (tmp_path / "o").exists()


def test_exit_statuses_are_documented_in_one_table():
    from pipeline import errors as exit_status

    readme = (ROOT / "README.md").read_text()
    for status in ExitStatus:
        assert f" {int(status)} " in exit_status.__doc__
        assert f"| {int(status)} |" in readme, status


def test_a_stationary_solve_beyond_the_machine_is_refused_with_its_estimate(monkeypatch, capsys):
    """The box's stationary state is estimated (time, memory) before it starts; a solve beyond
    the limits is refused naming both, with exit 2 and nothing written."""
    from pipeline.cli.exact import exact_command
    from pipeline import rates as E

    from pipeline.model import make_lattice

    seconds, need = E.stationary_estimate(make_lattice("box", 96, "absorbing"))
    assert 60 < seconds < 3600 and 2**30 < need < 16 * 2**30  # measured: 126 s, 5.8 GiB
    monkeypatch.setattr(E, "STATIONARY_COST", {k: (1.0, 2.0, 1e6) for k in E.STATIONARY_COST})
    assert exact_command(40, "absorbing", "uniform", d=2, N=4, stationary_only=True) == 2
    err = capsys.readouterr().err
    assert "--stationary" in err and "GiB" in err and "min" in err


def test_the_processes_that_draw_a_report_do_not_inherit_the_commands_signal_handlers(tmp_path, monkeypatch):
    """The command line turns SIGTERM into an exception (``errors.install_terminate_handler``); a
    forked drawing process must not keep that (stopped at the end, it printed a ``Terminated``
    traceback each) nor take Ctrl-C, which is its parent's to handle."""
    import signal

    from pipeline.errors import install_terminate_handler
    from pipeline.reporting import build

    def record(panels, stem, metadata=None):
        stem.with_suffix(".txt").write_text(f"{signal.getsignal(signal.SIGTERM) is signal.SIG_DFL} "
                                            f"{signal.getsignal(signal.SIGINT) is signal.SIG_IGN}")

    monkeypatch.setattr(build, "draw_panels", record)
    before = signal.getsignal(signal.SIGTERM)
    try:
        install_terminate_handler()
        with build._Drawers(2) as drawers:
            drawers.draw([([{"curves": [1]}], tmp_path / "a", None), ([{"curves": []}], tmp_path / "b", None)])
    finally:
        signal.signal(signal.SIGTERM, before)
    assert [(tmp_path / f"{x}.txt").read_text() for x in "ab"] == ["True True", "True True"]


def _without_numba(*argv: str, module: str = "numba") -> subprocess.CompletedProcess:
    """``python -m pipeline ARGV`` with ``import numba`` (or ``module``) failing
    (``sys.modules[module] = None``)."""
    code = (f"import runpy, sys; sys.modules[{module!r}] = None; sys.argv = ['pipeline', *sys.argv[1:]]; "
            "runpy.run_module('pipeline', run_name='__main__')")
    return subprocess.run([sys.executable, "-c", code, *argv], env=ENV, capture_output=True, text=True,
                          timeout=300)


def test_a_sweep_with_its_report_exits_cleanly_with_nothing_on_stderr(tmp_path):
    """The command as typed: tasks, dataset, report with its figures drawn in forked processes.  Then
    what needs no simulation loads no compiler (start-up: Numba and the kernels are ~0.5 s of
    imports): the rerun with every task done, and a report of the dataset from scratch, both with
    ``import numba`` made to fail."""
    cmd = ["sweep", str(TINY), "--out", str(tmp_path / "o"), "--report-dir", str(tmp_path / "r"), "--no-progress"]
    r = subprocess.run([sys.executable, "-m", "pipeline", *cmd], env=ENV, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr and "Terminated" not in r.stderr, r.stderr
    assert (tmp_path / "r" / "index.html").is_file() and len(list((tmp_path / "r").glob("*.png"))) >= 5
    again = _without_numba(*cmd)
    assert again.returncode == 0 and "is current" in again.stdout, again.stderr
    report = _without_numba("report", str(tmp_path / "o" / "tiny" / "dataset.nc"), "--out", str(tmp_path / "r2"))
    assert report.returncode == 0, report.stderr
    assert len(list((tmp_path / "r2").glob("*.png"))) == len(list((tmp_path / "r").glob("*.png")))
    # a report that is current is told from the dataset file's bytes: no xarray (~1 s of imports),
    # no SciPy; the rerun of the sweep opens no dataset and loads neither either
    dataset = tmp_path / "o" / "tiny" / "dataset.nc"
    for module in ("xarray", "scipy"):
        current = _without_numba("report", str(dataset), "--out", str(tmp_path / "r2"), module=module)
        assert current.returncode == 0 and "current: nothing redrawn" in current.stdout, current.stderr
    for module in ("scipy", "xarray"):
        again = _without_numba(*cmd, module=module)
        assert again.returncode == 0 and "current: nothing redrawn" in again.stdout, again.stderr
    # other bytes (the same sweep rerun with --replace rewrites the file): read and checked again
    raw = bytearray(dataset.read_bytes())
    raw[-1] ^= 1
    dataset.write_bytes(bytes(raw))
    changed = _without_numba("report", str(dataset), "--out", str(tmp_path / "r2"), module="xarray")
    assert changed.returncode != 0 and "current" not in changed.stdout


def test_exact_json_records_its_provenance(tmp_path, capsys):
    import json

    out = tmp_path / "x.json"
    rc, _ = _run(["exact", "--L", "12", "--w0", "2", "--json", out], capsys)
    assert rc == ExitStatus.OK
    prov = json.loads(out.read_text())["provenance"]
    assert prov["source"].startswith("qmodel-pipeline") and prov["git_commit"] and prov["library_versions"]
    assert prov["history"].endswith("python -m pipeline exact --L 12 --boundary absorbing --q-dist uniform "
                                    "--d 1 --w0 2.0 --stationary")


def test_every_option_of_every_command_is_in_the_readme_and_every_option_shown_exists():
    """The README's usage and ``--help`` speak one vocabulary: each option of each command appears
    in a README line that runs that command, and each option such a line shows is one it takes."""
    import re
    from pathlib import Path

    from pipeline.cli import _parser

    readme = (Path(__file__).parents[2] / "README.md").read_text()
    parser = _parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    shown: dict[str, set[str]] = {}
    for line in readme.splitlines():
        m = re.search(r"python -m pipeline (\w+)\b(.*)", line)
        if m and m.group(1) in sub.choices:
            code = m.group(2).split("#")[0]
            shown.setdefault(m.group(1), set()).update(re.findall(r"(--[A-Za-z][A-Za-z0-9-]*)", code))
    assert "--version" in readme
    for name, p in sub.choices.items():
        options = {o for a in p._actions for o in a.option_strings if o.startswith("--") and o != "--help"}
        options.discard("--version")  # every command's; the README says so once
        assert options <= shown.get(name, set()) | {"--version"}, (name, sorted(options - shown.get(name, set())))
        unknown = shown.get(name, set()) - options - {"--version"}
        assert not unknown, (name, sorted(unknown))
        undocumented = [a.dest for a in p._actions if not a.help]
        assert not undocumented, (name, undocumented)  # every option and argument has its help text
