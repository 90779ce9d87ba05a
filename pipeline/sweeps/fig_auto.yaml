# yaml-language-server: $schema=../sweep.schema.json
# The paper's figures 1-5 at the paper's sizes and statistics (Vazquez, Marin-Antuna and
# Sotolongo-Costa): d = 1, N = 2, uniform q, w0 = 1, L = 50, 100, 200, 400, 1000 realisations for
# the three smaller sizes and 100 for L = 400.
name: fig_auto
description: As fig.yaml, with every scene on method auto - exact moments wherever they are cheaper than Monte Carlo.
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
histogram: {bins: 80, v_max: 4.0}
# method auto (the default): exact moments where cheaper, Monte Carlo for P(v) and the rest.
scenes:
  fig1_mean_weight: {}
  fig2_profile: {}
  fig3_transient: {}
  fig4_fluctuations: {}
  fig5_distribution: {}
  table_scaling: {}
