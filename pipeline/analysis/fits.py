"""Fits of the paper's scaling forms, each with its uncertainty.

All fits are weighted least squares (``scipy.optimize.curve_fit`` with ``absolute_sigma=True``)
unless a bootstrap over realisations is given; every function returns a :class:`Fit`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import optimize


@dataclass
class Fit:
    """Best-fit parameters with standard errors; ``extra`` holds fit-specific details."""

    params: dict[str, float]
    errors: dict[str, float]
    extra: dict = field(default_factory=dict)

    def __getitem__(self, k: str) -> float:
        return self.params[k]

    def err(self, k: str) -> float:
        return self.errors[k]


def _curve_fit(f, x, y, sigma, p0, names, bounds=(-np.inf, np.inf)) -> Fit:
    sigma = np.asarray(sigma, dtype=float)
    popt, pcov = optimize.curve_fit(f, x, y, p0=p0, sigma=sigma, absolute_sigma=True, bounds=bounds,
                                    maxfev=20000)
    perr = np.sqrt(np.diag(pcov))
    chi2 = float(np.sum(((y - f(x, *popt)) / sigma) ** 2))
    dof = max(len(y) - len(popt), 1)
    return Fit(dict(zip(names, map(float, popt))), dict(zip(names, map(float, perr))),
               {"chi2_per_dof": chi2 / dof, "n": int(len(y))})


def fit_profile(x: np.ndarray, y: np.ndarray, se: np.ndarray) -> Fit:
    """``P(x) = a + b x - c x^2`` (fig. 2) to scaled profile points ``(x, y +- se)``.

    Per-site errors are treated as independent; neighbouring sites are positively correlated
    across realisations, so the quoted errors are a lower bound (``chi2_per_dof`` shows it).
    """
    ok = np.isfinite(x) & np.isfinite(y) & np.isfinite(se) & (se > 0)
    return _curve_fit(lambda x, a, b, c: a + b * x - c * x * x, x[ok], y[ok], se[ok],
                      (0.0, 4.0, 4.0), ("a", "b", "c"))


def janssen(t, W_s, t_s):
    """Janssen's law ``W(t) = W_s (1 - exp(-t / t_s))``."""
    return W_s * (1.0 - np.exp(-t / t_s))


def fit_janssen(t: np.ndarray, W: np.ndarray) -> Fit:
    """Janssen fit to ``W(t)``, unweighted least squares.

    Unweighted on purpose: the single exponential is only an approximation of the exact
    transient (a sum of modes), and near the top, where the statistical errors vanish, its model
    error would dominate a weighted fit.  Parameter errors come from a bootstrap (caller).
    """
    ok = np.isfinite(t) & np.isfinite(W)
    t, W = t[ok], W[ok]
    s = np.ones_like(W)
    W_s0 = float(np.max(W))
    t_s0 = float(t[np.argmin(np.abs(W - 0.63 * W_s0))]) or 1.0
    return _curve_fit(janssen, t, W, s, (W_s0, t_s0), ("W_s", "t_s"),
                      bounds=([0.0, 1e-12], [np.inf, np.inf]))


def profile_design(x: np.ndarray) -> np.ndarray:
    """Design matrix of ``a + b x - c x^2`` (columns a, b, c)."""
    return np.stack([np.ones_like(x), x, -x * x], axis=1)


def fit_profile_bootstrap(x: np.ndarray, samples: np.ndarray, se: np.ndarray) -> np.ndarray:
    """``(a, b, c)`` of each row of ``samples`` (``B x n`` profiles at ``x``), weighted by ``1/se^2``."""
    ok = np.isfinite(x) & np.isfinite(se) & (se > 0) & np.all(np.isfinite(samples), axis=0)
    A = profile_design(x[ok]) / se[ok, None]
    pinv = np.linalg.pinv(A)
    return (pinv @ (samples[:, ok] / se[ok]).T).T


def fit_power_law(L: np.ndarray, y: np.ndarray, se: np.ndarray) -> Fit:
    """``y = A L^p``: weighted line in log-log (``sigma_log = se / y``); returns ``p`` and ``A``."""
    L, y, se = (np.asarray(v, dtype=float) for v in (L, y, se))
    ok = (y > 0) & np.isfinite(se) & (se > 0)
    if ok.sum() < 2:
        return Fit({"p": math.nan, "A": math.nan}, {"p": math.nan, "A": math.nan}, {"n": int(ok.sum())})
    lx, ly, ls = np.log(L[ok]), np.log(y[ok]), se[ok] / y[ok]
    if ok.sum() == 2:  # exact line through two points; error from propagation
        p = (ly[1] - ly[0]) / (lx[1] - lx[0])
        dp = math.hypot(ls[0], ls[1]) / abs(lx[1] - lx[0])
        return Fit({"p": p, "A": math.exp(ly[0] - p * lx[0])}, {"p": dp, "A": math.nan}, {"n": 2})
    f = _curve_fit(lambda x, p, c: c + p * x, lx, ly, ls, (2.0, 0.0), ("p", "c"))
    A = math.exp(f["c"])
    return Fit({"p": f["p"], "A": A}, {"p": f.err("p"), "A": A * f.err("c")}, f.extra)


