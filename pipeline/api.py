"""The Python API: a sweep, a report, the exact moments or a Monte Carlo run of one point, each
one call that returns an :class:`xarray.Dataset` (or the report's path).

>>> import pipeline
>>> ds = pipeline.run_sweep("smoke")                     # in memory, in this process
>>> ds = pipeline.run_sweep("sweeps/fig.yaml", out="data")  # resumable files, a local cluster
>>> pipeline.report(ds, "reports/smoke")

The command line (:mod:`pipeline.cli`) parses its arguments, plans the sweep once (for
``--dry-run`` and the progress line) and hands that plan to these functions; its exit statuses are
the errors of :mod:`pipeline.errors`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from . import units
from .errors import InputError
from .plan import Plan, plan_sweep
from .run import RunOptions
from .spec import resolve_source, resolve_sweep
from .store import read_dataset

if TYPE_CHECKING:
    import xarray as xr

__all__ = ["run_sweep", "report", "exact", "simulate", "resolve_sweep"]


def _call(name: str, **kw) -> str:
    return f"pipeline.{name}(" + ", ".join(f"{k}={v!r}" for k, v in kw.items()) + ")"


def run_sweep(spec, *, out: str | Path | None = None, scheduler=None, progress: bool = False,
              workers: int | None = None, memory_limit: str | None = None, replace: bool = False,
              log=None) -> xr.Dataset:
    """Run a sweep and return its dataset.

    Parameters
    ----------
    spec : str, Path, mapping or Sweep
        A sweep file, a shipped sweep's name (``"smoke"``, ``"fig"``, ...), the same content as a
        mapping, or a validated :class:`~pipeline.spec.Sweep`.
    out : str or Path, optional
        ``None`` (default): nothing is written, the dataset is built in memory.  A folder: the
        task files and ``<out>/<name>/dataset.nc`` are written there, and a rerun reuses every
        finished task (bit for bit the same numbers).
    scheduler : {"sync", "local"}, str or distributed.Client, optional
        ``"sync"``: this process, no Dask (the default with ``out=None``; needs no
        ``if __name__ == "__main__"`` guard).  ``"local"``: a private LocalCluster of ``workers``
        processes (the default with ``out``).  An address (``"tcp://host:8786"``), or an
        existing ``distributed.Client``, used as is and left open.
    progress : bool
        A progress bar (``tqdm.auto``: a widget in notebooks).
    workers, memory_limit : optional
        Size of the private LocalCluster and its per-worker memory limit (``"4GiB"``).
    replace : bool
        With ``out``: overwrite a dataset of the same name made from another version of the
        sweep (otherwise :class:`~pipeline.errors.InputError`).
    log : callable, optional
        Receives one line per stage (default: silent).

    Returns
    -------
    xarray.Dataset
        The sweep's dataset (layout: :mod:`pipeline.dataset`), loaded; an accuracy-driven sweep
        (targets in its scenes) runs its rounds first and records them in ``attrs["accuracy"]``.

    Raises
    ------
    pipeline.errors.SpecError, pipeline.errors.InputError
        Invalid sweep or argument (the message names the field and the value).
    pipeline.errors.SchedulerLost, pipeline.errors.SweepBusy, OSError
        As the command line's exit statuses 5, 3 and 4.
    """
    from . import provenance
    from .accuracy import accuracy_rounds
    from .run import run_in_memory

    _check_options(workers, memory_limit)
    log = log or (lambda *_: None)
    call = _call("run_sweep", spec=str(spec) if isinstance(spec, (str, Path)) else type(spec).__name__,
                 out=None if out is None else str(out), scheduler=_scheduler_label(scheduler))
    if out is not None:  # it resolves, plans and checks the scheduler itself
        res = run_sweep_to_folder(spec, out, options=RunOptions(
            scheduler=scheduler or "local", progress=progress, workers=workers, memory_limit=memory_limit,
            replace=replace, log=log, command=call))
        return read_dataset(res.dataset_path)
    source = resolve_source(spec)
    sweep = source.sweep
    plan = plan_sweep(sweep)
    scheduler = "sync" if scheduler is None else scheduler
    _check_scheduler(scheduler)
    client, own = _client_for(scheduler, workers, memory_limit, log)
    attrs = provenance.attrs(f"q-model sweep {sweep.name}", call)
    attrs.update(sweep_yaml=source.text, sweep_hash=source.hash)  # the spec's, whatever the rounds add
    try:
        def run_once(p):
            return run_in_memory(p, attrs=attrs, client=client, progress=progress), None

        if sweep.targets():
            ds, _ = accuracy_rounds(plan, run_once, log)
        else:
            ds, _ = run_once(plan)
    finally:
        if client is not None and client is not scheduler:
            client.close()
            if own is not None:
                own.close()
    return ds


def _client_for(scheduler, workers: int | None, memory_limit: str | None, log):
    """``(client, own cluster)`` of an in-memory run: none for ``"sync"``; a private LocalCluster
    for ``"local"``; the given ``distributed.Client``, or one connected to an address."""
    if scheduler == "sync":
        return None, None
    from distributed import Client

    if isinstance(scheduler, Client):
        return scheduler, None
    if scheduler == "local":
        from .cluster import connect_client

        client, own, _ = connect_client(workers, None, log, memory_limit=memory_limit)
        return client, own
    from .cluster import connect

    return connect(scheduler), None


def run_sweep_to_folder(spec, out: str | Path, *, options: RunOptions | None = None, plan: Plan | None = None,
                        **option_values):
    """Run a sweep into ``out`` (resumable task files and ``<out>/<name>/dataset.nc``) and say
    what happened: the :class:`~pipeline.run.SweepResult` (tasks run and reused, failures, CPU
    and wall time, the dataset's path).  :func:`run_sweep` with ``out`` and the command line's
    ``sweep`` both come here.  ``spec`` as :func:`run_sweep`, or the
    :class:`~pipeline.spec.SweepSource` a caller has already read, with its ``plan`` (then
    neither is made again); ``options`` a :class:`~pipeline.run.RunOptions`, or its fields as
    keywords (``scheduler``, ``workers``, ``memory_limit``, ``progress``, ``lost_timeout``,
    ``replace``, ``command``, ``log``, ``on_submitted``)."""
    from .accuracy import run_to_targets
    from .run import run_plan

    if options is None:
        defaults = {"log": lambda *_: None}
        options = RunOptions(**(defaults | {k: v for k, v in option_values.items() if v is not None}))
    elif option_values:
        raise TypeError(f"run_sweep_to_folder: options and {sorted(option_values)} given together")
    _check_options(options.workers, options.memory_limit)
    source = resolve_source(spec)
    if plan is None or plan.sweep is not source.sweep:
        plan = plan_sweep(source.sweep)
    _check_scheduler(options.scheduler)
    if options.command == RunOptions.command:  # not named by the caller: the call itself
        options = replace(options, command=_call(
            "run_sweep_to_folder", spec=str(spec) if isinstance(spec, (str, Path)) else type(spec).__name__,
            out=str(out), scheduler=_scheduler_label(options.scheduler)))
    return (run_to_targets if source.sweep.targets() else run_plan)(plan, Path(out), source, options)


def _check_options(workers, memory_limit) -> None:
    """The local cluster's size and memory, checked before anything starts (``workers=-1`` used
    to start no worker and wait ``lost_timeout`` for one)."""
    from .inputs import memory_size, positive_int

    if workers is not None:
        positive_int(workers, "workers", maximum=1024)
    if memory_limit is not None:
        memory_size(memory_limit, "memory_limit")


def _scheduler_label(scheduler) -> str | None:
    return scheduler if scheduler is None or isinstance(scheduler, str) else type(scheduler).__name__


def _check_scheduler(scheduler) -> None:
    if isinstance(scheduler, str):
        return
    from distributed import Client

    if not isinstance(scheduler, Client):
        raise InputError(f"scheduler: 'sync', 'local', an address or a distributed.Client, "
                         f"got {type(scheduler).__name__}")


def report(dataset, out: str | Path, replace: bool = False) -> Path:
    """Write the HTML/PNG/CSV report of ``dataset`` (a Dataset, or the path of a ``dataset.nc``,
    checked as the command line checks it) under ``out``; returns ``out/index.html``.  A folder
    holding the report of another dataset is :class:`~pipeline.errors.InputError` unless
    ``replace``; anything but a sweep's dataset is refused, naming what it lacks."""
    import xarray as xr

    from .dataset import check_sweep_dataset, load_dataset
    from .reporting import make_report

    if not isinstance(dataset, xr.Dataset):
        return make_report(load_dataset(dataset), Path(out), dataset_file=dataset, replace=replace)
    check_sweep_dataset(dataset, "report")
    return make_report(dataset, Path(out), replace=replace)


