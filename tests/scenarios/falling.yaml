# Framework test scenario: a 1-D falling body with an altimeter, a descent-rate
# controller and one throttled engine (tests/toy_modules.py).
name: falling
seed: 7
t_max_s: 120
tick_s: 0.125
watchdog_s: 5.0
modules:
  dke: {period_s: 0.125, class: "tests.toy_modules:ToyDke", params: {h0_m: 60.0, v0_mps: -2.0}}
  sen: {period_s: 0.125, class: "tests.toy_modules:ToySen"}
  gnc: {period_s: 0.125, class: "tests.toy_modules:ToyGnc"}
  act: {period_s: 0.25, class: "tests.toy_modules:ToyAct"}
links:
  /atlas/dke/imu_ideal: {enabled: false}
  /atlas/sen/imu: {enabled: false}
  /atlas/sen/star_tracker: {enabled: false}
  /atlas/sen/craters: {enabled: false}
  /atlas/sen/vo: {enabled: false}
  /atlas/sen/hda: {enabled: false}
  /atlas/sen/laser_altimeter: {enabled: false}
  /atlas/sen/doppler: {enabled: false}
  /atlas/sen/radar_altimeter: {period_s: 0.25, latency_s: 0.125}
  /atlas/gnc/rcs_cmd: {enabled: false}
  /atlas/gnc/telemetry: {enabled: false}
  /atlas/act/telemetry: {enabled: false}
  /atlas/act/gauging: {enabled: false}
