# yaml-language-server: $schema=../sweep.schema.json
# Beyond the paper, as Coppersmith et al. (PRE 53, 4673, 1996) simulate: the q-model in 2+1
# dimensions on close-packed triangular layers (hcp: each bead rests on the three beads of the
# triangle below it, N = 3), uniform q, in a periodic rhombic column and in a 60-degree rhombic
# silo (walls on both axes), L x L beads per layer.
# - periodic: P(v), v = w / (w0 (t + 1)), against the mean-field law N^N v^(N-1) e^(-Nv) / (N-1)!
#   = Gamma(3) (exact for uniform q as L -> infinity) and the finite layer's Beta law (Dirichlet
#   marginal) with the exact Var v at the window's depths;
# - walls: the saturation W_s ~ L^2 after t_s ~ L^2, the profile against the exact stationary mean
#   (no closed form in the rhombus), and zeta from Delta W^2 (paper: (4 - d)/2 = 1), the exact
#   values at each size beside the Monte Carlo ones, their finite-size approach in zeta_vs_d.
name: hcp
description: Close-packed triangular layers (d = 2, N = 3), uniform q, periodic column and rhombic silo, L = 8 ... 48.
seed: 3
axes:
  lattice: [hcp]
  L: [8, 12, 16, 24, 32, 48]
  boundary: [periodic, absorbing]
  q_dist: [uniform]
realisations: 256
depths: {max: 3, unit: L2, spacing: log, points: 40}
window: {start: auto, length: 1, unit: L2, points: 12}
histogram: {bins: 60, v_max: 4.0}
scenes:
  fig1_mean_weight: {}
  fig2_profile: {}
  fig3_transient: {}
  fig4_fluctuations: {}
  fig5_distribution: {}
  table_scaling: {}
  zeta_vs_d: {method: exact}