def _lattice(lattice: str, L: int, boundary):
    from .model import make_lattice

    try:
        return make_lattice(lattice, int(L), boundary)
    except ValueError as e:
        raise InputError(f"lattice {lattice!r}, L {L!r}, boundary {boundary!r}: {e}") from None


def _qdist(q_dist):
    from .model import parse_q_dist

    try:
        return parse_q_dist(q_dist)
    except ValueError as e:
        raise InputError(f"q_dist {q_dist!r}: {e}") from None


def exact(lattice: str = "chain", L: int = 32, *, boundary="absorbing", q_dist="uniform", w0: float = 1.0,
          depths: Sequence[int] | None = None) -> xr.Dataset:
    """Exact first and second moments of one point (no Monte Carlo).

    ``depths=None``: the stationary state (absorbing walls), one entry per layer parity;
    else the transient at those depths (layers).  Variables (weights in the units of ``w0``):
    ``mean_weight`` (W, eq. c1), ``weight_variance`` (Delta W^2), ``mean_local_variance``,
    ``nn_covariance``, ``absorbed`` (per layer) and the mean ``profile`` over the beads."""
    import xarray as xr

    from .inputs import positive_float
    from .model.exact import max_sites, stationary, transient

    from .model.exact import site_limit
    from .model.lattice import approx_sites

    widest = site_limit(lattice, depths is None)
    try:
        too_many = approx_sites(lattice, L) > 1.05 * widest
    except (ValueError, TypeError) as e:
        raise InputError(f"lattice {lattice!r}, L {L!r}: {e}") from None
    if too_many:  # before any array is allocated
        raise InputError(f"L {L}: ~{approx_sites(lattice, L):.3g} beads per layer; the exact method stops at {widest}")
    lat = _lattice(lattice, L, boundary)
    q = _qdist(q_dist)
    positive_float(w0, "w0")
    limit = max_sites(lat, depths is None)
    if lat.n_sites > limit:
        raise InputError(f"L {L}: {lat.n_sites} beads per layer; the exact method stops at {limit} here")
    if depths is None:
        if not lat.absorbing:
            raise InputError("depths: no stationary state with periodic boundaries; give depths")
        res, dim = stationary(lat, q, w0), "parity"
    else:
        res, dim = transient(lat, q, w0, list(_depths(depths))), "depth"
    n = max(m.mean.size for m in res)
    prof = np.full((len(res), n), np.nan)
    for k, m in enumerate(res):
        prof[k, : m.mean.size] = m.mean
    W, W2 = {"units": units.WEIGHT}, {"units": units.power(units.WEIGHT, 2)}
    coords = {dim: (dim, [m.depth for m in res], {"units": units.DEPTH}), "site": np.arange(n)}
    return xr.Dataset({
        "mean_weight": (dim, [m.mean_weight for m in res], {"long_name": "mean weight per bead W", **W}),
        "weight_variance": (dim, [m.weight_variance for m in res], {"long_name": "Delta W^2 = Var W", **W2}),
        "mean_local_variance": (dim, [m.mean_local_variance for m in res], W2),
        "nn_covariance": (dim, [m.nn_covariance for m in res], W2),
        "absorbed": (dim, [m.absorbed for m in res], {"long_name": "weight absorbed by the walls per layer", **W}),
        "profile": ((dim, "site"), prof, {"long_name": "mean weight of each bead", **W}),
    }, coords=coords, attrs={**_provenance("exact", "exact moments", lattice=lattice, L=L, boundary=boundary,
                                           q_dist=q.label, w0=w0, depths=depths),
                             "lattice": lattice, "L": int(L), "boundary": str(boundary), "q_dist": q.label,
                             "w0": float(w0), "method": "exact"})


