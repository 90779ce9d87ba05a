# d = 2 at sizes that decide, exactly: the square box (absorbing walls on both axes) up to L = 96.
# Its mean maps are Kronecker products of two chain maps, so the exact stationary state is solved
# in the product eigenbasis (pipeline/model/exact.py) in minutes where the general solve took
# hours; the means march cheaply. No Monte Carlo: every number is exact, none has an error bar,
# and the report's reading is the finite-size approach of the exponents to the paper's
# zeta = (4 - d)/2 = 1 and W_s ~ L^2 (local exponents between neighbouring sizes in the per-L table).
name: d2_box
description: Square box, absorbing walls, uniform q, L = 8 ... 96; every scene by the exact method.
seed: 5
axes:
  lattice: [box]
  L: [8, 12, 16, 24, 32, 48, 64, 96]
  boundary: [absorbing]
  q_dist: [uniform]
realisations: 64  # not used: no scene here needs Monte Carlo
depths: {max: 4, unit: L2, points: 30}
window: {start: auto, length: 1, unit: L2, points: 8}
scenes:
  fig2_profile: {method: exact}
  fig3_transient: {method: exact}
  table_scaling: {method: exact}
