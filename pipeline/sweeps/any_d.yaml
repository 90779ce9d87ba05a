# yaml-language-server: $schema=../sweep.schema.json
# zeta = (4 - d)/2 "in any d" (issue 36): the finite-size analysis of scene zeta_vs_d for the chain
# (d = 1), the square box (d = 2) and the hypercubic silos box3 (d = 3) and box4 (d = 4), all walls,
# uniform q. Every number is exact: the stationary states in the product eigenbasis of the means maps
# (box L = 96: ~2 minutes, ~6 GB; box3 L = 24: ~2 minutes, ~7 GB; box4 L = 11: ~2 minutes, ~7.6 GB).
# At d = 4, where the formula says the growth of Delta W^2 stops, the table's rows show what these
# sizes say.
name: any_d
description: zeta, the width exponent, W_s and t_s in d = 1, 2, 3, 4; chain, box, box3, box4 with walls, exact.
seed: 11
axes:
  lattice: [chain, chain, chain, chain, chain, chain, chain, chain,
            box, box, box, box, box, box, box, box,
            box3, box3, box3, box3, box3, box3, box3,
            box4, box4, box4, box4, box4, box4, box4]
  L: [8, 12, 16, 24, 32, 48, 64, 96,
      8, 12, 16, 24, 32, 48, 64, 96,
      6, 8, 10, 12, 16, 20, 24,
      4, 5, 6, 7, 8, 9, 11]
  boundary: [absorbing]
  q_dist: [uniform]
zip: [[lattice, L]]
realisations: 64  # not used: every scene here is exact
depths: {max: 4, unit: L2, points: 30}
window: {start: auto, length: 1, unit: L2, points: 8}
scenes:
  table_scaling: {method: exact}
  zeta_vs_d: {method: exact}