def simulate(lattice: str = "chain", L: int = 32, *, boundary="absorbing", q_dist="uniform", w0: float = 1.0,
             realisations: int = 256, depths: Sequence[int] | None = None, seed: int = 0) -> xr.Dataset:
    """Monte Carlo of one point, in memory: each realisation's mean weight ``W_r(t)`` (eq. c1)
    at ``depths`` (default: 24 depths up to ``3 L^2``), and its mean and spread.

    Variables: ``realisation_weight`` (realisation, depth), ``mean_weight`` and its standard
    error (over realisations), ``weight_variance`` (Delta W^2, eq. c2), ``absorbed``."""
    import xarray as xr

    from .inputs import positive_float, positive_int
    from .model import Observables, simulate as engine_simulate

    lat = _lattice(lattice, L, boundary)
    q = _qdist(q_dist)
    positive_float(w0, "w0")
    positive_int(realisations, "realisations")
    if depths is None:
        depths = np.unique(np.geomspace(1, 3 * L * L, 24).astype(int))
    depths = _depths(depths)
    st = engine_simulate(lat, q, float(w0), Observables(depths=depths), range(realisations), seed=int(seed))
    W = st.mean_weight
    R = W.shape[0]
    U, U2 = {"units": units.WEIGHT}, {"units": units.power(units.WEIGHT, 2)}
    return xr.Dataset({
        "realisation_weight": (("realisation", "depth"), W,
                               {"long_name": "W_r(t): mean weight per bead of one realisation", **U}),
        "mean_weight": ("depth", W.mean(0), {"long_name": "W(t)", **U}),
        "mean_weight_se": ("depth", W.std(0, ddof=1) / np.sqrt(R) if R > 1 else np.full(W.shape[1], np.nan), U),
        "weight_variance": ("depth", W.var(0, ddof=1) if R > 1 else np.full(W.shape[1], np.nan),
                            {"long_name": "Delta W^2(t) over realisations", **U2}),
        "absorbed": ("depth", st.absorbed.mean(0), U),
    }, coords={"depth": ("depth", list(depths), {"units": units.DEPTH}), "realisation": np.arange(R)},
        attrs={**_provenance("simulate", "Monte Carlo", lattice=lattice, L=L, boundary=boundary, q_dist=q.label,
                             w0=w0, realisations=realisations, depths=list(depths), seed=seed),
               "lattice": lattice, "L": int(L), "boundary": str(boundary), "q_dist": q.label, "w0": float(w0),
               "seed": int(seed), "method": "monte_carlo"})


def _depths(depths) -> tuple[int, ...]:
    """Sorted distinct depths (layers), each a whole number in ``[0, plan.MAX_DEPTH]``."""
    from .plan import MAX_DEPTH

    out = set()
    for t in np.atleast_1d(np.asarray(depths, dtype=object)).ravel():
        try:
            ok = float(t) == int(t) and 0 <= int(t) <= MAX_DEPTH
        except (TypeError, ValueError, OverflowError):
            ok = False
        if not ok:
            raise InputError(f"depths: whole layers in [0, {MAX_DEPTH:.0e}], got {t!r}")
        out.add(int(t))
    if not out:
        raise InputError("depths: give at least one depth (layers)")
    return tuple(sorted(out))


def _provenance(function: str, what: str, **call) -> dict:
    """The global attributes of every output (:func:`pipeline.provenance.attrs`) for a call of
    ``pipeline.<function>`` (``what`` it computes): its arguments are its ``history``."""
    from . import provenance

    args = ", ".join(f"{k}={v!r}" for k, v in call.items())
    return provenance.attrs(f"q-model {what}: {call['lattice']} L = {call['L']} {call['boundary']}",
                            f"pipeline.{function}({args})")
