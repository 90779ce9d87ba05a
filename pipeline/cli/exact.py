"""``python -m pipeline exact``: exact moments of one parameter point, printed and as JSON."""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from ..errors import ExitStatus, printable
from ..inputs import InputError, positive_float, positive_int, writable_file
from ..model import make_lattice, parse_q_dist
from ..model.lattice import approx_sites
from ..model.records import check_weights
from ..model.exact import (MAX_EXACT_SITES, MAX_SEPARABLE_SITES, MAX_SYMMETRIC_SITES, max_sites, site_limit,
                           stationary, transient)
from ..spec import LatticeSpec
from ..store import atomic_path


MAX_SECONDS = 3600.0  # refuse a march estimated longer than this, rather than start it
_SECONDS_PER_ENTRY_LAYER = 4e-9  # covariance march, measured: 0.57 ms per layer at n = 400


def _lattice_name(d: int, N: int, geometry: str) -> str:
    return LatticeSpec(d=d, N=N, geometry=geometry).name()


def _parse_depths(depths: str) -> list[int]:
    out = []
    for x in depths.split(","):
        if not x.strip():
            continue
        try:
            t = int(x)
        except ValueError:
            raise InputError(f"--depths: {x.strip()!r} is not an integer depth (layers)") from None
        if t < 0:
            raise InputError(f"--depths: depth {t} is negative")
        out.append(t)
    if not out:
        raise InputError(f"--depths {depths!r}: no depth given (e.g. --depths 100,1000)")
    return out


def _checked(L, boundary, q_dist, d, N, geometry, w0, depths, json_path, lattice=None):
    """The validated options: (lattice name, lattice, q, depths or None); :class:`InputError`
    naming the option otherwise."""
    positive_int(L, "--L")
    positive_float(w0, "--w0")
    N = N if N is not None else 2**d  # the hypercubic silo of d (the chain, the box, box3, box4)
    if lattice is not None:
        name = lattice
    else:
        try:
            name = _lattice_name(d, N, geometry)
        except ValueError as e:
            raise InputError(f"--d {d} --N {N} --geometry {geometry}: {str(e).splitlines()[-1]}") from None
    boundary = _boundary(boundary)
    widest = site_limit(name, depths is None)
    if approx_sites(name, L) > 1.05 * widest:  # refused from the size alone: L = 1e9 would allocate GiB first
        raise InputError(f"--L {L}: {name} has ~{approx_sites(name, L):.3g} beads per layer; the exact method "
                         f"stores an n x n covariance and stops at {widest} beads")
    try:
        lat = make_lattice(name, L, boundary)
    except ValueError as e:
        raise InputError(f"--L {L}: {e}") from None
    ds = _parse_depths(depths) if depths is not None else None
    limit = max_sites(lat, ds is None)
    if lat.n_sites > limit:
        raise InputError(f"--L {L}: {name} has {lat.n_sites} beads per layer; the exact method stores an "
                         f"n x n covariance and stops at {limit} beads"
                         + (f" (its stationary state, --stationary: {MAX_SEPARABLE_SITES})"
                            if limit == MAX_EXACT_SITES and name == "box" else
                            f" (its stationary state, --stationary: {MAX_SYMMETRIC_SITES})"
                            if limit == MAX_EXACT_SITES and name == "disk" else ""))
    q = _q_dist(q_dist)
    if ds is None and not lat.absorbing:
        raise InputError("--stationary: no stationary state with periodic boundaries "
                         "(W grows as w0 (t + 1)); give --depths")
    try:
        check_weights(lat, w0, max(ds) if ds is not None else math.inf)
    except ValueError as e:
        raise InputError(f"--{e}") from None
    if ds is not None:
        seconds = max(ds) * lat.n_sites**2 * _SECONDS_PER_ENTRY_LAYER
        if seconds > MAX_SECONDS:
            raise InputError(f"--depths: marching the covariance to depth {max(ds)} on {lat.n_sites} beads "
                             f"would take ~{seconds / 3600:.2g} h (the limit is {MAX_SECONDS / 3600:g} h); "
                             f"use --stationary or Monte Carlo")
    else:
        from ..machine import machine_memory_bytes, usable_memory_bytes
        from ..rates import stationary_estimate, stationary_fits

        seconds, need = stationary_estimate(lat)
        ram = machine_memory_bytes()
        if seconds > MAX_SECONDS or not stationary_fits(lat, usable_memory_bytes()):
            have = f"; this machine has {ram / 2**30:.1f} GiB" if ram else ""
            raise InputError(f"--stationary: the stationary solve of {name} L = {L} ({lat.n_sites} beads) would "
                             f"take ~{seconds / 60:.2g} min and ~{need / 2**30:.2g} GiB{have} (limits: "
                             f"{MAX_SECONDS / 3600:g} h, 80 % of the memory)")
    if json_path:
        writable_file(json_path, "--json")
    return name, lat, q, ds


def _boundary(text: str) -> tuple[str, ...]:
    """``absorbing``, ``periodic`` or one per axis (``absorbing,periodic``), as a sweep file's."""
    parts = tuple(x.strip() for x in str(text).replace("+", ",").split(",") if x.strip())
    if not parts or any(b not in ("absorbing", "periodic") for b in parts):
        raise InputError(f"--boundary {text!r}: absorbing, periodic, or one per axis joined by ','")
    return parts


