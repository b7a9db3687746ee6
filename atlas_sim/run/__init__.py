"""Run set-up and schedule: the scenario (the YAML schema), the integer-nanosecond plan, the
module runtime every mode shares, the run directory, the summary, progress, the ICD, and
safe writing of run files.

May import: atlas_core, the model packages, atlas_io, atlas_sim.events, atlas_sim.analysis,
atlas_sim.linear and its own modules. Never a mode, ros or bag module, never rclpy
(tests/test_layout.py checks).
"""
