# yaml-language-server: $schema=../sweep.schema.json
# The paper's scenes at small sizes: the README's first command runs this (well under a minute).
name: smoke
description: >
  Figures 1-5 and the scaling table of Vazquez et al. at L = 12, 16, 24, 32 (d = 1, N = 2,
  uniform q, w0 = 1), 256 realisations each.
seed: 20261214
precision: float64
axes:
  lattice: [chain]
  L: [12, 16, 24, 32]
  boundary: [periodic, absorbing]
  q_dist: [uniform]
  w0: [1.0]
realisations: 256
depths: {max: 8, unit: L2, spacing: log, points: 40}
window: {start: auto, length: 2, unit: L2, transient_tolerance: 1.0e-3, points: 16}
histogram: {bins: 40, v_max: 3.0}
# method: monte_carlo -- the paper's protocol; leave it out (auto) to let the exact-moment
# method take every scene it can do more cheaply (see sweeps/fig_auto.yaml).
scenes:
  fig1_mean_weight: {method: monte_carlo}
  fig2_profile: {method: monte_carlo}
  fig3_transient: {method: monte_carlo}
  fig4_fluctuations: {method: monte_carlo}
  fig5_distribution: {method: monte_carlo}
  table_scaling: {method: monte_carlo}
