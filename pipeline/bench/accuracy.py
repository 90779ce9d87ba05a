"""``python -m pipeline bench accuracy``: error against cost for every quantity the scenes report.

Configuration: the chain (d = 1, N = 2), absorbing walls, uniform q, ``w0 = 1``, two sizes (for
zeta).  Exact values come from the exact-moment method (``model/exact.py``): ``W_s`` and the
stationary ``Delta W^2`` by direct solves, ``b = c = 4`` (the exact parabola in ``x/L_w``),
``t_s`` the Janssen fit to the exact mean transient on the same depths, ``zeta`` from the exact
``Delta W^2`` of the two sizes.  The tail rate of ``P(v)`` has no exact value: its reference is
a run with 8x the largest realisation count.

Each *strategy* is a ladder of costs, each rung ``K`` independent replicas (own seeds); the error
of a quantity at a rung is the root-mean-square deviation of its replicas from the exact value,
the cost their mean CPU-seconds.  Strategies: more realisations (float64 and float32), deeper
windows at fixed realisations, single depths instead of window averages; the exact method's own
cost is reported beside them (error 0 up to rounding).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..analysis.fits import fit_janssen, fit_profile, fit_tail
from ..model import Histogram, Observables, QDist, make_lattice, simulate
from ..model import exact as exact_mod

QUANTITIES = ("W_s", "dW2", "b", "c", "t_s", "zeta", "tail_rate")
TAIL_RANGE = (1.0, 2.4)  # v = w / (w0 L^2): the exponential tail of fig. 5 with walls


@dataclass(frozen=True)
class Config:
    sizes: tuple[int, int]
    realisations: int
    window_L2: float = 2.0
    mode: str = "window"  # window | single
    dtype: str = "float64"


def _window(L: int, length_L2: float) -> tuple[int, int]:
    lat = make_lattice("chain", L, "absorbing")
    start = int(math.ceil(lat.relaxation_depth * math.log(1e3)))
    return start, start + int(round(length_L2 * L * L))


def _schedule(L: int, cfg: Config) -> tuple[tuple[int, ...], tuple[int, int]]:
    a, b = _window(L, cfg.window_L2)
    transient = np.unique(np.geomspace(1, a, 30).astype(int))
    inside = np.unique(np.linspace(a, b - 1, 20).astype(int)) if cfg.mode == "window" else np.array([b - 1])
    return tuple(int(t) for t in np.union1d(transient, inside)), (a, b)


def estimate(cfg: Config, seed: int, work: list | None = None) -> tuple[dict[str, float], float]:
    """One replica: every quantity's estimate and the CPU-seconds it cost (its site-updates are
    appended to ``work`` if given)."""
    q = QDist("uniform")
    est: dict[str, float] = {}
    dW2 = {}
    cpu = 0.0
    for L in cfg.sizes:
        lat = make_lattice("chain", L, "absorbing")
        depths, (a, b) = _schedule(L, cfg)
        stride = max(1, round(L / 8)) | 1
        hist = Histogram(0.0, 3.0, 40, 1.0 / L**2, False)
        if cfg.mode == "window":
            obs = Observables(depths=depths, window=(a, b), window_stride=stride, histogram=hist)
        else:
            obs = Observables(depths=depths, profile_depths=(b - 1,))
        c0 = time.process_time()
        st = simulate(lat, q, 1.0, obs, range(cfg.realisations), seed=seed, key=(L, 11),
                      dtype=np.dtype(cfg.dtype))
        cpu += time.process_time() - c0
        if work is not None:
            work.append(st.site_updates)
        t = np.asarray(st.depths)
        Wr = st.mean_weight
        inside = t >= a
        span = lat.wall_span
        if cfg.mode == "window":
            layers = st.window_layers.astype(float)
            prof = st.window_w.total() / (cfg.realisations * np.maximum(layers, 1)[:, None])
            xs = np.concatenate([lat.positions[p, : lat.n_active[p], 0] for p in range(lat.n_parity) if layers[p] > 0])
            ys = np.concatenate([prof[p, : lat.n_active[p]] for p in range(lat.n_parity) if layers[p] > 0])
        else:
            p = (b - 1) % lat.n_parity
            prof = st.profile_w.total()[0] / cfg.realisations
            xs, ys = lat.positions[p, : lat.n_active[p], 0], prof[: lat.n_active[p]]
        if L == cfg.sizes[0]:
            est["W_s"] = float(Wr[:, inside].mean())
            f = fit_profile(xs / span, ys / span**2, np.ones_like(ys))
            est["b"], est["c"] = f["b"], f["c"]
            est["t_s"] = fit_janssen(t.astype(float), Wr.mean(axis=0))["t_s"]
            if cfg.mode == "window":
                counts = st.histogram[1:-1].astype(float)
                edges = hist.edges
                try:
                    est["tail_rate"] = fit_tail(0.5 * (edges[1:] + edges[:-1]), counts, v_min=TAIL_RANGE[0],
                                                v_max=TAIL_RANGE[1])["lambda"]
                except ValueError:
                    est["tail_rate"] = math.nan
        dW2[L] = float(Wr[:, inside].var(axis=0, ddof=1).mean())
    L1, L2 = cfg.sizes
    est["dW2"] = dW2[L1]
    est["zeta"] = math.log(dW2[L2] / dW2[L1]) / (2 * math.log(L2 / L1))
    return est, cpu


def exact_values(sizes: tuple[int, int]) -> tuple[dict[str, float], float]:
    """The exact value of every quantity but the tail rate, and the CPU-seconds it took."""
    c0 = time.process_time()
    q = QDist("uniform")
    out: dict[str, float] = {"b": 4.0, "c": 4.0}
    dW2 = {}
    for L in sizes:
        lat = make_lattice("chain", L, "absorbing")
        moments = exact_mod.stationary(lat, q, 1.0)
        dW2[L] = float(np.mean([m.weight_variance for m in moments]))
        if L == sizes[0]:
            out["W_s"] = float(np.mean([m.mean_weight for m in moments]))
            depths, _ = _schedule(L, Config(sizes, 1))
            curve = exact_mod.mean_transient(lat, 1.0, depths)
            t = np.array([d for d, _, _ in curve], dtype=float)
            W = np.array([m.mean() for _, m, _ in curve])
            out["t_s"] = fit_janssen(t, W)["t_s"]
    out["dW2"] = dW2[sizes[0]]
    out["zeta"] = math.log(dW2[sizes[1]] / dW2[sizes[0]]) / (2 * math.log(sizes[1] / sizes[0]))
    return out, time.process_time() - c0


def _slope(cost: np.ndarray, err: np.ndarray, log_se: np.ndarray) -> tuple[float, float]:
    """Log-log slope of error against cost and its standard error, weighted least squares with
    each point's own sampling error of ``log(err)`` (``log_se``, from its replicas): a residual
    standard error from three to five points would itself be too uncertain to test against."""
    ok = np.isfinite(err) & (err > 0) & (cost > 0) & np.isfinite(log_se) & (log_se > 0)
    if ok.sum() < 3:
        return math.nan, math.nan
    x, y = np.log(cost[ok]), np.log(err[ok])
    (s, c), cov = np.polyfit(x, y, 1, w=1.0 / log_se[ok], cov="unscaled")
    return float(s), float(math.sqrt(cov[0, 0]))


def _rms_and_log_se(dev: np.ndarray) -> tuple[float, float]:
    """RMS of the replicas' deviations and the standard error of its logarithm (delta method:
    ``SE(log rms) = SE(mean dev^2) / (2 mean dev^2)``, so heavy tails count)."""
    dev = dev[np.isfinite(dev)]
    if dev.size < 2:
        return (float(np.sqrt(np.mean(dev**2))) if dev.size else math.nan), math.nan
    sq = dev**2
    m = float(sq.mean())
    return math.sqrt(m), float(sq.std(ddof=1) / math.sqrt(sq.size) / (2 * m)) if m > 0 else math.nan


def strategies(quick: bool) -> dict[str, list[Config]]:
    sizes = (12, 24) if quick else (32, 64)
    Rs = (32, 64, 128, 256) if quick else (64, 128, 256, 512, 1024)
    base = Rs[0]
    windows = (1.0, 2.0, 4.0, 8.0) if quick else (1.0, 2.0, 4.0, 8.0, 16.0)
    return {
        "realisations (float64)": [Config(sizes, R) for R in Rs],
        "realisations (float32)": [Config(sizes, R, dtype="float32") for R in Rs],
        "deeper window": [Config(sizes, base, window_L2=w) for w in windows],
        "single depth": [Config(sizes, R, mode="single") for R in Rs],
    }


def bench_accuracy(*, quick: bool = False, replicas: int | None = None, log=print) -> dict:
    """Every strategy's (CPU-seconds, error) points and fitted log-log slope, per quantity.
    ``replicas`` per rung: 8, or 40 with ``quick`` (cheap rungs; enough for the slope's standard
    error, about 0.07, to tell the ``-1/2`` law from an error floor's flatter slope)."""
    K = replicas or (40 if quick else 8)
    plan = strategies(quick)
    sizes = plan["realisations (float64)"][0].sizes
    exact, exact_cpu = exact_values(sizes)
    log(f"exact values at L = {sizes}: " + ", ".join(f"{k} = {v:.6g}" for k, v in exact.items())
        + f"  ({exact_cpu:.2f} CPU-s)")
    # the tail rate's reference: one long run
    top = plan["realisations (float64)"][-1]
    ref_cfg = Config(top.sizes, 8 * top.realisations)
    ref, ref_cpu = estimate(ref_cfg, seed=999_999)
    exact_all = dict(exact, tail_rate=ref["tail_rate"])
    log(f"tail-rate reference ({ref_cfg.realisations} realisations): {ref['tail_rate']:.4f} ({ref_cpu:.1f} CPU-s)")
    results = []
    for name, ladder in plan.items():
        rungs = []
        for i, cfg in enumerate(ladder):
            ests, cpus, work = [], [], []
            for k in range(K):
                e, c = estimate(cfg, seed=1000 * (i + 1) + k, work=work)
                ests.append(e), cpus.append(c)
            err, err_log_se = {}, {}
            for qn in QUANTITIES:
                dev = np.array([e.get(qn, math.nan) - exact_all[qn] for e in ests])
                err[qn], err_log_se[qn] = _rms_and_log_se(dev)
            rungs.append({"config": cfg.__dict__ | {"sizes": list(cfg.sizes)},
                          "cpu_seconds": float(np.mean(cpus)), "site_updates": float(sum(work)) / K,
                          "error": err, "error_log_se": err_log_se})
            log(f"  {name:24s} R={cfg.realisations:5d} window={cfg.window_L2:4g} L^2  "
                f"{np.mean(cpus):8.3f} CPU-s  " + " ".join(f"{q}={err[q]:.3g}" for q in ("b", "W_s", "zeta")))
        results.append({"strategy": name, "rungs": rungs})
    per_quantity = {}
    for qn in QUANTITIES:
        rows = []
        for res in results:
            cost = np.array([r["cpu_seconds"] for r in res["rungs"]])
            updates = np.array([r["site_updates"] for r in res["rungs"]])
            err = np.array([r["error"][qn] for r in res["rungs"]])
            log_se = np.array([r["error_log_se"][qn] for r in res["rungs"]])
            if qn == "tail_rate" and res["strategy"] == "single depth":
                continue  # no histogram without a window
            # the slope against the work (deterministic; CPU time follows it linearly, see the
            # scaling benchmark), and against the measured CPU-seconds (noisy on short runs)
            s, se = _slope(updates, err, log_se)
            sc, sce = _slope(cost, err, log_se)
            rows.append({"strategy": res["strategy"], "points": [[float(a), float(b)] for a, b in zip(cost, err)],
                         "site_updates": [float(u) for u in updates],
                         "slope": s, "slope_se": se, "slope_cpu": sc, "slope_cpu_se": sce})
        if qn != "tail_rate":
            rows.append({"strategy": "exact method", "points": [[exact_cpu, 0.0]], "slope": None, "slope_se": None,
                         "slope_cpu": None, "slope_cpu_se": None})
        per_quantity[qn] = {"exact": exact_all[qn], "strategies": rows}
    return {"sizes": list(sizes), "replicas": K, "exact": exact_all, "exact_cpu_seconds": exact_cpu,
            "tail_reference": {"realisations": ref_cfg.realisations, "cpu_seconds": ref_cpu},
            "quantities": per_quantity}


def paper_protocol(rate: float, *, log=print, replicas: int = 6) -> dict:
    """What the paper's protocol costs here, its precision, and the cheapest Monte Carlo
    configuration reaching the paper's stated precision (b, c +- 0.1; zeta +- 0.05).

    The paper: L = 50, 100, 200, 400 with 1000, 1000, 1000, 100 realisations.  Its cost is its
    site-updates (``sweeps/fig_paper.yaml``'s plan) at the measured kernel ``rate``.  The cheapest
    configuration: a pilot at L = 50, 100 (zeta from these two sizes) whose replica spread fixes
    the error per realisation; errors scale as ``R^(-1/2)``, so ``R = R_pilot (err/target)^2``.
    The exact method's finite-size zeta at the same sizes is reported beside it (bias).
    """
    from ..plan import plan_sweep
    from ..spec import load_sweep, shipped_sweeps

    plan = plan_sweep(load_sweep(shipped_sweeps()["fig_paper"])[0])
    paper_cpu = plan.site_updates / rate
    pilot = Config((50, 100), 64)
    ests, cpus = [], []
    for k in range(replicas):
        e, c = estimate(pilot, seed=77 + k)
        ests.append(e), cpus.append(c)
    sd = {q: float(np.std([e[q] for e in ests], ddof=1)) for q in ("b", "c", "zeta")}
    targets = {"b": 0.1, "c": 0.1, "zeta": 0.05}
    need = max(pilot.realisations * (sd[q] / targets[q]) ** 2 for q in targets)
    R = max(32, int(math.ceil(need / 32)) * 32)
    cheap_cpu = float(np.mean(cpus)) * R / pilot.realisations
    ex, ex_cpu = exact_values(pilot.sizes)
    out = {"paper_site_updates": plan.site_updates, "paper_cpu_seconds": paper_cpu,
           "pilot": {"sizes": list(pilot.sizes), "realisations": pilot.realisations,
                     "sd_per_replica": sd, "cpu_seconds": float(np.mean(cpus))},
           "cheapest": {"sizes": list(pilot.sizes), "realisations": R, "cpu_seconds": cheap_cpu},
           "ratio_cheapest_to_paper": cheap_cpu / paper_cpu,
           "exact_method": {"cpu_seconds": ex_cpu, "zeta_at_these_sizes": ex["zeta"],
                            "ratio_to_paper": ex_cpu / paper_cpu}}
    log(f"paper protocol: {plan.site_updates:.3g} site-updates = {paper_cpu:.1f} CPU-s at {rate:.3g}/s; "
        f"cheapest MC reaching b, c +-0.1, zeta +-0.05: L = 50, 100 with R = {R} ({cheap_cpu:.2f} CPU-s, "
        f"ratio {cheap_cpu / paper_cpu:.4f}); exact method {ex_cpu:.2f} CPU-s (finite-size zeta "
        f"{ex['zeta']:.3f} at L = 50, 100)")
    return out
