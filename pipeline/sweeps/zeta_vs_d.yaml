# yaml-language-server: $schema=../sweep.schema.json
# The paper's zeta = (4 - d)/2, W_s ~ L^2 and t_s ~ L^2 in d = 1 (the chain) and d = 2 (the square
# box), both with absorbing walls and uniform q, settled by a finite-size analysis of exact values:
# local exponents between successive sizes, extrapolated in 1/L (scene zeta_vs_d). Every number is
# exact (the box's stationary state in its product eigenbasis: L = 96 takes ~2 minutes and ~6 GB);
# the Monte Carlo check of the exact method at these sizes is in the test suite and in
# sweeps/d2_disk.yaml, sweeps/fig.yaml.
name: zeta_vs_d
description: Finite-size analysis of zeta, the width exponent, W_s and t_s; chain and square box, L = 8 ... 96, exact.
seed: 11
axes:
  lattice: [chain, box]
  L: [8, 12, 16, 24, 32, 48, 64, 96]
  boundary: [absorbing]
  q_dist: [uniform]
realisations: 64  # not used: every scene here is exact
depths: {max: 4, unit: L2, points: 30}
window: {start: auto, length: 1, unit: L2, points: 8}
scenes:
  table_scaling: {method: exact}
  zeta_vs_d: {method: exact}
