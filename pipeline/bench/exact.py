"""``python -m pipeline bench exact``: the exact method's speed and reach.

- The covariance march of the chain and chain3 with walls by contiguous shifts
  (``exact.LayerMaps.march``: the chain two layers per pass, chain3 one) against the general sparse
  layer step it replaced for them (``exact.LayerMaps.step``), per layer, the least CPU time of three
  alternating repeats, the largest difference of their covariances, and the planner's estimate
  (:func:`pipeline.rates.march_cost`, calibrated by ``bench rates``) beside them.
- The stationary solve (``exact.stationary``) of the square box and the hypercubic box3 and box4
  (separable: product eigenbasis) and the disk (D4-adapted basis), wall seconds beside the estimate the planner and ``exact
  --stationary`` use, and, up to the general solve's reach at moderate cost, the general solve of
  the same lattice in the same run (its seconds, the speed-up, the largest difference).
"""

from __future__ import annotations

import time

MARCH_SIZES = (100, 200, 300, 400)
STATIONARY_SIZES = {"box": (32, 48, 64, 96, 128), "disk": (16, 24, 32, 48, 64), "box3": (12, 16, 20, 24),
                    "box4": (6, 8, 9, 11)}
GENERAL_UP_TO = 2000
"""Beads per layer up to which the general solve is timed beside the structured one."""


def bench_march(*, quick: bool = False, log=print) -> list[dict]:
    import numpy as np

    from ..rates import covariance_layer_seconds, fastest_cpu_seconds, march_cost, march_setup

    rows = []
    for name, L in [(name, L) for name in ("chain", "chain3") for L in ((50, 100) if quick else MARCH_SIZES)]:
        lat, layers, start = march_setup(name, L)
        n_layers = max(200, int(4e7 / L**2))  # enough that copying K in and out is small

        def general():
            m, K = start.mean, start.cov
            for t in range(n_layers):
                m, K = layers.step(t % lat.n_parity, m, K, 1.0)
            return K

        def shift():
            return layers.march(0, n_layers, start.mean, start.cov, 1.0)[1]

        t_general, t_shift = float("inf"), float("inf")
        for _ in range(3):  # alternating: a change of the machine's load reaches both alike
            t_general = min(t_general, fastest_cpu_seconds(general, 1))
            t_shift = min(t_shift, fastest_cpu_seconds(shift, 1))
        K1, K2 = general(), shift()
        diff = float(np.abs(K1 - K2).max() / np.abs(K1).max())
        row = {"lattice": name, "L": L, "layers": n_layers,
               "general_ms_per_layer": 1e3 * t_general / n_layers, "shift_ms_per_layer": 1e3 * t_shift / n_layers,
               "speedup": t_general / t_shift, "max_relative_difference": diff,
               "planner_ms_per_layer": 1e3 * covariance_layer_seconds(lat, march_cost())}
        rows.append(row)
        log(f"march {name} L={L}: general {row['general_ms_per_layer']:.4f} ms/layer, shifts "
            f"{row['shift_ms_per_layer']:.4f} ms/layer: {row['speedup']:.2f}x; difference {diff:.1e}; "
            f"planner {row['planner_ms_per_layer']:.4f}")
    return rows


def bench_stationary(*, quick: bool = False, log=print) -> list[dict]:
    import numpy as np

    from ..model import QDist, make_lattice
    from ..model import exact
    from ..rates import stationary_estimate

    sizes = {"box": (16, 24), "disk": (8, 12), "box3": (6, 8), "box4": (4, 5)} if quick else STATIONARY_SIZES
    rows = []
    for name, Ls in sizes.items():
        for L in Ls:
            lat = make_lattice(name, L, "absorbing")
            t0 = time.perf_counter()
            fast = exact.stationary(lat, QDist("uniform"), 1.0)
            seconds = time.perf_counter() - t0
            est_s, est_bytes = stationary_estimate(lat)
            row = {"lattice": name, "L": L, "beads": lat.n_sites, "seconds": seconds,
                   "estimated_seconds": est_s, "estimated_bytes": est_bytes}
            text = ""
            if lat.n_sites <= GENERAL_UP_TO:
                t0 = time.perf_counter()
                general = exact.stationary(lat, QDist("uniform"), 1.0, structure=False)
                row["general_seconds"] = time.perf_counter() - t0
                row["speedup"] = row["general_seconds"] / seconds
                row["max_relative_difference"] = max(
                    float(np.abs(a.cov - b.cov).max() / np.abs(b.cov).max()) for a, b in zip(fast, general))
                text = (f"; general solve {row['general_seconds']:.2f} s ({row['speedup']:.1f}x), "
                        f"difference {row['max_relative_difference']:.1e}")
            del fast
            rows.append(row)
            log(f"stationary {name} L={L} ({lat.n_sites} beads): {seconds:.2f} s (estimate {est_s:.2f} s, "
                f"{est_bytes / 2**30:.2f} GiB){text}")
    return rows


def bench_exact(*, quick: bool = False, log=print) -> dict:
    return {"march": bench_march(quick=quick, log=log), "stationary": bench_stationary(quick=quick, log=log)}
