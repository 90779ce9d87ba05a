"""Choose Numba's CPU target before Numba is imported.

LLVM treats AVX-512 hosts as preferring 256-bit vectors; the kernels, whose inner loops run over
32 realisations, are 24-31 % faster with 512-bit vectors (shared/notes/kernel-performance.md).
Every process that loads the kernels (Dask workers too) imports this module first, so they all use
the same target and share Numba's on-disk cache.  A user's own ``NUMBA_CPU_FEATURES`` wins.
"""

import os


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
