name: engine_out_braking
description: >
  Nominal descent (scenarios/nominal.yaml) with a main-engine failure: the centre engine (main_engine.1) lost at 200 s in braking: the flight software detects and isolates it from the IMU (specific force short of the commanded thrust, no torque signature), reconfigures to the outer pair (0, 2) and re-plans the braking with the thrust left (atlas_gnc/retarget.py): the high gate is out of reach unless the site moves 196 km downrange, and landing that long would leave 34 kg of main propellant at touchdown (below the 50 kg reserve), so the run aborts at 200.5 s (outcome abort_engine_out) instead of flying on to the crash at ~597 s. Lost at 300, 400 or 500 s the same re-plan lands 139, 92 or 55 km long (faults: at_s, t_max_s 1500).
seed: 1
t_max_s: 1500                           # a land-long descent lasts longer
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
  - {unit: main_engine.1, mode: off, at_s: 200.0}
