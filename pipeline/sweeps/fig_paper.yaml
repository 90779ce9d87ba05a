# yaml-language-server: $schema=../sweep.schema.json
# The paper's figures 1-5 by the paper's own protocol (Vazquez, Marin-Antuna and Sotolongo-Costa):
# Monte Carlo for every figure, d = 1, N = 2, uniform q, w0 = 1, L = 50, 100, 200, 400, 1000
# realisations for the three smaller sizes and 100 for L = 400 (~100 s on 2 cores).
# sweeps/fig.yaml is the fast route to the same figures (exact moments wherever they apply).
name: fig_paper
description: The paper's figures 1-5 and the scaling table by the paper's Monte Carlo protocol, at its sizes and statistics.
seed: 1999
precision: float64
axes:
  lattice: [chain]
  L: [50, 100, 200, 400]
  boundary: [periodic, absorbing]
  q_dist: [uniform]
  w0: [1.0]
realisations: {50: 1000, 100: 1000, 200: 1000, 400: 100}
depths: {max: 7.6, unit: L2, spacing: log, points: 60}
# auto start: tau ln(1/tol) with tau = 8 (L + 1/2)^2 / pi^2 (slowest mode) -> ~5.6 L^2
window: {start: auto, length: 2, unit: L2, transient_tolerance: 1.0e-3, points: 20}
initial: empty  # the paper's top layer, w0 on every bead (fig.yaml's P(v) starts at the stationary mean)
histogram: {bins: 80, v_max: 4.0}
# method: monte_carlo -- the paper's protocol; sweeps/fig_auto.yaml leaves it out (auto: the
# exact-moment method takes every scene it can do more cheaply at these realisations).
scenes:
  fig1_mean_weight: {method: monte_carlo}
  fig2_profile: {method: monte_carlo}
  fig3_transient: {method: monte_carlo}
  fig4_fluctuations: {method: monte_carlo}
  fig5_distribution: {method: monte_carlo}
  table_scaling: {method: monte_carlo}
