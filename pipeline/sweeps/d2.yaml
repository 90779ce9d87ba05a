# yaml-language-server: $schema=../sweep.schema.json
# d = 2 settled beside d = 1: the paper's zeta = (4 - d)/2, W_s ~ L^2 and t_s ~ L^2 and the width
# exponent, for every two-dimensional silo the pipeline has, uniform q, each family at the sizes
# where its numbers decide:
# - chain (d = 1), absorbing walls, L = 8 ... 96: the d = 1 row;
# - the square box with walls on both axes, L = 8 ... 128 exact (its stationary state in the
#   product eigenbasis: L = 128 in ~5 minutes and 8.6 GB);
# - the channel (box with one axis periodic), L = 8 ... 64 exact: zeta must not depend on the
#   boundary;
# - the cylindrical silo (disk, eq. b7), R = 8 ... 64 exact (its stationary state in the basis of
#   the square's eight symmetries: R = 48 in ~40 s, R = 64 in ~3 minutes and 5 GB);
# - close-packed triangular layers (hcp, N = 3) in the rhombic silo, L = 8 ... 48 exact.
# Every scene is `auto`: the planner takes the cheaper method at the realisations asked, and the
# large counts make it the exact one at every point (they are never simulated; a size beyond the
# exact method's reach would be simulated with them). zeta_vs_d reads the local exponents
# between successive sizes of each family and their extrapolation in 1/L.
# Cost on 2 cores: see the issue's note (python -m pipeline sweep sweeps/d2.yaml --dry-run).
name: d2
description: zeta, the width exponent, W_s and t_s in d = 2 (box, channel, disk, hcp) beside d = 1 (chain); every number exact.
seed: 17
axes:
  lattice: [chain, chain, chain, chain, chain, chain, chain, chain,
            box, box, box, box, box, box, box, box, box,
            box, box, box, box,
            disk, disk, disk, disk, disk, disk, disk,
            hcp, hcp, hcp, hcp, hcp, hcp]
  L: [8, 12, 16, 24, 32, 48, 64, 96,
      8, 12, 16, 24, 32, 48, 64, 96, 128,
      8, 16, 32, 64,
      8, 12, 16, 24, 32, 48, 64,
      8, 12, 16, 24, 32, 48]
  boundary: [absorbing, absorbing, absorbing, absorbing, absorbing, absorbing, absorbing, absorbing,
             absorbing, absorbing, absorbing, absorbing, absorbing, absorbing, absorbing, absorbing, absorbing,
             [periodic, absorbing], [periodic, absorbing], [periodic, absorbing], [periodic, absorbing],
             absorbing, absorbing, absorbing, absorbing, absorbing, absorbing, absorbing,
             absorbing, absorbing, absorbing, absorbing, absorbing, absorbing]
  q_dist: [uniform]
zip: [[lattice, L, boundary]]
# These counts only make the exact method the cheaper one at every point
realisations: {8: 65536, 12: 65536, 16: 4096, 24: 4096, 32: 8192, 48: 4096, 64: 4096, 96: 4096,
               128: 4096}
depths: {max: 4, unit: L2, points: 30}
window: {start: auto, length: 1, unit: L2, points: 8}
# No profile or P(v) scene: the dataset is a dense array over the zipped axes' product, and
# per-realisation profiles of 16384-bead layers would not fit (the profiles of these silos are in
# d2_box.yaml, d2_disk.yaml and hcp.yaml).
scenes:
  fig3_transient: {}
  table_scaling: {}
  zeta_vs_d: {}
