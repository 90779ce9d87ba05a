# yaml-language-server: $schema=../sweep.schema.json
# d = 2 at sizes that decide, exactly: the square box (absorbing walls on both axes) and the
# channel up to L = 96.
# Its mean maps are Kronecker products of two chain maps, so the exact stationary state is solved
# in the product eigenbasis (pipeline/model/exact.py) in minutes where the general solve took
# hours; the means march cheaply. No Monte Carlo: every number is exact, none has an error bar,
# and the report's reading is the finite-size approach of the exponents to the paper's
# zeta = (4 - d)/2 = 1 and W_s ~ L^2 (scene zeta_vs_d: local exponents between neighbouring sizes,
# extrapolated in 1/L). The channel (one axis periodic, walls along the other; also separable) is
# the check that the exponents do not depend on the boundary. ~6 minutes, two 6 GB solves at once.
name: d2_box
description: Square box (walls on both axes) and channel (one axis periodic), uniform q, L = 8 ... 96; every scene by the exact method.
seed: 5
axes:
  lattice: [box]
  L: [8, 12, 16, 24, 32, 48, 64, 96]
  boundary: [absorbing, [periodic, absorbing]]
  q_dist: [uniform]
realisations: 64  # not used: no scene here needs Monte Carlo
depths: {max: 4, unit: L2, points: 30}
window: {start: auto, length: 1, unit: L2, points: 8}
scenes:
  fig2_profile: {method: exact}
  fig3_transient: {method: exact}
  table_scaling: {method: exact}
  zeta_vs_d: {method: exact}
