"""atlas_dke: dynamics, kinematics and environment (the truth) of the atlas lunar-descent SIL.

Pure models (numpy/math only, no ROS): gravity, mass properties, slosh, terrain, actuator
profiles, rigid-body right-hand side, fixed-step integrators, events, initial state.
The one adapter to atlas messages is :mod:`atlas_dke.module`.
"""
