"""The only room that imports rclpy: the lockstep protocol and its checks, the master, the
generic module node, the recorder node, the executor, QoS and the Fast DDS profile.

May import: run, bag, atlas_io, atlas_core and the model packages. Never a mode
(tests/test_layout.py checks).
"""