def collapse_cost(zeta: float, curves: list[tuple[np.ndarray, np.ndarray, float]], grid: np.ndarray) -> float:
    """Collapse cost of ``Delta W^2 / L^(2 zeta)`` against ``tau = t/L^2``.

    ``curves``: ``(tau, DeltaW2, L)`` per size.  Each curve is interpolated in
    ``(log tau, log DeltaW2)`` onto ``grid`` (log tau); the cost is the mean over the grid of
    the variance across sizes of ``log DeltaW2 - 2 zeta log L``: zero for a perfect collapse.
    """
    ys = []
    for tau, dw2, L in curves:
        ys.append(np.interp(grid, np.log(tau), np.log(dw2)) - 2.0 * zeta * math.log(L))
    return float(np.mean(np.var(np.array(ys), axis=0)))


def fit_collapse(curves: list[tuple[np.ndarray, np.ndarray, float]], tau_range=(0.05, 2.0)) -> tuple[float, np.ndarray]:
    """``zeta`` minimising :func:`collapse_cost` over the common ``tau`` range (grid of 40 points)."""
    lo = max(tau_range[0], max(np.min(t[d > 0]) for t, d, _ in curves))
    hi = min(tau_range[1], min(np.max(t[d > 0]) for t, d, _ in curves))
    if not hi > lo:
        raise ValueError(f"the sizes' depth ranges do not overlap in tau in {tau_range}")
    grid = np.linspace(math.log(lo), math.log(hi), 40)
    clean = []
    for t, d, L in curves:
        ok = (d > 0) & np.isfinite(d)
        clean.append((t[ok], d[ok], L))
    res = optimize.minimize_scalar(lambda z: collapse_cost(z, clean, grid), bounds=(-1.0, 4.0),
                                   method="bounded", options={"xatol": 1e-6})
    return float(res.x), grid


def fit_exponential_tail(v: np.ndarray, pdf: np.ndarray, se: np.ndarray, v_min: float,
                         v_max: float | None = None) -> Fit:
    """``P(v) = A exp(-lambda v)`` on ``v_min <= v <= v_max`` (weighted, in log)."""
    ok = (v >= v_min) & (pdf > 0) & (se > 0)
    if v_max is not None:
        ok &= v <= v_max
    if ok.sum() < 3:
        raise ValueError(f"fewer than 3 populated bins in the tail range [{v_min}, {v_max}]")
    f = _curve_fit(lambda x, lam, c: c - lam * x, v[ok], np.log(pdf[ok]), se[ok] / pdf[ok],
                   (1.0, 0.0), ("lambda", "c"))
    f.extra.update(v_min=float(v_min), v_max=float(np.max(v[ok])))
    return f


def janssen_with_bootstrap(t: np.ndarray, Wr: np.ndarray, B: int, seed: int) -> Fit:
    """Janssen fit of the mean of per-realisation curves ``Wr`` (``R x len(t)``); parameter errors
    from ``B`` bootstrap resamples of the realisations (depths within one are correlated)."""
    f = fit_janssen(t, Wr.mean(axis=0))
    rng = np.random.default_rng(seed)
    bs = []
    for _ in range(B):
        i = rng.integers(0, Wr.shape[0], Wr.shape[0])
        try:
            bs.append([fit_janssen(t, Wr[i].mean(axis=0)).params[k] for k in ("W_s", "t_s")])
        except RuntimeError:
            continue
    bs = np.array(bs)
    f.errors = {"W_s": float(bs[:, 0].std(ddof=1)), "t_s": float(bs[:, 1].std(ddof=1))}
    f.extra["fit_window"] = (float(np.min(t)), float(np.max(t)))
    return f


def variance_curves(items: list[tuple[np.ndarray, np.ndarray, float]], index=None):
    """``(t/L^2, Delta W^2, L)`` per size from ``(t, W_r, L)`` items (``W_r``: ``R x len(t)``)."""
    out = []
    for k, (t, Wr, L) in enumerate(items):
        if index is not None:
            Wr = Wr[index[k]]
        v = Wr.var(axis=0, ddof=1)
        ok = (t > 0) & (v > 0)
        out.append((t[ok] / L**2, v[ok], float(L)))
    return out


def zeta_with_bootstrap(items: list[tuple[np.ndarray, np.ndarray, float]], B: int, seed: int,
                        tau_range=(0.05, 2.0)) -> Fit:
    """ζ from the collapse of ``Delta W^2 / L^(2 zeta)`` against ``t/L^2`` (:func:`fit_collapse`),
    error from ``B`` bootstrap resamples of each size's realisations."""
    zeta, grid = fit_collapse(variance_curves(items), tau_range)
    rng = np.random.default_rng(seed)
    bs = []
    for _ in range(B):
        idx = [rng.integers(0, Wr.shape[0], Wr.shape[0]) for _, Wr, _ in items]
        try:
            bs.append(fit_collapse(variance_curves(items, idx), tau_range)[0])
        except ValueError:
            continue
    return Fit({"zeta": zeta}, {"zeta": float(np.std(bs, ddof=1))},
               {"tau_range": (math.exp(grid[0]), math.exp(grid[-1]))})
