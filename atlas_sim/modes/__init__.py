"""The run modes: composed (one process), hybrid (one process, DDS outside), distributed
(one process per module, stepped by the lockstep master).

May import every room below it: run, bag, ros (the modes that launch nodes reach ROS only
through atlas_sim.ros, never rclpy themselves). Nothing below imports a mode
(tests/test_layout.py checks).
"""
