# The other q-distributions on the chain: the exponent zeta and the tail of P(v) against the
# disorder (Dirichlet(alpha): alpha -> infinity approaches the fixed, noise-free model).
name: q_distributions
description: Chain, absorbing and periodic walls, uniform, Dirichlet(0.5), Dirichlet(3) and singular fractions.
seed: 3
axes:
  lattice: [chain]
  L: [16, 24, 32]
  boundary: [periodic, absorbing]
  q_dist: [uniform, singular, {name: dirichlet, alpha: 0.5}, {name: dirichlet, alpha: 3.0}]
realisations: 128
depths: {max: 7, unit: L2, points: 40}
window: {start: auto, length: 1.5, unit: L2, points: 12}
histogram: {bins: 60, v_max: 4.0}
scenes:
  fig2_profile: {}
  fig4_fluctuations: {}
  fig5_distribution: {}
  table_scaling: {}
