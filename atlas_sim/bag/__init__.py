"""Recording: the recorder (canonical order, digest), the MCAP bag writer and its repair, the
bag command, the visualisation messages derived from a run, the live view and the Foxglove
layout.

May import: run, atlas_io, atlas_core, atlas_sim.events and atlas_sim.analysis. Never a mode,
ros module or rclpy (tests/test_layout.py checks).
"""