def _q_dist(text: str):
    """A q-distribution in any form a sweep file takes: a name or label, or the mapping form."""
    import yaml

    from ..spec import QDistSpec

    value = text
    if str(text).strip().startswith("{"):
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError as e:
            raise InputError(f"--q-dist {text!r}: not a mapping ({e})") from None
        from pydantic import ValidationError

        try:
            value = QDistSpec.model_validate(value).model_dump(exclude_none=True)
        except ValidationError as e:
            why = "; ".join(f"{'.'.join(map(str, x['loc'])) or 'value'}: {x['msg']}" for x in e.errors())
            raise InputError(f"--q-dist {text!r}: {why}") from None
    try:
        return parse_q_dist(value)
    except ValueError as e:
        raise InputError(f"--q-dist {text!r}: {e}") from None


def _argv(L, boundary, q_dist, d, N, geometry, w0, depths, lattice=None) -> list[str]:
    """The options that name this computation, as typed on the command line."""
    out = ["--L", str(L), "--boundary", boundary, "--q-dist", q_dist]
    if lattice is not None:
        out += ["--lattice", lattice]
    else:
        out += ["--d", str(d)]
        if N is not None:
            out += ["--N", str(N)]
        if d == 2:
            out += ["--geometry", geometry]
    out += ["--w0", repr(float(w0))]
    return out + (["--depths", depths] if depths is not None else ["--stationary"])


def exact_command(L: int, boundary: str, q_dist: str, *, d: int = 1, N: int | None = None,
                  geometry: str = "box", w0: float = 1.0, stationary_only: bool = False,
                  depths: str | None = None, json_path: str | None = None, lattice: str | None = None) -> int:
    """``python -m pipeline exact``; returns the exit status (:mod:`pipeline.errors`).  ``lattice``:
    the sweep files' name of the lattice, in place of ``d``, ``N``, ``geometry``."""
    try:
        name, lat, q, ds = _checked(L, boundary, q_dist, d, N, geometry, w0, depths, json_path, lattice)
    except InputError as e:
        print(f"error: {printable(e)}", file=sys.stderr)
        return ExitStatus.INVALID
    try:
        t0 = time.perf_counter()
        if ds is None:
            res = stationary(lat, q, w0)
            rows = [{"parity": m.depth, "saturation_weight": m.mean_weight, "weight_variance": m.weight_variance,
                     "mean_local_variance": m.mean_local_variance, "nn_covariance": m.nn_covariance,
                     "absorbed": m.absorbed, "profile": m.mean.tolist(),
                     "local_variance": m.local_variance.tolist()} for m in res]
            out = {k: float(np.mean([r[k] for r in rows])) for k in
                   ("saturation_weight", "weight_variance", "mean_local_variance", "absorbed")}
            out.update(profile=rows[0]["profile"], per_parity=rows)
        else:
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
    except (ValueError, RuntimeError) as e:  # a solver that did not converge: not the user's input
        print(f"error: exact moments of {name} L={L} {boundary} q={q.label}: {e}", file=sys.stderr)
        return ExitStatus.TASKS_FAILED
    out.update(lattice=name, L=L, boundary=boundary, q_dist=q.label, w0=w0, seconds=seconds)
    from ..provenance import attrs

    out["provenance"] = attrs(f"q-model exact moments: {name} L = {L} {boundary} q = {q.label} w0 = {w0:g}",
                              "python -m pipeline exact " + " ".join(_argv(L, boundary, q_dist, d, N, geometry, w0,
                                                                           depths, lattice)))
    print(f"exact moments: {name} L={L} {boundary} q={q.label} w0={w0:g} ({seconds:.2f} s)")
    if "depths" in out:
        print(f"{'t':>9} {'W(t)':>14} {'DeltaW^2':>14} {'<local var>':>14} {'absorbed':>14}")
        for i, t in enumerate(out["depths"]):
            print(f"{t:9d} {out['mean_weight'][i]:14.8g} {out['weight_variance'][i]:14.8g} "
                  f"{out['mean_local_variance'][i]:14.8g} {out['absorbed'][i]:14.8g}")
    else:
        Ls, zeta2 = lat.scale_length, 4 - lat.d  # Delta W^2 ~ L_s^(2 zeta), zeta = (4 - d)/2
        out.update(scale_length=Ls, saturation_weight_scaled=out["saturation_weight"] / (w0 * Ls**2),
                   weight_variance_scaled=out["weight_variance"] / (w0**2 * Ls**zeta2))
        print(f"  scale length L_s       = {Ls:.6g}   ({'R_eff' if name == 'disk' else 'the wall span L_w'})")
        print(f"  saturation weight W_s  = {out['saturation_weight']:.12g}   "
              f"(W_s / (w0 L_s^2) = {out['saturation_weight_scaled']:.6g})")
        print(f"  Delta W^2 (stationary) = {out['weight_variance']:.12g}   "
              f"(/ (w0^2 L_s^{zeta2}) = {out['weight_variance_scaled']:.6g}: d = {lat.d}, Delta W^2 ~ L_s^(4 - d))")
        print(f"  mean local variance    = {out['mean_local_variance']:.12g}")
        print(f"  absorbed per layer     = {out['absorbed']:.12g}")
    if json_path:
        try:
            with atomic_path(Path(json_path)) as tmp:
                tmp.write_text(json.dumps(out, indent=1))
        except OSError as e:
            print(f"error: cannot write --json {json_path}: {e}", file=sys.stderr)
            return ExitStatus.IO
    return ExitStatus.OK
