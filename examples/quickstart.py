# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#   kernelspec:
#     display_name: Python 3 (ipykernel)
#     language: python
#     name: python3
# ---

# %% [markdown]
# # The q-model from Python: a sweep, one point, the exact moments
#
# A notebook in jupytext's percent format: open it in Jupyter (with jupytext installed) or run
# it as a script, `python examples/quickstart.py`; the test suite runs it
# (`tests/test_examples.py`).  Everything here stays in memory (`out=None`) and in this process
# (`scheduler="sync"`, no Dask cluster), so no `if __name__ == "__main__"` guard is needed.

# %%
import matplotlib

matplotlib.use("Agg")  # remove in a notebook to see the figures inline
import matplotlib.pyplot as plt
import numpy as np

import pipeline

# %% [markdown]
# ## A sweep, written as a mapping
# The same fields as a sweep file (`sweeps/smoke.yaml`); the chain (d = 1, N = 2), uniform q,
# absorbing walls, two sizes, the paper's Monte Carlo protocol for the mean weight (fig. 1 / 3)
# and the fluctuations (fig. 4).

# %%
sweep = {
    "name": "quickstart",
    "seed": 1,
    "axes": {"lattice": ["chain"], "L": [12, 24], "boundary": ["absorbing"]},
    "realisations": 128,
    "depths": {"max": 6, "unit": "L2", "points": 24},
    "window": {"start": "auto", "length": 2, "unit": "L2", "points": 8},
    "scenes": {"fig3_transient": {"method": "monte_carlo"}, "fig4_fluctuations": {"method": "monte_carlo"}},
}
ds = pipeline.run_sweep(sweep)  # -> xarray.Dataset (layout: pipeline.dataset)
ds

# %% [markdown]
# ## One point: W(t) against the exact mean
# `pipeline.point` gives one point with `depth` as an index and the realisations trimmed; the
# exact moments of the same point (`exact_*`, computed by the planner as references) sit beside
# the Monte Carlo estimates.

# %%
fig, ax = plt.subplots()
for L in ds.L.values:
    p = pipeline.point(ds, L=int(L))
    t = p.depth.values
    ax.errorbar(t / L**2, p.mean_weight / L**2, p.mean_weight_se / L**2, fmt=".", label=f"L = {L}")
    ax.plot(t / L**2, p.exact_mean_weight / L**2, "k-", lw=0.8)
    random = p.mean_weight_se > 0  # W(0) = w0 and the first layers' W are not random
    deviation = ((p.mean_weight - p.exact_mean_weight) / p.mean_weight_se).where(random)
    print(f"L = {L}: largest |MC - exact| / SE over {int(random.sum())} depths = {float(abs(deviation).max()):.2f}")
ax.set(xlabel="t / L^2", ylabel="W / L^2", title="mean weight (dots) and its exact value (line)")
ax.legend()

# %% [markdown]
# ## Errors from whole realisations
# Every realisation's W_r(t) is kept, so any statistic can be bootstrapped over realisations;
# here Delta W^2 at the deepest depth, against its stored standard error.

# %%
p = pipeline.point(ds, L=24)
W = p.realisation_weight.isel(depth=-1).values
rng = np.random.default_rng(0)
boot = [W[rng.integers(0, W.size, W.size)].var(ddof=1) for _ in range(400)]
print(f"Delta W^2 = {W.var(ddof=1):.4g} +- {np.std(boot):.2g} (bootstrap), "
      f"+- {float(p.weight_variance_se.isel(depth=-1)):.2g} (stored, from the fourth moment)")

# %% [markdown]
# ## The exact method alone, and one point of Monte Carlo
# `pipeline.exact` solves the first and second moments of a point (no sampling);
# `pipeline.simulate` runs one point's Monte Carlo.

# %%
ex = pipeline.exact("chain", 64)  # stationary state, one entry per layer parity
mc = pipeline.simulate("chain", 64, realisations=64, depths=[4 * 64**2])
print(f"L = 64: W_s = {float(ex.mean_weight.mean()):.2f} (exact), "
      f"{float(mc.mean_weight[0]):.2f} +- {float(mc.mean_weight_se[0]):.2f} (Monte Carlo at t = 4 L^2)")

# %% [markdown]
# ## The report
# The same HTML/PNG report as `python -m pipeline sweep` makes: `pipeline.report(ds, "reports/quickstart")`.
