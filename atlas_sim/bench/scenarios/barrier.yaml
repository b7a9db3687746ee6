# Lockstep barrier benchmark: four modules that compute nothing, all due at every stop.
name: barrier
seed: 1
t_max_s: 200
tick_s: 0.125
modules:
  dke: {period_s: 0.125, class: "atlas_sim.bench.mods:NullModule"}
  sen: {period_s: 0.125, class: "atlas_sim.bench.mods:NullModule"}
  gnc: {period_s: 0.125, class: "atlas_sim.bench.mods:NullModule"}
  act: {period_s: 0.125, class: "atlas_sim.bench.mods:NullModule"}
links:
  /atlas/dke/truth: {enabled: false}
  /atlas/dke/imu_ideal: {enabled: false}
  /atlas/sen/imu: {enabled: false}
  /atlas/sen/star_tracker: {enabled: false}
  /atlas/sen/craters: {enabled: false}
  /atlas/sen/vo: {enabled: false}
  /atlas/sen/hda: {enabled: false}
  /atlas/sen/radar_altimeter: {enabled: false}
  /atlas/sen/laser_altimeter: {enabled: false}
  /atlas/sen/doppler: {enabled: false}
  /atlas/gnc/me_cmd: {enabled: false}
  /atlas/gnc/rcs_cmd: {enabled: false}
  /atlas/gnc/telemetry: {enabled: false}
  /atlas/act/profile: {enabled: false}
  /atlas/act/telemetry: {enabled: false}
  /atlas/act/gauging: {enabled: false}
