"""Fits of the paper's scaling forms, each with its uncertainty.

All fits are weighted least squares (``scipy.optimize.curve_fit`` with ``absolute_sigma=True``)
unless a bootstrap over realisations is given; every function returns a :class:`Fit`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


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
    from scipy import optimize  # here: planning a sweep imports the scenes, and so this module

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


def local_exponents(L: np.ndarray, y: np.ndarray, se: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Local exponents of ``y ~ L^a`` between successive sizes, ``a_i = ln(y_{i+1}/y_i) /
    ln(L_{i+1}/L_i)`` at ``Lbar_i = sqrt(L_i L_{i+1})``, with their covariance (``se``: standard
    errors of independent ``y``; neighbouring exponents share a size, so the covariance is
    tridiagonal with negative off-diagonals).  ``L`` sorted ascending.  Returns ``(Lbar, a, cov)``."""
    L, y, se = (np.asarray(v, dtype=float) for v in (L, y, se))
    r = np.log(L[1:] / L[:-1])
    a = np.log(y[1:] / y[:-1]) / r
    rel2 = (se / y) ** 2
    cov = np.diag((rel2[1:] + rel2[:-1]) / r**2)
    for i in range(a.size - 1):
        cov[i, i + 1] = cov[i + 1, i] = -rel2[i + 1] / (r[i] * r[i + 1])
    return np.sqrt(L[1:] * L[:-1]), a, cov


def extrapolate_in_inverse_size(Lbar: np.ndarray, a: np.ndarray, cov: np.ndarray) -> Fit:
    """The limit ``a_inf`` of local exponents ``a(Lbar)`` as ``Lbar -> infinity``, by generalised
    least squares (with ``cov``; equal weights where ``cov`` is 0, exact values) in ``x = 1/Lbar``.

    The leading finite-size corrections of the q-model's moments are powers of ``1/L`` (the
    wall's boundary layer: e.g. ``W_s = (2 L_w^2 + L_w) / 3`` for the chain).  With five or more
    exponents: ``a_inf + c x + e x^2`` over the largest five, and the systematic is the largest
    distance to its neighbouring protocols: the line ``a_inf + c x`` over the largest four and
    over the largest three, and (six or more) the quadratic over the largest six; with three or four: the line over all, and the
    systematic is its distance to the line without the smallest size; with two: the line through
    both, and no systematic (``nan``).  ``errors["a_inf"]`` is the statistical error alone."""
    Lbar, a = np.asarray(Lbar, dtype=float), np.asarray(a, dtype=float)
    cov = np.asarray(cov, dtype=float)
    n = a.size
    if n < 2:
        return Fit({"a_inf": math.nan}, {"a_inf": math.nan}, {"n": n, "degree": 0, "systematic": math.nan})

    def gls(k, degree):
        sel = np.arange(n - k, n)
        X = np.vander(1.0 / Lbar[sel], degree + 1, increasing=True)
        C = cov[np.ix_(sel, sel)]
        noisy = np.any(C != 0)
        if noisy:  # exact exponents among noisy ones (variance 0): known to 1e-9 of the others' variance
            C = C + np.eye(k) * 1e-9 * np.max(np.diag(C))
        W = np.linalg.inv(C) if noisy else np.eye(k)
        A = X.T @ W @ X
        beta = np.linalg.solve(A, X.T @ W @ a[sel])
        err = math.sqrt(max(np.linalg.inv(A)[0, 0], 0.0)) if noisy else 0.0
        return float(beta[0]), err

    if n >= 5:
        (value, err), k, degree = gls(5, 2), 5, 2
        # the neighbouring protocols: one degree less over one and two fewer sizes, the same
        # degree over one size more
        others = [gls(4, 1)[0], gls(3, 1)[0]] + ([gls(6, 2)[0]] if n >= 6 else [])
        systematic = max(abs(value - o) for o in others)
    elif n >= 3:
        (value, err), k, degree = gls(n, 1), n, 1
        systematic = abs(value - gls(n - 1, 1)[0])
    else:
        (value, err), k, degree = gls(2, 1), 2, 1
        systematic = math.nan
    return Fit({"a_inf": value}, {"a_inf": err},
               {"n": k, "degree": degree, "systematic": systematic, "L_min": float(Lbar[n - k])})


GROWTH_LAWS = {"power": "A L_s^p", "log": "a + b ln L_s", "constant": "a + c / L_s"}
"""Two-parameter descriptions of a quantity's dependence on size (:func:`compare_growth_laws`): a
power law, logarithmic growth (what the linear theory gives for Delta W^2 at its upper critical
dimension, d = 4, where zeta = 0), and a constant approached as 1/L (the wall's boundary layer)."""


