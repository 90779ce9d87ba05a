# yaml-language-server: $schema=../sweep.schema.json
# The paper's figures 1-5 and the scaling table (Vazquez, Marin-Antuna and Sotolongo-Costa) by the
# fastest route: d = 1, N = 2, uniform q, w0 = 1, absorbing walls at L = 50, 100, 200, 400, as in the
# paper; periodic walls (fig. 1's linear growth is exact, w0 (t + 1); their P(v), not in the paper's
# fig. 5, set against its L -> infinity law) at L = 50, 100 only, which saves a fifth of the run.
# Every figure but P(v) is served by the exact-moment method (no statistical error at all: the
# profile's b, c, zeta, W_s, t_s, Delta W^2 and the width are exact at each size and protocol;
# fig4's exact Delta W^2(t) runs to t = 2 L_s^2, the collapse's range). Monte Carlo runs for
# fig5 only, with realisations sized for the tail rate of P(v) (~1 % relative error at L = 400;
# the paper's protocol, sweeps/fig_paper.yaml, has ~0.3 %); with walls it starts at the exact stationary
# mean profile (initial: auto), which puts the window at ~3.1 L^2 instead of 5.6 L^2.  Compare both:
# python -m pipeline bench paper.
name: fig
description: The paper's figures 1-5 and the scaling table; exact moments wherever they apply, Monte Carlo for P(v).
seed: 1999
precision: float64
axes:
  lattice: [chain]
  # walls at the paper's four sizes; periodic walls (P(v) only: the finite layer's law against its
  # L -> infinity limit, beyond the paper's fig. 5) at the two smallest, where the two differ most
  L: [50, 100, 200, 400, 50, 100]
  boundary: [absorbing, absorbing, absorbing, absorbing, periodic, periodic]
  q_dist: [uniform]
  w0: [1.0]
zip: [[L, boundary]]
realisations: {50: 1024, 100: 256, 200: 64, 400: 32}  # multiples of 32: the kernel advances 32 at once
depths: {max: 7.6, unit: L2, spacing: log, points: 60}
# auto start: tau ln(1/tol) with tau = 8 (L + 1/2)^2 / pi^2 (slowest mode) -> ~5.6 L^2 from an empty top
# layer (periodic walls here); from the stationary mean (walls), where the second moments are within tol: ~3.1 L^2
window: {start: auto, length: 2, unit: L2, transient_tolerance: 1.0e-3, points: 20}
histogram: {bins: 80, v_max: 4.0}
scenes:
  fig1_mean_weight: {method: exact}
  fig2_profile: {method: exact}
  fig3_transient: {method: exact}
  fig4_fluctuations: {method: exact}
  fig5_distribution: {method: monte_carlo}
  table_scaling: {method: exact}
