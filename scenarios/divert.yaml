name: divert
description: >
  The nominal descent with hazard detection and avoidance: the HDA lidar picks a safe
  site at 500 m and again at 150 m; the flight software accepts each divert within its
  limits (shift, total shift, time to go, thrust and tilt of the retargeted trajectory)
  and lands at the final target. All sensors and noises on.
seed: 2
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
  sen:
    period_s: 0.125
    params:
      hda: {divert_total_max_m: 120.0, divert_step_max_m: 80.0}
  gnc:
    period_s: 0.125
    params:
      divert: {enabled: true, max_shift_m: [120.0, 80.0], max_total_shift_m: 120.0}
  act: {period_s: 0.25, params: {}}