def compare_growth_laws(L: np.ndarray, y: np.ndarray, se: np.ndarray) -> dict[str, Fit]:
    """Each law of :data:`GROWTH_LAWS` fitted to ``y(L)`` by weighted least squares: with ``se``
    where every value has an error (Monte Carlo), else (exact values, or exact values beside Monte
    Carlo ones) with relative weights ``sigma = y``, so the residuals are relative
    (``extra["weighted"]`` says which).  ``extra["residual"]``: the RMS of ``(y - fit) / sigma`` (Monte
    Carlo: ``sqrt(chi^2 / n)``, ~1 for a law the data cannot reject; exact: the RMS relative
    deviation), ``extra["relative_residual"]``: the RMS of ``(y - fit) / y``.  Needs three sizes."""
    L, y, se = (np.asarray(v, dtype=float) for v in (L, y, se))
    if L.size < 3 or not np.all(y > 0):
        raise ValueError(f"compare_growth_laws needs three or more positive values, got {y.size}")
    weighted = bool(np.all(se > 0))  # else exact values, or exact among Monte Carlo: relative weights
    sigma = se if weighted else y
    slope = float(np.polyfit(np.log(L), np.log(y), 1)[0])
    forms = {"power": (lambda x, A, p: A * x**p, (float(y[0] / L[0] ** slope), slope), ("A", "p")),
             "log": (lambda x, a, b: a + b * np.log(x), (float(y[0]), 0.0), ("a", "b")),
             "constant": (lambda x, a, c: a + c / x, (float(y[-1]), 0.0), ("a", "c"))}
    out = {}
    for law, (f, p0, names) in forms.items():
        fit = _curve_fit(f, L, y, sigma, p0, names)
        r = y - f(L, *fit.params.values())
        fit.extra.update(residual=float(np.sqrt(np.mean((r / sigma) ** 2))),
                         relative_residual=float(np.sqrt(np.mean((r / y) ** 2))), law=GROWTH_LAWS[law],
                         weighted=weighted)
        out[law] = fit
    return out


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


ZETA_BOUNDS = (-1.0, 4.0)
"""The range :func:`fit_collapse` searches."""


def _collapse_minimum(Y: np.ndarray, log_L: np.ndarray) -> np.ndarray:
    """The ``zeta`` minimising :func:`collapse_cost` given the interpolated ``log DeltaW2`` values
    ``Y`` (``(..., sizes, grid)``) and ``log L`` per size.  The cost is a quadratic in ``zeta``,
    ``mean_g [Var_i y - 4 zeta Cov_i(y, log L) + 4 zeta^2 Var_i log L]``, so its minimum is
    ``mean_g Cov_i(y, log L) / (2 Var_i log L)``, clipped to :data:`ZETA_BOUNDS` (where the
    cost, convex, is least on the interval)."""
    dl = log_L - log_L.mean()
    var_l = float(np.mean(dl**2))
    if not var_l > 0:
        raise ValueError("a collapse needs at least two sizes")
    cov = np.mean((Y - Y.mean(axis=-2, keepdims=True)) * dl[:, None], axis=(-2, -1))
    return np.clip(cov / (2.0 * var_l), *ZETA_BOUNDS)


def _collapse_grid(curves, tau_range) -> np.ndarray:
    lo = max(tau_range[0], max(np.min(t[d > 0]) for t, d, _ in curves))
    hi = min(tau_range[1], min(np.max(t[d > 0]) for t, d, _ in curves))
    if not hi > lo:
        raise ValueError(f"the sizes' depth ranges do not overlap in tau in {tau_range}")
    return np.linspace(math.log(lo), math.log(hi), 40)


def fit_collapse(curves: list[tuple[np.ndarray, np.ndarray, float]], tau_range=(0.05, 2.0)) -> tuple[float, np.ndarray]:
    """``zeta`` minimising :func:`collapse_cost` over the common ``tau`` range (grid of 40 points),
    in closed form (:func:`_collapse_minimum`), and the grid (log tau)."""
    grid = _collapse_grid(curves, tau_range)
    Y = []
    for t, d, L in curves:
        ok = (d > 0) & np.isfinite(d)
        Y.append(np.interp(grid, np.log(t[ok]), np.log(d[ok])))
    return float(_collapse_minimum(np.array(Y), np.log([float(L) for _, _, L in curves]))), grid


