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
