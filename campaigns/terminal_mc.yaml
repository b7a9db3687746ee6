# Quick campaign (~90 s descents): the terminal scenario with initial-state, mass,
# engine, sensor and slosh dispersions. Used by the tests and for trying things out.
name: terminal_mc
scenario: ../scenarios/terminal.yaml
seed: 11
runs: 6
keep_bags: [1]
set:
  # the flight software's initial estimate is the scenario's start, its 1-sigma that of the start
  # dispersions below (a prior narrower than the dispersion makes the filter inconsistent)
  modules.gnc.params.init.draw: false
  modules.gnc.params.init.position_m: 2.0
  modules.gnc.params.init.velocity_mps: 0.1
  modules.gnc.params.init.attitude_deg: 0.2
dispersions:
  modules.dke.params.dispersion.dr_L_m: {dist: normal, std: [2.0, 2.0, 1.0]}
  modules.dke.params.dispersion.dv_L_mps: {dist: normal, std: [0.1, 0.1, 0.1]}
  modules.dke.params.dispersion.dattitude_B_deg: {dist: attitude, sigma_deg: 0.2, max_deg: 0.6}
  vehicle.dry_mass_kg: {dist: normal, std: 25.0}
  vehicle.dry_inertia_B_kgm2: {dist: truncnormal, std: 0.05, sigma_limit: 3.0, relative: true}
  vehicle.engine_thrust_max_N: {dist: truncnormal, std: 0.01, sigma_limit: 3.0, relative: true}
  modules.act.params.main_engine.on_delay_s: {dist: uniform, low: 0.08, high: 0.12}
  modules.act.params.rcs.min_impulse_bit_Ns: {dist: truncnormal, std: 0.5, low: 4.0, high: 6.0}
  modules.sen.params.imu.gyro_bias_deg_ph: {dist: truncnormal, std: 0.2, low: 0.5, high: 1.5}
  modules.dke.params.slosh.damping_ratio: {dist: truncnormal, std: 0.003, low: 0.005, high: 0.02}
# a quick verification: ./atlas mc campaigns/terminal_mc.yaml --verify (n0 = 22 runs)
max_runs: 60
requirements:
  - {name: landing, metric: landed within criteria, require: 0.90 @ 0.90}
  - {name: soft_touchdown, metric: "abs(v_vertical_mps) <= 1.2", require: 0.90 @ 0.90}
