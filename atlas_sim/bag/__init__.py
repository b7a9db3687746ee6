"""Recording: the recorder (canonical order, digest), the MCAP bag writer and its repair, the
bag command, the visualisation topics derived from a run (their messages and codecs are
atlas_io's: ``atlas_io.viz``), the live view and the Foxglove layout.

May import: run, atlas_io, atlas_core, atlas_sim.events and atlas_sim.analysis. Never a mode,
ros module or rclpy (tests/test_layout.py checks).
"""