def _poisson_glm(x: np.ndarray, counts: np.ndarray, iterations: int = 50) -> np.ndarray:
    """Poisson maximum likelihood of ``log mu_k = c - s x_k`` for each row of ``counts`` (``B x K``).

    Newton's method on the exact log-likelihood, vectorised over rows; returns ``(B, 2)`` of
    ``(s, c)``.  The start is the weighted line through ``log(counts + 1/2)``.
    """
    y = np.atleast_2d(np.asarray(counts, dtype=float))
    xc = x - x.mean()  # centred: the Hessian stays well conditioned
    X = np.stack([np.ones_like(xc), -xc], axis=1)  # columns (c', s)
    ly = np.log(y + 0.5)
    w = y + 0.5
    XtW = np.einsum("bk,ki,kj->bij", w, X, X)
    beta = np.linalg.solve(XtW, np.einsum("bk,ki->bi", w * ly, X)[..., None])[..., 0]
    for _ in range(iterations):
        mu = np.exp(np.clip(beta @ X.T, -700, 700))
        grad = np.einsum("bk,ki->bi", y - mu, X)
        H = np.einsum("bk,ki,kj->bij", mu, X, X)
        step = np.linalg.solve(H, grad[..., None])[..., 0]
        beta = beta + step
        if np.all(np.abs(step) <= 1e-12 * (1.0 + np.abs(beta))):
            break
    s_ = beta[:, 1]
    c = beta[:, 0] + s_ * x.mean()
    return np.stack([s_, c], axis=1)


def _tail_bins(v: np.ndarray, counts: np.ndarray, v_min: float, v_max: float | None, log: bool):
    ok = (v >= v_min) & (v > 0)
    if v_max is not None:
        ok &= v <= v_max
    if np.count_nonzero(ok & (np.asarray(counts) > 0)) < 3:
        raise ValueError(f"fewer than 3 populated bins in the tail range [{v_min}, {v_max}]")
    x = np.log(v[ok]) if log else v[ok]
    return ok, x


def fit_tail(v: np.ndarray, counts: np.ndarray, v_min: float, *, v_max: float | None = None,
             law: str = "exponential") -> Fit:
    """Tail of a histogram by Poisson maximum likelihood over the bins in ``[v_min, v_max]``.

    ``law = "exponential"``: ``P(v) ~ exp(c - lambda v)`` (the q-model's tail, fig. 5);
    ``law = "power"``: ``P(v) ~ exp(c) v^(-tau)`` (singular q: a river network, Coppersmith et al.
    1996).  ``counts``: bin counts at bin centres ``v`` (expected counts are accepted too, which
    gives the law's own best fit at the same protocol).  A likelihood fit, not least squares on
    ``log counts`` (biased by about ``-1/(2n)`` per bin).  The error in ``errors`` is the Poisson
    (Fisher) one, which assumes independent counts; :func:`tail_with_bootstrap` replaces it by a
    bootstrap over realisations.
    """
    name = "lambda" if law == "exponential" else "tau"
    counts = np.asarray(counts, dtype=float)
    ok, x = _tail_bins(v, counts, v_min, v_max, law == "power")
    s_, c = _poisson_glm(x, counts[ok])[0]
    mu = np.exp(c - s_ * x)
    X = np.stack([np.ones_like(x), -x], axis=1)
    cov = np.linalg.inv(X.T @ (mu[:, None] * X))
    return Fit({name: float(s_), "c": float(c)}, {name: float(np.sqrt(cov[1, 1])), "c": float(np.sqrt(cov[0, 0]))},
               {"v_min": float(v_min), "v_max": float(np.max(v[ok])), "law": law, "n_bins": int(ok.sum()),
                "error_method": "Poisson (independent counts)"})


def bootstrap_weights(R: int, B: int, seed: int) -> np.ndarray:
    """``(B, R)`` multiplicities of a bootstrap over ``R`` realisations (each row sums to ``R``)."""
    idx = np.random.default_rng(seed).integers(0, R, size=(B, R))
    return np.stack([np.bincount(i, minlength=R) for i in idx]).astype(float)


def tail_with_bootstrap(v: np.ndarray, realisation_counts: np.ndarray, v_min: float, v_max: float | None,
                        B: int, seed: int, law: str = "exponential") -> Fit:
    """:func:`fit_tail` of the summed histogram, error from ``B`` bootstrap resamples of the
    realisations (``realisation_counts``: ``R x K``).  Bins of one realisation are correlated (its
    beads and layers share the fractions above them), so the Poisson error is too small; this one
    is not.  The fit range is kept fixed across resamples."""
    rc = np.asarray(realisation_counts, dtype=float)
    f = fit_tail(v, rc.sum(axis=0), v_min, v_max=v_max, law=law)
    name = "lambda" if law == "exponential" else "tau"
    ok, x = _tail_bins(v, rc.sum(axis=0), v_min, v_max, law == "power")
    boot = bootstrap_weights(rc.shape[0], B, seed) @ rc[:, ok]
    est = _poisson_glm(x, boot)[:, 0]
    f.extra["poisson_error"] = f.errors[name]
    f.errors = {name: float(np.std(est, ddof=1)), "c": math.nan}
    f.extra["error_method"] = f"bootstrap over {rc.shape[0]} realisations ({B} resamples)"
    return f


