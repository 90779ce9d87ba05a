# yaml-language-server: $schema=../sweep.schema.json
# d = 2: the cylindrical silo of eq. b7 (W(r) = 2 w0 (R^2 - r^2) for Gamma = 1/8) and the square box.
name: d2_disk
description: Two-dimensional silos, disk of radius R = L and square box, uniform q.
seed: 2
axes:
  lattice: [disk, box]
  L: [6, 8, 12, 16]
  boundary: [absorbing]
  q_dist: [uniform]
realisations: 256
depths: {max: 4, unit: L2, points: 40}
window: {start: auto, length: 1, unit: L2, points: 12}
histogram: {bins: 60, v_max: 4.0}
scenes:
  fig2_profile: {}
  fig3_transient: {}
  fig4_fluctuations: {}
  fig5_distribution: {}
  table_scaling: {}
