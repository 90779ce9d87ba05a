"""q-model force-fluctuation pipeline: sweep spec -> plan -> tasks -> kernel -> statistics -> dataset -> report.

The Python API (:mod:`pipeline.api`)::

    import pipeline
    ds = pipeline.run_sweep("smoke")            # a shipped sweep, in memory, in this process
    pipeline.report(ds, "reports/smoke")        # HTML/PNG/CSV
    ex = pipeline.exact("chain", 64)            # exact stationary moments of one point
    mc = pipeline.simulate("chain", 64, realisations=128)
    p = pipeline.point(ds, L=32, boundary="absorbing")   # one point, depth indexed
    t = pipeline.analyse(ds)                    # every scene's results, one record per family and size

Errors are the typed exceptions of :mod:`pipeline.errors`.
"""

from .version import __version__

_API = ("run_sweep", "report", "exact", "simulate", "resolve_sweep")
_DATASET = ("load_dataset", "open_tasks", "point", "combine")
__all__ = ["__version__", *_API, *_DATASET, "analyse", "load_sweep", "shipped_sweeps", "errors", "units"]


def __getattr__(name):
    # lazy: `python -m pipeline --help` and `import pipeline` should not pay for numba and xarray
    if name in _API:
        from . import api

        return getattr(api, name)
    if name in _DATASET:
        from . import dataset

        return getattr(dataset, name)
    if name == "analyse":
        from .analysis.table import analyse

        return analyse
    if name in ("load_sweep", "shipped_sweeps"):
        from . import spec

        return getattr(spec, name)
    if name in ("errors", "units"):
        import importlib

        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'pipeline' has no attribute {name!r}")