def _gauss_newton(model, t: np.ndarray, Y: np.ndarray, p0: np.ndarray, iterations: int = 60) -> np.ndarray:
    """Least squares of ``model(t, params) -> (values, jacobian)`` for each row of ``Y`` (``B x T``),
    all rows at once (Levenberg-Marquardt steps on ``(B, k)`` parameters from ``p0``)."""
    with np.errstate(over="ignore", invalid="ignore"):  # a rejected trial step may overflow
        return _gauss_newton_steps(model, t, Y, p0, iterations)


def _gauss_newton_steps(model, t, Y, p0, iterations):
    # rows leave the iteration once converged (or hopeless), so late iterations are cheap
    P = np.array(np.broadcast_to(p0, (Y.shape[0], len(p0))), dtype=float)
    eye = np.eye(P.shape[1])
    act = np.arange(Y.shape[0])
    Ya = Y
    mu = np.full(Y.shape[0], 1e-3)
    f, J = model(t, P)
    cost = np.sum((Y - f) ** 2, axis=1)
    for _ in range(iterations):
        Jt = J.transpose(0, 2, 1)
        JtJ = Jt @ J
        g = (Jt @ (Ya - f)[..., None])[..., 0]
        D = np.diagonal(JtJ, axis1=1, axis2=2)
        A = JtJ + (mu[:, None] * np.maximum(D, 1e-300))[:, :, None] * eye
        trial = P[act] + np.linalg.solve(A, g[..., None])[..., 0]
        f2, J2 = model(t, trial)
        c2 = np.sum((Ya - f2) ** 2, axis=1)
        better = np.isfinite(c2) & (c2 <= cost)
        P[act[better]] = trial[better]
        f = np.where(better[:, None], f2, f)
        J = np.where(better[:, None, None], J2, J)
        done = better & (np.abs(cost - c2) <= 1e-14 * np.maximum(cost, 1e-300))
        cost = np.where(better, c2, cost)
        mu = np.where(better, mu / 3, mu * 4)
        going = ~(done | (mu > 1e12))
        if not going.any():
            break
        act, Ya, f, J, cost, mu = act[going], Ya[going], f[going], J[going], cost[going], mu[going]
    return P


def _janssen_model(t, P):
    W, ts = P[:, :1], P[:, 1:2]
    e = np.exp(-t[None, :] / ts)
    return W * (1 - e), np.stack([1 - e, -W * e * t[None, :] / ts**2], axis=2)


def _late_model(t, P):
    """``W(t) = W_s - A exp(-t / tau_1)``: the slowest mode alone."""
    W, A, tau = P[:, :1], P[:, 1:2], P[:, 2:3]
    e = np.exp(-t[None, :] / tau)
    return W - A * e, np.stack([np.ones_like(e), -e, -A * e * t[None, :] / tau**2], axis=2)


def janssen_with_bootstrap(t: np.ndarray, Wr: np.ndarray, B: int, seed: int) -> Fit:
    """Janssen fit of the mean of per-realisation curves ``Wr`` (``R x len(t)``); parameter errors
    from ``B`` bootstrap resamples of the realisations (depths within one are correlated), all
    resamples fitted at once from the full data's optimum."""
    f = fit_janssen(t, Wr.mean(axis=0))
    Y = bootstrap_weights(Wr.shape[0], B, seed) @ Wr / Wr.shape[0]
    bs = _gauss_newton(_janssen_model, t, Y, np.array([f["W_s"], f["t_s"]]))
    f.errors = {"W_s": float(bs[:, 0].std(ddof=1)), "t_s": float(bs[:, 1].std(ddof=1))}
    f.extra["fit_window"] = (float(np.min(t)), float(np.max(t)))
    return f


