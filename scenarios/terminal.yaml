name: terminal
description: >
  Short closed-loop check of the last phases: the lander starts 250 m above the site,
  60 m uprange, descending at 4 m/s, in the approach phase with two engines, and lands
  with the vertical terminal descent (~90 s). All sensors and noises on. The DKE start
  is the nominal orbit start moved by atlas_dke dispersion offsets (atlas_dke/initial.py
  has no low-altitude start option); GNC is told the same start through its init keys.
seed: 1
t_max_s: 200
site: {lat_deg: 0.0, lon_deg: 0.0, height_m: 0.0}
mission: {periselene_alt_m: 30000.0, aposelene_alt_m: 100000.0, site_downrange_deg: 22.0}
vehicle:
  dry_mass_kg: 3700.0                  # light payload: ~8.8 t at the start (REFERENCE: 6-10 t)
  engine_positions_B_m: [[0.0, 0.6, 0.0], [0.0, 0.0, 0.0], [0.0, -0.6, 0.0]]
  main_propellant_kg: [150.0, 150.0, 150.0, 150.0]     # what is left at 250 m
  rcs_propellant_kg: 250.0
modules:
  dke:
    period_s: 0.125
    params:
      dispersion:
        # truth start: r_L = (-60, 20, 250) m, v_L = (3, -1, -4) m/s, upright, at rest in I
        dr_L_m: [658092.2308886304, 20.00000000004054, 97363.92709188699]
        dv_L_mps: [-1553.3205723161968, -1.0000000000000955, -628.4617165052006]
        dattitude_B_deg: [0.0, 111.86274624130303, 0.0]
        domega_B_dps: [0.0, -0.0545153387061688, 0.0]
  sen: {period_s: 0.125, params: {}}
  gnc:
    period_s: 0.125
    params:
      start_mode: approach
      divert: {enabled: false}
      init:
        start_r_L_m: [-60.0, 20.0, 250.0]
        start_v_L_mps: [3.0, -1.0, -4.0]
        position_m: 3.0
        velocity_mps: 0.1
        attitude_deg: 0.05
  act: {period_s: 0.25, params: {}}
links:
  /atlas/sen/hda: {enabled: false}
