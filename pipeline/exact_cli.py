"""``python -m pipeline exact``: exact moments of one parameter point, printed and as JSON."""

from __future__ import annotations

import json
import sys
import time

import numpy as np

from .model import make_lattice, parse_q_dist
from .model.exact import stationary, transient
from .spec import LatticeSpec


def _lattice_name(d: int, N: int, geometry: str) -> str:
    return LatticeSpec(d=d, N=N, geometry=geometry).name()


def exact_command(L: int, boundary: str, q_dist: str, d: int = 1, N: int | None = None,
                  geometry: str = "box", w0: float = 1.0, stationary_only: bool = False,
                  depths: str | None = None, json_path: str | None = None) -> int:
    try:
        N = N if N is not None else (2 if d == 1 else 4)
        name = _lattice_name(d, N, geometry)
        lat = make_lattice(name, L, boundary)
        q = parse_q_dist(q_dist)
        t0 = time.perf_counter()
        if stationary_only or depths is None:
            res = stationary(lat, q, w0)
            rows = [{"parity": m.depth, "saturation_weight": m.mean_weight, "weight_variance": m.weight_variance,
                     "mean_local_variance": m.mean_local_variance, "nn_covariance": m.nn_covariance,
                     "absorbed": m.absorbed, "profile": m.mean.tolist(),
                     "local_variance": m.local_variance.tolist()} for m in res]
            out = {k: float(np.mean([r[k] for r in rows])) for k in
                   ("saturation_weight", "weight_variance", "mean_local_variance", "absorbed")}
            out.update(profile=rows[0]["profile"], per_parity=rows)
        else:
            ds = [int(x) for x in depths.split(",") if x.strip()]
            res = transient(lat, q, w0, ds)
            out = {"depths": [m.depth for m in res],
                   "mean_weight": [m.mean_weight for m in res],
                   "weight_variance": [m.weight_variance for m in res],
                   "mean_local_variance": [m.mean_local_variance for m in res],
                   "nn_covariance": [m.nn_covariance for m in res],
                   "absorbed": [m.absorbed for m in res],
                   "profile": [m.mean.tolist() for m in res]}
            if lat.absorbing:
                out["saturation_weight"] = None
        seconds = time.perf_counter() - t0
    except (ValueError, RuntimeError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    out.update(lattice=name, L=L, boundary=boundary, q_dist=q.label, w0=w0, seconds=seconds)
    print(f"exact moments: {name} L={L} {boundary} q={q.label} w0={w0:g} ({seconds:.2f} s)")
    if "depths" in out:
        print(f"{'t':>9} {'W(t)':>14} {'DeltaW^2':>14} {'<local var>':>14} {'absorbed':>14}")
        for i, t in enumerate(out["depths"]):
            print(f"{t:9d} {out['mean_weight'][i]:14.8g} {out['weight_variance'][i]:14.8g} "
                  f"{out['mean_local_variance'][i]:14.8g} {out['absorbed'][i]:14.8g}")
    else:
        print(f"  saturation weight W_s  = {out['saturation_weight']:.12g}   (W_s / L^2 = {out['saturation_weight'] / L**2:.6g})")
        print(f"  Delta W^2 (stationary) = {out['weight_variance']:.12g}   (/ L^3 = {out['weight_variance'] / L**3:.6g})")
        print(f"  mean local variance    = {out['mean_local_variance']:.12g}")
        print(f"  absorbed per layer     = {out['absorbed']:.12g}")
    if json_path:
        with open(json_path, "w") as f:
            json.dump(out, f, indent=1)
    return 0
