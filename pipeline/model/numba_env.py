"""Choose Numba's CPU target before Numba is imported.

LLVM treats AVX-512 hosts as preferring 256-bit vectors; the kernels, whose inner loops run over
32 realisations, are 24-31 % faster with 512-bit vectors (shared/notes/kernel-performance.md).
Every process that loads the kernels (Dask workers too) imports this module first, so they all use
the same target and share Numba's on-disk cache.  A user's own ``NUMBA_CPU_FEATURES`` wins.
"""

import hashlib
import os
from pathlib import Path

_MODEL = Path(__file__).resolve().parent


def _configure() -> None:
    if "NUMBA_CPU_FEATURES" in os.environ or "numba" in os.sys.modules:
        return
    try:
        import llvmlite.binding as llvm

        features = llvm.get_host_cpu_features().flatten()
    except Exception:  # pragma: no cover - exotic llvmlite builds
        return
    if "+avx512f" in features:
        os.environ["NUMBA_CPU_FEATURES"] = features + ",-prefer-256-bit"


_configure()


def harden_cache() -> None:
    """Make Numba recompile, instead of raising, when its on-disk cache is corrupt (a garbage or
    truncated ``.nbi`` index or ``.nbc`` data file under ``NUMBA_CACHE_DIR``, e.g. from a full disk
    or a killed writer): Numba 0.59-0.61 let ``UnpicklingError``/``EOFError``/``ValueError`` from
    those files escape from every kernel call.  A corrupt index reads as empty (the kernel is
    compiled and the index rewritten); a corrupt data file as a missing entry.  Called by the
    modules that define kernels, once Numba is being imported anyway; idempotent."""
    from numba.core import caching

    cls = caching.IndexDataCacheFile
    if getattr(cls, "_qmodel_hardened", False):
        return
    load_index, load_data = cls._load_index, cls._load_data

    def _load_index(self):
        try:
            return load_index(self)
        except Exception:  # noqa: BLE001 - any unreadable index is no index
            return {}

    def _load_data(self, name):
        try:
            return load_data(self, name)
        except OSError:
            raise  # numba's own answer to a vanished file: the entry is missing
        except Exception as e:  # noqa: BLE001 - an unreadable entry is a missing one
            raise OSError(f"unreadable Numba cache entry {name}: {type(e).__name__}") from e

    cls._load_index, cls._load_data = _load_index, _load_data
    cls._qmodel_hardened = True

    # A cached kernel's entry is keyed by its own file's stamp; the kernels of model/ inline
    # functions and compile-time constants of their sibling files (streams, fractions, beta_table,
    # qdist, records), whose edits would otherwise be served stale from the cache.
    mixin = caching._SourceFileBackedLocatorMixin
    own_stamp = mixin.get_source_stamp

    def get_source_stamp(self):
        if Path(self._py_file).resolve().parent == _MODEL:
            return model_stamp()
        return own_stamp(self)

    mixin.get_source_stamp = get_source_stamp


def model_stamp() -> bytes:
    """SHA-256 over the source of every module of ``model/``: the stamp of each of their cached
    kernels, so that an edit to any of them recompiles all."""
    files = sorted(_MODEL.glob("*.py"))
    key = tuple((f.name, f.stat().st_mtime_ns, f.stat().st_size) for f in files)
    return _stamp(key)


_STAMPS: dict = {}


def _stamp(key: tuple) -> bytes:
    if key not in _STAMPS:
        h = hashlib.sha256()
        for name, _, _ in key:
            h.update(name.encode() + b"\0" + (_MODEL / name).read_bytes())
        _STAMPS[key] = h.digest()
    return _STAMPS[key]
