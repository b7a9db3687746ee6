name: rcs_stuck_off
description: >
  The nominal descent with RCS thruster 20 (the one fired most after 300 s) failed closed from 300 s to touchdown.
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
  - {unit: rcs.20, mode: stuck_off, at_s: 300.0}
