name: vision_candidate
description: >
  The first 100 s of the nominal descent's braking (scenarios/nominal.yaml) with a candidate
  vision node in the optional vis role: the SEN module renders the crater camera's 512 x 512
  images (camera.render; the VO camera's images are off, to keep the run short), and
  examples/vision_node/vision_node.py (an outside node, flown in hybrid mode by
  ./atlas run --mode composed) finds the craters in them and publishes /atlas/sen/craters in
  place of SEN's crater model; the GNC navigates with them.
seed: 1
t_max_s: 100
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
  vis: {role: vis, period_s: 1.0, command: "python examples/vision_node/vision_node.py"}
  gnc: {period_s: 0.125, params: {divert: {enabled: false}}}
  act: {period_s: 0.25, params: {}}
links:
  /atlas/sen/hda: {enabled: false}
  /atlas/sen/vo_camera/image: {enabled: false}
  /atlas/sen/vo_camera/camera_info: {enabled: false}
