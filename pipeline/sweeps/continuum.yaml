# yaml-language-server: $schema=../sweep.schema.json
# The continuum equation (eq. 7) beside the q-model: which noise hypothesis reproduces the
# q-model's fluctuations?  See pipeline/model/continuum.py for each noise and its units.
name: continuum
description: >
  d = 1, N = 2 chain with absorbing walls at L = 16, 32, 64: the q-model (uniform q) and eq. 7
  with Gamma = 1/8, lambda = 1 (the chain's own values) under five noises.  Additive strengths
  are arbitrary (their exponents do not depend on them); the multiplicative strengths are the
  q-model's own: sigma^2 = N Var(q) = 1/6 for eta = sigma w xi, and sigma^2 = Var(q) = 1/12
  for the conserved flux of eq. 6.
seed: 20261215
axes:
  lattice: [chain]
  L: [16, 32, 64]
  boundary: [absorbing]
  q_dist:
    - uniform
    - {model: continuum, noise: white, sigma: 1.0}
    - {model: continuum, noise: ou, sigma: 1.0, t_c: 200.0}
    - {model: continuum, noise: frozen, sigma: 0.05}
    - {model: continuum, noise: multiplicative, sigma: 0.4082, step: 0.5}
    - {model: continuum, noise: conserved, sigma: 0.2887, step: 0.5}
realisations: 512
depths: {max: 9, unit: L2, spacing: log, points: 30}
window: {start: auto, length: 2, unit: L2, transient_tolerance: 1.0e-3, points: 24}
scenes:
  fig1_mean_weight: {method: monte_carlo}
  fig2_profile: {method: monte_carlo}
  fig4_fluctuations: {method: monte_carlo}
  continuum_vs_qmodel: {method: monte_carlo}
