name: nominal_images
description: >
  The nominal descent (scenarios/nominal.yaml) with both navigation cameras rendering: the crater
  camera and the VO camera publish their 512 x 512 images and pinholes at 1 Hz, recorded in the bag
  (Foxglove's Image panels in docs/foxglove/atlas_layout.json show them).
seed: 1
t_max_s: 1200
site: {lat_deg: 0.0, lon_deg: 0.0, height_m: 0.0}
mission: {periselene_alt_m: 30000.0, aposelene_alt_m: 100000.0, site_downrange_deg: 22.0,
          attitude: retrograde_z_up}
vehicle:
  dry_mass_kg: 3700.0
  engine_positions_B_m: [[0.0, 0.6, 0.0], [0.0, 0.0, 0.0], [0.0, -0.6, 0.0]]
  main_propellant_kg: [1200.0, 1200.0, 1200.0, 1200.0]
modules:
  dke: {period_s: 0.125, params: {}}
  sen:
    period_s: 0.125
    params:
      camera: {render: true, resolution_px: 512, sun_elevation_deg: 10.0, sun_azimuth_deg: 270.0}
  gnc: {period_s: 0.125, params: {divert: {enabled: false}}}
  act: {period_s: 0.25, params: {}}
links:
  /atlas/sen/hda: {enabled: false}
