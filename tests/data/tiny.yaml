name: tiny
seed: 7
axes:
  lattice: [chain]
  L: [8, 12]
  boundary: [periodic, absorbing]
realisations: 70
depths: {max: 3, unit: L2, points: 12}
window: {start: 1.5, length: 1, unit: L2, points: 6}
histogram: {bins: 12, v_max: 3}
scenes:
  fig1_mean_weight: {method: monte_carlo}
  fig2_profile: {method: monte_carlo}
  fig3_transient: {method: monte_carlo}
  fig4_fluctuations: {method: monte_carlo}
  fig5_distribution: {method: monte_carlo}
  table_scaling: {method: monte_carlo}
task_seconds: 0.001