def fit_slowest_mode(t: np.ndarray, W: np.ndarray, tau0: float) -> Fit:
    """``W(t) = W_s - A exp(-t / tau_1)`` by least squares (start ``tau0``): the slowest mode's
    relaxation depth from the late transient, where the faster modes have died out."""
    p0 = np.array([float(W[-1]), float(W[-1] - W[0]) * math.exp(t[0] / tau0), tau0])
    P = _gauss_newton(_late_model, t, W[None, :], p0)[0]
    return Fit({"W_s": float(P[0]), "A": float(P[1]), "tau_1": float(P[2])}, {"tau_1": math.nan},
               {"fit_window": (float(t.min()), float(t.max()))})


def slowest_mode_with_bootstrap(t: np.ndarray, Wr: np.ndarray, tau0: float, B: int, seed: int) -> Fit:
    """:func:`fit_slowest_mode` of the mean curve, error from ``B`` bootstrap resamples of the
    realisations (``Wr``: ``R x len(t)``)."""
    f = fit_slowest_mode(t, Wr.mean(axis=0), tau0)
    Y = bootstrap_weights(Wr.shape[0], B, seed) @ Wr / Wr.shape[0]
    bs = _gauss_newton(_late_model, t, Y, np.array([f["W_s"], f["A"], f["tau_1"]]))
    f.errors = {"tau_1": float(np.std(bs[:, 2], ddof=1))}
    return f


def _variances(t: np.ndarray, Wr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(ok, v)``: the variance over the realisations per depth, and the depths a collapse reads
    (``t > 0``, ``v > 0``)."""
    v = Wr.var(axis=0, ddof=1)
    return (t > 0) & (v > 0), v


def variance_curves(items: list[tuple[np.ndarray, np.ndarray, float]], index=None):
    """``(t/L^2, Delta W^2, L)`` per size from ``(t, W_r, L)`` items (``W_r``: ``R x len(t)``)."""
    out = []
    for k, (t, Wr, L) in enumerate(items):
        if index is not None:
            Wr = Wr[index[k]]
        ok, v = _variances(t, Wr)
        out.append((t[ok] / L**2, v[ok], float(L)))
    return out


def _interpolation_matrix(grid: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``M`` (``len(grid) x len(x)``) with ``M @ y == np.interp(grid, x, y)`` for every ``y``."""
    return np.stack([np.interp(grid, x, e) for e in np.eye(x.size)], axis=1)


def zeta_with_bootstrap(items: list[tuple[np.ndarray, np.ndarray, float]], B: int, seed: int,
                        tau_range=(0.05, 2.0)) -> Fit:
    """ζ from the collapse of ``Delta W^2 / L^(2 zeta)`` against ``t/L^2`` (:func:`fit_collapse`),
    error from ``B`` bootstrap resamples of each size's realisations.

    All resamples at once: a resample's variance per depth is a weighted sum over realisations
    (its multiplicities; realisations centred on the full sample's mean first, so the sum does
    not cancel), its interpolated ``log Delta W^2`` a fixed linear map of the logs, and its ζ the
    closed-form minimum.  A resample whose variance vanishes at some depth the full sample has
    (then its curve keeps fewer points) is fitted on its own, as :func:`fit_collapse` would."""
    curves = variance_curves(items)
    zeta, grid = fit_collapse(curves, tau_range)
    rng = np.random.default_rng(seed)
    idx = [[rng.integers(0, Wr.shape[0], Wr.shape[0]) for _, Wr, _ in items] for _ in range(B)]
    logs, regular = [], np.ones(B, dtype=bool)
    for k, (t, Wr, L) in enumerate(items):
        R = Wr.shape[0]
        keep = _variances(t, Wr)[0]  # variance_curves' points of the full sample
        X = Wr[:, keep] - Wr[:, keep].mean(axis=0)
        C = np.stack([np.bincount(i[k], minlength=R) for i in idx]).astype(float)
        S1 = C @ X
        v = (C @ X**2 - S1**2 / R) / (R - 1)
        regular &= np.all(v > 0, axis=1)
        M = _interpolation_matrix(grid, np.log(t[keep] / L**2))
        with np.errstate(divide="ignore", invalid="ignore"):
            logs.append(np.log(v) @ M.T)
    bs = np.full(B, np.nan)
    if regular.any():
        Y = np.stack([y[regular] for y in logs], axis=1)  # (resamples, sizes, grid)
        bs[regular] = _collapse_minimum(Y, np.log([float(L) for _, _, L in items]))
    for b in np.flatnonzero(~regular):
        try:
            bs[b] = fit_collapse(variance_curves(items, idx[b]), tau_range)[0]
        except ValueError:
            continue
    bs = bs[np.isfinite(bs)]
    return Fit({"zeta": zeta}, {"zeta": float(np.std(bs, ddof=1))},
               {"tau_range": (math.exp(grid[0]), math.exp(grid[-1]))})
