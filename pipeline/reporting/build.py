"""Build ``index.html`` + figures + CSV tables for one dataset."""

from __future__ import annotations

import contextlib
import csv
import html
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..store import atomic_path
from .figures import draw_panels, figure_paths, panels_digest

if TYPE_CHECKING:
    import xarray as xr

CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
h1{font-size:1.6em}h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:2em}
table{border-collapse:collapse;margin:.8em 0;font-size:.9em}td,th{border:1px solid #ddd;padding:.25em .6em;text-align:right}
th{background:#f4f4f4}td.q{text-align:left}tr.flag td{background:#ffe3e0}
.missing{background:#fff6d6;border-left:4px solid #e6b800;padding:.6em 1em}
.reading{font-style:italic;color:#333}img{max-width:100%;border:1px solid #eee}
pre{background:#f7f7f7;padding:.8em;overflow-x:auto;font-size:.85em}.note{color:#555;font-size:.9em}
"""


def _fmt(x: float, err: float | None = None) -> str:
    if x is None or not math.isfinite(x):
        return "-"
    if err == 0:
        return f"{x:.6g} (exact)"
    if err is not None and math.isfinite(err) and err > 0:
        digits = max(0, 1 - int(math.floor(math.log10(err))))
        return f"{x:.{digits}f} ± {err:.{digits}f}"
    return f"{x:.5g}"


def _by_size_html(errs: dict) -> str:
    """The errors of one quantity by size (``"fit"``: rows over several sizes), where there are several."""
    if len(errs) < 2:
        return ""
    return " <small>(" + ", ".join(("fit" if L == "fit" else f"L = {L}") + f": {e:.3g}" for L, e in errs.items()) + ")</small>"


def _accuracy_html(acc: dict) -> str:
    """The rounds of an accuracy-driven sweep: realisations, spending, achieved errors."""
    keys = [(s, q) for s, tq in acc["targets"].items() for q in tq]
    head = "".join(f"<th>{html.escape(s)}.{html.escape(q)} (target {acc['targets'][s][q]:g})</th>" for s, q in keys)
    rows = []
    for r in acc["rounds"]:
        by_size = r.get("achieved_by_size", {})
        cells = "".join(f"<td>{r['achieved'][s][q]:.3g}{_by_size_html(by_size.get(s, {}).get(q, {}))}</td>"
                        for s, q in keys)
        R = r["realisations"]
        counts = ", ".join(f"L = {L}: {n}" for L, n in R.items()) if isinstance(R, dict) else str(R)
        rows.append(f"<tr><td>{r['round']}</td><td>{html.escape(counts)}</td>"
                    f"<td>{r['cpu_seconds']:.1f}</td><td>{r['site_updates']:.3g}</td>{cells}</tr>")
    budget = acc.get("budget") or {}
    limit = ", ".join(f"{k} {v:g}" for k, v in budget.items() if v is not None and k != "max_rounds")
    cls = "reading" if acc["status"] == "targets met" else "missing"
    return (f"<h2 id='accuracy'>Accuracy-driven run</h2><p class={cls}>Outcome: {html.escape(acc['status'])}"
            f"{' (budget: ' + html.escape(limit) + ')' if limit else ''}.</p>"
            f"<table><tr><th>round</th><th>realisations</th><th>CPU-s</th><th>site-updates</th>{head}</tr>"
            + "".join(rows) + "</table>")


def _records_html(table, scene: str, several: bool) -> str:
    """The records of ``scene`` (:func:`pipeline.analysis.table.results_table`) as an HTML table,
    with the family's columns where the sweep has ``several`` families."""
    from ..analysis.scenes import FLAG_SIGMAS

    idx = np.flatnonzero(table.scene.values == scene) if table.sizes.get("record", 0) else []
    if not len(idx):
        return ""
    v = {name: table[name].values for name in ("lattice", "boundary", "q_dist", "w0", "L", "method", "label", "value",
                                                "error", "exact", "asymptotic", "paper", "deviation_sigma",
                                                "systematic", "flagged", "error_is_lower_bound", "note")}
    fam_head = "<th>lattice</th><th>boundary</th><th>q_dist</th><th>w0</th>" if several else ""
    out = [f"<table><tr>{fam_head}<th>L</th><th>quantity</th><th>method</th><th>measured or exact</th>"
           "<th>exact at this size and protocol</th><th>L → ∞ law</th><th>paper</th><th>deviation from exact [σ]</th>"
           "<th>systematic</th><th>note</th></tr>"]
    for i in idx:
        dev = v["deviation_sigma"][i]
        cls = ' class="flag"' if v["flagged"][i] else ""
        flag = f" ⚠ &gt; {FLAG_SIGMAS:g}σ" if v["flagged"][i] else ""
        if math.isfinite(dev) and v["error_is_lower_bound"][i]:
            flag = " (error is a lower bound: not flagged)"
        fam = (f"<td class=q>{html.escape(str(v['lattice'][i]))}</td><td class=q>{html.escape(str(v['boundary'][i]))}</td>"
               f"<td class=q>{html.escape(str(v['q_dist'][i]))}</td><td>{v['w0'][i]:g}</td>") if several else ""
        L = int(v["L"][i])
        sysd = v["systematic"][i]
        out.append(f"<tr{cls}>{fam}<td>{L if L else 'all'}</td><td class=q>{html.escape(str(v['label'][i]))}</td>"
                   f"<td class=q>{html.escape(str(v['method'][i]))}</td><td>{_fmt(v['value'][i], v['error'][i])}</td>"
                   f"<td>{_fmt(v['exact'][i])}</td><td>{_fmt(v['asymptotic'][i])}</td>"
                   f"<td>{html.escape(str(v['paper'][i]))}</td>"
                   f"<td>{'-' if not math.isfinite(dev) else f'{dev:+.1f}'}{flag}</td>"
                   f"<td>{'-' if not math.isfinite(sysd) else f'{sysd:.2g}'}</td>"
                   f"<td class=q>{html.escape(str(v['note'][i]))}</td></tr>")
    out.append("</table>")
    return "\n".join(out)


def _cell(x):
    """A CSV cell that no spreadsheet runs as a formula: text read from a dataset (a crafted
    lattice label ``=cmd|' /C calc'!A0``) that starts with ``= + - @``, a tab or a carriage return
    is prefixed with ``'`` (OWASP's CSV-injection rule); numbers are written as they are."""
    if isinstance(x, str) and x[:1] in ("=", "+", "-", "@", "\t", "\r"):
        return "'" + x
    return x


def _csv_value(x):
    """A table cell as Python: empty for NaN (no value), numbers as numbers."""
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return ""
    return x


def _write_csv(path: Path, header: list[str], rows: list[list], columns: dict[str, str], about: dict) -> list[str]:
    """Write ``path`` and, beside it, its W3C CSV-on-the-Web metadata ``<name>-metadata.json``
    (what each column means and what the table was made from: a CSV has no room of its own for
    provenance); returns both names."""
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows([[_cell(x) for x in row] for row in rows])
    meta = {"@context": "http://www.w3.org/ns/csvw", "url": path.name, **about,
            "tableSchema": {"columns": [{"name": h, "titles": h, "dc:description": columns[h]} for h in header]}}
    side = path.with_name(path.name + "-metadata.json")
    with atomic_path(side) as tmp:
        tmp.write_text(json.dumps(meta, indent=1))
    return [path.name, side.name]


PER_L_COLUMNS = {
    "family": "lattice, boundary, q-distribution and w0 of the row",
    "L": "the sweep's size L", "L_s": "the scale length L_s (the wall span; the disk: R_eff)",
    "R": "realisations (Monte Carlo)",
    "W_s": "the stationary mean weight W_s, in units of w0 (window average, or exact)",
    "W_s_err": "one standard error of W_s (0: exact)",
    "t_s": "the saturation depth t_s in layers (Janssen fit of W(t))", "t_s_err": "one standard error of t_s",
    "dW2": "the stationary Delta W^2 in units of w0^2 (window average, or exact)",
    "dW2_err": "one standard error of dW2 (0: exact)",
}


STATE = "report_inputs.json"
"""What a report was made from (the dataset's content digest, the code's hash, each figure's
data digest), written after ``index.html``: a report whose inputs are unchanged is not rebuilt,
and a figure whose data are unchanged is not redrawn."""


def _inputs(ds: xr.Dataset) -> dict:
    from ..dataset import content_digest
    from ..provenance import code_hash

    return {"dataset": content_digest(ds), "code": code_hash()}


def _this_code() -> str:
    """The code that writes the report, as its files name it."""
    from ..version import __version__
    from ..provenance import code_hash, git_commit

    return f"qmodel-pipeline {__version__} at git {git_commit()} (code {code_hash()})"


def _table_about(ds: xr.Dataset, inputs: dict, title: str) -> dict:
    """A table's provenance, in the Dublin Core and PROV terms that CSVW metadata takes."""
    from ..provenance import now_iso

    sweep = ds.attrs.get("sweep_name", "?")
    return {"dc:title": f"q-model sweep {sweep}: {title}",
            "dc:source": f"{ds.attrs.get('source', '?')} at git {ds.attrs.get('git_commit', '?')} "
                         f"(code {ds.attrs.get('code_hash', '?')})",
            "dc:created": now_iso(),
            "dc:creator": f"{_this_code()} (code {inputs['code']})",
            "prov:wasDerivedFrom": f"the dataset of sweep {sweep} (sweep file hash {ds.attrs.get('sweep_hash', '?')}, "
                                   f"content sha256 {inputs['dataset']})"}


def _figure_metadata(ds: xr.Dataset, res) -> dict:
    """What a scene's figure files record of their making: the scene, the sweep file's version and
    the code that computed the data and drew them (the dataset's own checksum and full provenance
    are in ``index.html`` and :data:`STATE` beside them).  The same for every dataset of one
    sweep file and code, so that a figure whose data are unchanged need not be redrawn."""
    sweep = ds.attrs.get("sweep_name", "?")
    return {"Title": f"{res.name}: {res.title}",
            "Description": (f"Scene {res.name} of q-model sweep {sweep} (sweep file hash "
                            f"{ds.attrs.get('sweep_hash', '?')}); data computed by {ds.attrs.get('source', '?')} "
                            f"at git {ds.attrs.get('git_commit', '?')} (code {ds.attrs.get('code_hash', '?')}); "
                            f"drawn by {_this_code()}; the dataset's "
                            f"checksum and full provenance: index.html and {STATE} beside this file"),
            "Source": f"{ds.attrs.get('source', 'qmodel-pipeline')}, sweep {sweep}"}


def _stored_state(out: Path) -> dict:
    try:
        return json.loads((out / STATE).read_text())
    except (OSError, ValueError):
        return {}


def _files_present(state: dict, out: Path) -> bool:
    files = state.get("files", [])
    return bool(files) and all((out / f).is_file() for f in files + ["index.html"])


def _matches(state: dict, inputs: dict, out: Path) -> bool:
    return state.get("inputs") == inputs and _files_present(state, out)


def _file_digest(path: str | Path) -> str:
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 22), b""):
            h.update(chunk)
    return h.hexdigest()


def is_current_file(path: str | Path, out_dir: str | Path, sweep_hash: str | None = None) -> bool:
    """Whether ``out_dir`` holds the report made by this code from the very bytes of the dataset
    file ``path`` (and, given ``sweep_hash``, of that version of the sweep file), with every file it
    lists still there: decided without opening the dataset (no xarray), for no-op reruns."""
    from ..provenance import code_hash

    out = Path(out_dir)
    state = _stored_state(out)
    known = state.get("dataset_file") or {}
    try:
        same = known.get("sha256") == _file_digest(path)
    except OSError:
        return False
    return (same and state.get("inputs", {}).get("code") == code_hash()
            and (sweep_hash is None or known.get("sweep_hash") == sweep_hash) and _files_present(state, out))


def is_current(dataset: xr.Dataset, out_dir: str | Path) -> bool:
    """Whether ``out_dir`` holds the report of exactly this dataset, made by this code, with
    every file it lists still there."""
    out = Path(out_dir)
    return _matches(_stored_state(out), _inputs(dataset), out)


OWNER = "report_source.json"
"""Which dataset a report folder belongs to (its file's resolved path, or for a dataset built in
memory its sweep's name and hash); kept through rebuilds, so that a report of another dataset is
never written over it without ``replace``."""


def report_source(*, ds=None, dataset_file: str | Path | None = None) -> str:
    """The owner of a report made from ``dataset_file`` (its resolved path), or of the in-memory
    ``ds`` (its sweep's name: a later run of the same sweep, any version, rebuilds its own report)."""
    if dataset_file is not None:
        return f"file {Path(dataset_file).resolve()}"
    attrs = getattr(ds, "attrs", {})
    return f"in memory: sweep {attrs.get('sweep_name', '?')}"


def check_report_dir(out_dir: str | Path, source: str, replace: bool = False) -> None:
    """Refuse (:class:`~pipeline.errors.InputError`) to write the report of ``source`` into a
    folder that holds another dataset's report, unless ``replace``."""
    from ..errors import InputError, printable

    try:
        owner = json.loads((Path(out_dir) / OWNER).read_text()).get("source")
    except (OSError, ValueError, AttributeError):
        return
    if owner and owner != source and not replace:
        raise InputError(f"{out_dir} holds the report of another dataset ({printable(owner)}); give another "
                         f"report folder (--report-dir / --out) or --replace (replace=True) to overwrite it")


def _draw_one(figure: tuple) -> None:
    panels, stem, metadata = figure
    draw_panels(panels, stem, metadata=metadata)


def _drawing_process() -> None:
    """A forked drawing process leaves interrupts to its parent and ends quietly when stopped (it
    would otherwise inherit the sweep's handlers, which turn SIGTERM into an exception); then it
    loads matplotlib and its fonts (:func:`~.figures.warm_up`), while its parent analyses."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    from .figures import warm_up

    warm_up()


def _drawing_loop(conn) -> None:
    """A drawing process: draws each figure it is sent, answering ``None`` or the exception;
    ``None`` sent to it (or its parent gone) ends it."""
    _drawing_process()
    while True:
        try:
            figure = conn.recv()
        except (EOFError, OSError):
            return
        if figure is None:
            return
        try:
            _draw_one(figure)
            conn.send(None)
        except Exception as e:  # noqa: BLE001 - raised again in the parent
            conn.send(e)


class _Drawers:
    """Where the figures are drawn: with ``jobs > 1``, forked processes started at once (before the
    analysis), so that they load matplotlib while the scenes are analysed (matplotlib is
    single-threaded; the figures are independent files, each written atomically); else here.  A
    context: leaving it by an exception kills the processes.

    Each process has a pipe of its own and no lock is shared: a process killed mid-figure (SIGTERM
    to the process group, as ``timeout``, Slurm and systemd send) leaves nothing locked, whereas
    ``multiprocessing.Pool.terminate`` then waited for ever on its task queue's lock."""

    def __init__(self, jobs: int):
        import multiprocessing as mp

        self.procs: list = []
        self.conns: list = []
        if jobs > 1 and "fork" in mp.get_all_start_methods():
            ctx = mp.get_context("fork")
            for _ in range(jobs):
                parent, child = ctx.Pipe()
                proc = ctx.Process(target=_drawing_loop, args=(child,), daemon=True, name="draw-figures")
                proc.start()
                child.close()
                self.procs.append(proc)
                self.conns.append(parent)

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self._stop(kill=True)

    def _stop(self, kill: bool) -> None:
        for conn in self.conns:
            with contextlib.suppress(OSError):
                if not kill:
                    conn.send(None)
                conn.close()
        for proc in self.procs:
            if kill and proc.is_alive():
                proc.kill()
            proc.join(timeout=None if not kill else 10)
        self.procs, self.conns = [], []

    def draw(self, pending: list) -> None:
        """Draw ``(panels, stem, metadata)`` figures, and return once every file is written."""
        from multiprocessing.connection import wait

        if not self.procs:
            for figure in pending:
                _draw_one(figure)
            return
        if not pending:  # every figure current: the processes, still loading matplotlib, are stopped
            return  # on the way out (__exit__), not waited for
        # the figures with the most curves first, so that the last to finish are small
        todo = iter(sorted(pending, key=lambda f: -sum(len(p["curves"]) for p in f[0])))
        free, busy = list(self.conns), set()
        while True:
            while free:
                figure = next(todo, None)
                if figure is None:
                    break
                conn = free.pop()
                conn.send(figure)
                busy.add(conn)
            if not busy:
                break
            for conn in wait(list(busy)):
                try:
                    answer = conn.recv()
                except EOFError:
                    raise RuntimeError("a drawing process of the report died") from None
                busy.discard(conn)
                free.append(conn)
                if answer is not None:
                    raise answer
        self._stop(kill=False)  # the processes end by themselves: nothing to kill on the way out


def preload() -> None:
    """Import what a report needs and draw a tiny figure (:func:`~.figures.warm_up`): the
    scenes' analysis, xarray's first indexing (which imports ``dask.array`` to check array types,
    ~0.3 s) and matplotlib with its fonts (~0.3 s).  A sweep runs this in a thread while its tasks
    run, so that its report starts warm, and its drawing processes, forked from it, too."""
    import importlib

    from .figures import warm_up

    for module in ("dask.array", "xarray", "..analysis.scenes"):
        importlib.import_module(module, __package__)

    warm_up()


def _scene_html(res, ds, out: Path, table, several: bool, inputs: dict, drawn: dict, figures: dict,
                written: list, pending: list) -> list[str]:
    """One scene's section of the page: its figure (queued in ``pending`` where its data changed,
    its digest in ``figures``), reading, records, notes and per-size table (its CSV written)."""
    parts = [f"<h2 id='{res.name}'>{html.escape(res.name)}: {html.escape(res.title)}</h2>"]
    if res.missing:
        return parts + [f"<p class=missing>No result: {html.escape(res.missing)}</p>"]
    if res.panels:
        meta = _figure_metadata(ds, res)
        figures[res.name] = panels_digest(res.panels, meta)
        files = figure_paths(out / res.name)
        if drawn.get(res.name) != figures[res.name] or not all(f.is_file() for f in files):
            pending.append((res.panels, out / res.name, meta))
        written += [f.name for f in files]
        parts.append(f"<p><img src='{files[0].name}' alt='{html.escape(res.title)}'></p>"
                     f"<p class=note>Vector version: <a href='{files[1].name}'>{files[1].name}</a></p>")
    if res.reading:
        parts.append(f"<p class=reading>{html.escape(res.reading)}</p>")
    parts.append(_records_html(table, res.name, several))
    for n in res.notes:
        parts.append(f"<p class=note>{html.escape(n)}</p>")
    extra = res.per_L
    if extra:
        hdr = list(PER_L_COLUMNS)
        written += _write_csv(out / f"{res.name}_per_L.csv", hdr, [[e[h] for h in hdr] for e in extra],
                              PER_L_COLUMNS, _table_about(ds, inputs, f"{res.name}: {res.title}, per L"))
        parts.append("<table><tr><th>family</th><th>L</th><th>R</th><th>W_s [w0]</th><th>t_s [layers]</th>"
                     "<th>ΔW² [w0²]</th></tr>")
        for e in extra:
            parts.append(f"<tr><td class=q>{html.escape(e['family'])}</td><td>{e['L']}</td><td>{e['R']}</td>"
                         f"<td>{_fmt(e['W_s'], e['W_s_err'])}</td><td>{_fmt(e['t_s'], e['t_s_err'])}</td>"
                         f"<td>{_fmt(e['dW2'], e['dW2_err'])}</td></tr>")
        parts.append(f"</table><p class=note>CSV: <a href='{res.name}_per_L.csv'>{res.name}_per_L.csv</a></p>")
    return parts


def _provenance_html(ds, inputs: dict) -> list[str]:
    """The page's provenance: the dataset's record, the report's code, the sweep file."""
    from ..provenance import now_iso

    prov = ["<h2 id=provenance>Provenance</h2><table>"]
    for k in ("source", "history", "git_commit", "code_hash", "seed", "precision", "library_versions", "host",
              "site_updates_total", "cpu_seconds_total", "method"):
        if k in ds.attrs:
            v = ds.attrs[k]
            if k == "site_updates_total":
                v = f"{float(v):.4g}"
            prov.append(f"<tr><td class=q>{k}</td><td class=q>{html.escape(str(v))}</td></tr>")
    for k, v in (("dataset content sha256", inputs["dataset"]),
                 ("report", f"{_this_code()} (code {inputs['code']}), {now_iso()}")):
        prov.append(f"<tr><td class=q>{k}</td><td class=q>{html.escape(v)}</td></tr>")
    prov.append("</table><p>Tables: <a href='tables.csv'>tables.csv</a> (its columns and provenance: "
                "<a href='tables.csv-metadata.json'>tables.csv-metadata.json</a>, W3C CSV on the Web). Sweep file:</p>")
    prov.append(f"<pre>{html.escape(ds.attrs.get('sweep_yaml', '(not recorded)'))}</pre>")
    return prov


def _report_input(dataset, out: Path, *, force: bool, dataset_file, replace: bool):
    """``(dataset, its file, the report's owner)`` once the dataset is checked and the folder may
    take its report; ``None`` where that file's report is already current there."""
    import xarray as xr

    from ..dataset import check_sweep_dataset, load_dataset

    if isinstance(dataset, xr.Dataset):
        check_sweep_dataset(dataset, "report")
        source = report_source(ds=dataset, dataset_file=dataset_file)
        check_report_dir(out, source, replace)
        return dataset, dataset_file, source
    source = report_source(ds=None, dataset_file=dataset)
    check_report_dir(out, source, replace)
    if not force and is_current_file(dataset, out):
        return None
    return load_dataset(dataset), dataset, source


def make_report(dataset: str | Path | xr.Dataset, out_dir: str | Path, *, force: bool = False, jobs: int = 1,
                dataset_file: str | Path | None = None, replace: bool = False) -> Path:
    """Analyse ``dataset`` (a loaded sweep dataset, or the path of one) and write
    ``out_dir/index.html``; returns its path.  ``index.html`` is written last, atomically.
    Nothing is rewritten when the report of this very dataset and code is already there
    (:func:`is_current`; ``force`` rebuilds it), and figures whose data did not change are
    not redrawn.  ``jobs``: processes that draw the figures (forked; the command line uses
    one per core, the default 1 forks nothing, as suits a notebook or a threaded caller).
    ``dataset_file``: the file a loaded ``dataset`` was read from (a path ``dataset`` is its own),
    recorded so that :func:`is_current_file` can tell a rerun that nothing changed.  A folder
    holding another dataset's report (:data:`OWNER`) is refused unless ``replace``."""
    out = Path(out_dir)
    opened = _report_input(dataset, out, force=force, dataset_file=dataset_file, replace=replace)
    if opened is None:  # the report of this very file is there
        return out / "index.html"
    ds, dataset_file, source = opened
    out.mkdir(parents=True, exist_ok=True)
    owner = json.dumps({"source": source, "sweep_name": str(ds.attrs.get("sweep_name", ""))})
    if not (out / OWNER).is_file() or (out / OWNER).read_text() != owner:  # a current report is left untouched
        with atomic_path(out / OWNER) as tmp:
            tmp.write_text(owner)
    file_state = {}
    if dataset_file is not None:
        file_state = {"dataset_file": {"sha256": _file_digest(dataset_file), "sweep_hash": ds.attrs.get("sweep_hash")}}
    inputs = _inputs(ds)
    previous = _stored_state(out)
    if not force and _matches(previous, inputs, out):
        if file_state and previous.get("dataset_file") != file_state["dataset_file"]:
            with atomic_path(out / STATE) as tmp:  # the same content in another file: remember it
                tmp.write_text(json.dumps({**previous, **file_state}, indent=1))
        return out / "index.html"
    # gone before anything is rewritten: an interrupted rebuild must not pass for current
    (out / STATE).unlink(missing_ok=True)
    drawn = previous.get("figures", {}) if previous.get("inputs", {}).get("code") == inputs["code"] else {}
    figures: dict[str, str] = {}
    written: list[str] = ["tables.csv"]
    # here: checking that a report is current needs none of these
    from ..analysis.table import COLUMNS, results_table, scene_results
    from .summary import families, summary_html

    with _Drawers(jobs) as drawers:  # started first: they load matplotlib during the analysis
        results = scene_results(ds)
        table = results_table(ds, results)
        several = len(families(table)) > 1
        pending: list = []  # figures to draw, after the loop (in parallel where jobs > 1)
        parts = [f"<!DOCTYPE html><html lang=en><head><meta charset=utf-8><title>{html.escape(ds.attrs.get('title', 'q-model report'))}</title>"
                 f"<style>{CSS}</style></head><body>",
                 f"<h1>{html.escape(ds.attrs.get('title', 'q-model sweep'))}</h1>"]
        if ds.attrs.get("complete") == "false":
            parts.append(f"<p class=missing>This dataset is incomplete: {html.escape(ds.attrs.get('incomplete_points', ''))}</p>")
        parts.append("<p>Contents: <a href='#summary'>summary</a>, " + ", ".join(f"<a href='#{r.name}'>{r.name}</a>" for r in results)
                     + ", <a href='#provenance'>provenance</a></p>")
        parts.append(summary_html(table, ds))
        if ds.attrs.get("accuracy"):
            parts.append(_accuracy_html(json.loads(ds.attrs["accuracy"])))
        for res in results:
            parts += _scene_html(res, ds, out, table, several, inputs, drawn, figures, written, pending)
        drawers.draw(pending)  # before index.html: the page never points at a figure not yet drawn
    columns = {"record": "the record's number"} | dict(COLUMNS)
    flat = table.reset_index("record") if table.sizes.get("record", 0) else table
    csv_rows = [[i] + [_csv_value(flat[c].values[i]) for c in COLUMNS] for i in range(table.sizes.get("record", 0))]
    written += _write_csv(out / "tables.csv", list(columns), csv_rows, columns,
                          _table_about(ds, inputs, "every scene's results, one record per family and size"))[1:]
    parts += _provenance_html(ds, inputs)
    parts.append("</body></html>")
    index = out / "index.html"
    with atomic_path(index) as tmp:
        tmp.write_text("\n".join(parts))
    with atomic_path(out / STATE) as tmp:
        tmp.write_text(json.dumps({"inputs": inputs, "figures": figures, "files": written, **file_state}, indent=1))
    return index
