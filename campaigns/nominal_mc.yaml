# Monte Carlo campaign of the nominal descent (scenarios/nominal.yaml).
# Format: atlas_sim/montecarlo/campaign.py; distributions: atlas_sim/montecarlo/dispersions.py.
# Each value is drawn per run from its own stream of SeedSequence(seed, (run, ...));
# "mean" defaults to the scenario's (or the schema's) nominal value.
name: nominal_mc
description: Nominal powered descent with initial-state, mass, engine, sensor and slosh dispersions.
scenario: ../scenarios/nominal.yaml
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
# requirements shown by `./atlas mc campaigns/nominal_mc.yaml --verify` (README, Verification campaigns)
requirements:
  - {name: landing, metric: landed within criteria, require: 0.99 @ 0.90}
  - {name: soft_touchdown, metric: "abs(v_vertical_mps) <= 1.5 and v_horizontal_mps <= 0.5", require: 0.99 @ 0.90}
  - {name: pinpoint, metric: miss_m <= 100, require: 0.95 @ 0.90}
  - {name: no_false_alarm, metric: "fdir_false_alarms == 0", require: 0.99 @ 0.90}
