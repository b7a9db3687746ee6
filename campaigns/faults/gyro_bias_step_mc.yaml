# Monte Carlo campaign of A gyro bias step of 0.05 deg/s (scenarios/faults/gyro_bias_step.yaml): the dispersions of
# campaigns/nominal_mc.yaml, and the fault's own (which unit, when, how large).
# Format: atlas_sim/montecarlo/campaign.py; distributions: atlas_sim/montecarlo/dispersions.py.
name: gyro_bias_step_mc
description: A gyro bias step of 0.05 deg/s, with the nominal dispersions.
scenario: ../../scenarios/faults/gyro_bias_step.yaml
seed: 2026
runs: 100
keep_bags: [0]                         # failed runs' bags are always kept
set:
  # the flight software's initial estimate is the nominal start, its 1-sigma that of the start
  # dispersions below (a prior narrower than the dispersion makes the filter inconsistent)
  modules.gnc.params.init.draw: false
  modules.gnc.params.init.position_m: 150.0
  modules.gnc.params.init.velocity_mps: 0.3
  modules.gnc.params.init.attitude_deg: 0.2
dispersions:
  # the fault
  faults.0.at_s: {dist: uniform, low: 100.0, high: 800.0}
  faults.0.magnitude: {dist: choice, values: [[0.05, 0.0, 0.0], [0.0, 0.05, 0.0], [0.0, 0.0, 0.05], [-0.05, 0.0, 0.0], [0.0, -0.05, 0.0], [0.0, 0.0, -0.05]]}
  # initial state (offsets in the site frame L added to the nominal orbit start)
  modules.dke.params.dispersion.dr_L_m: {dist: normal, std: [150.0, 150.0, 50.0]}
  modules.dke.params.dispersion.dv_L_mps: {dist: normal, std: [0.3, 0.3, 0.2]}
  modules.dke.params.dispersion.dattitude_B_deg: {dist: attitude, sigma_deg: 0.2, max_deg: 1.0}
  modules.dke.params.dispersion.domega_B_dps: {dist: truncnormal, std: 0.02, sigma_limit: 3.0}
  # mass and inertia
  vehicle.dry_mass_kg: {dist: normal, std: 25.0}
  vehicle.dry_inertia_B_kgm2: {dist: truncnormal, std: 0.05, sigma_limit: 3.0, relative: true}
  vehicle.dry_com_B_m: {dist: normal, std: [0.02, 0.005, 0.005]}
  vehicle.main_propellant_kg: {dist: uniform, half_width: 5.0}
  # main engine and RCS (vehicle figures and per-run error levels of atlas_act)
  vehicle.engine_thrust_max_N: {dist: truncnormal, std: 0.01, sigma_limit: 3.0, relative: true}
  vehicle.engine_isp_s: {dist: normal, std: 1.0}
  vehicle.rcs_thrust_N: {dist: truncnormal, std: 0.02, sigma_limit: 3.0, relative: true}
  modules.act.params.main_engine.on_delay_s: {dist: uniform, low: 0.08, high: 0.12}
  modules.act.params.main_engine.buildup_tau_s: {dist: uniform, low: 0.1, high: 0.3}
  modules.act.params.rcs.min_impulse_bit_Ns: {dist: truncnormal, std: 0.5, low: 4.0, high: 6.0}
  # sensor error levels (atlas_sen)
  modules.sen.params.imu.gyro_bias_deg_ph: {dist: truncnormal, std: 0.2, low: 0.5, high: 1.5}
  modules.sen.params.imu.accel_bias_mg: {dist: truncnormal, std: 0.2, low: 0.5, high: 1.5}
  modules.sen.params.star_tracker.bias_arcsec: {dist: uniform, low: 1.0, high: 4.0}
  modules.sen.params.radar_altimeter.sigma_fraction: {dist: uniform, low: 0.008, high: 0.012}
  # slosh
  modules.dke.params.slosh.damping_ratio: {dist: truncnormal, std: 0.003, low: 0.005, high: 0.02}
requirements:
  - {name: landing, metric: landed within criteria, require: 0.97 @ 0.90}
