# Monte Carlo campaign of the descent with hazard detection and avoidance (scenarios/divert.yaml):
# initial-state and slosh dispersions plus the HDA choices (trigger altitudes, divert limits).
name: divert_mc
scenario: ../scenarios/divert.yaml
seed: 77
runs: 100
keep_bags: [0, 1]
dispersions:
  modules.dke.params.dispersion.dr_L_m: {dist: normal, std: [150.0, 150.0, 50.0]}
  modules.dke.params.dispersion.dv_L_mps: {dist: normal, std: [0.3, 0.3, 0.2]}
  modules.dke.params.dispersion.dattitude_B_deg: {dist: attitude, sigma_deg: 0.2, max_deg: 1.0}
  modules.dke.params.slosh.damping_ratio: {dist: truncnormal, std: 0.003, low: 0.005, high: 0.02}
  modules.sen.params.hda.trigger_altitudes_m: {dist: choice, values: [[500.0, 150.0], [450.0, 150.0], [550.0, 120.0]]}
  modules.sen.params.hda.divert_step_max_m: {dist: choice, values: [60.0, 80.0], p: [0.3, 0.7]}
