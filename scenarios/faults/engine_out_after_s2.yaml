name: engine_out_after_s2
description: >
  Nominal descent (scenarios/nominal.yaml) with a main-engine failure: an outer engine (main_engine.0) lost at 800 s, in the approach after the S2 staging (about 774 s) (engines 0, 2): detected and isolated from the IMU (thrust shortfall and its yaw torque); the centre engine alone cannot hold the descent, so the flight software declares the abort and ends the run.
seed: 1
t_max_s: 1200
site: {lat_deg: 0.0, lon_deg: 0.0, height_m: 0.0}
mission: {periselene_alt_m: 30000.0, aposelene_alt_m: 100000.0, site_downrange_deg: 22.0,
          attitude: retrograde_z_up}      # -z_B (the crater camera) toward the ground from the start
vehicle:
  dry_mass_kg: 3700.0                  # light payload: ~8.8 t at the start (REFERENCE: 6-10 t)
  engine_positions_B_m: [[0.0, 0.6, 0.0], [0.0, 0.0, 0.0], [0.0, -0.6, 0.0]]
  main_propellant_kg: [1200.0, 1200.0, 1200.0, 1200.0]
modules:
  dke: {period_s: 0.125, params: {}}
  sen: {period_s: 0.125, params: {}}
  gnc: {period_s: 0.125, params: {divert: {enabled: false}}}
  act: {period_s: 0.25, params: {}}
links:
  /atlas/sen/hda: {enabled: false}
faults:
  - {unit: main_engine.0, mode: off, at_s: 800.0}
