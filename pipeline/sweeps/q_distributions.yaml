# yaml-language-server: $schema=../sweep.schema.json
# The other q-distributions on the chain: the exponent zeta and the tail of P(v) against the
# disorder (Dirichlet(alpha): alpha -> infinity approaches the fixed, noise-free model; weak(e):
# a small disorder about the ordered split; two_valued(p): a bead sends p or 1 - p).
name: q_distributions
description: Chain, absorbing and periodic walls, uniform, Dirichlet(0.5), Dirichlet(3), singular, weak(0.3) and two_valued(0.8) fractions, 512 realisations each (at 128 the error bars of the strongly disordered q are themselves too noisy to judge by).
seed: 3
axes:
  lattice: [chain]
  L: [16, 24, 32]
  boundary: [periodic, absorbing]
  q_dist: [uniform, singular, {name: dirichlet, alpha: 0.5}, {name: dirichlet, alpha: 3.0},
           {name: weak, epsilon: 0.3}, {name: two_valued, p: 0.8}]
realisations: 512
depths: {max: 7, unit: L2, points: 40}
window: {start: auto, length: 1.5, unit: L2, points: 12}
histogram: {bins: 60, v_max: 4.0}
scenes:
  fig2_profile: {}
  fig4_fluctuations: {}
  fig5_distribution: {}
  table_scaling: {}
