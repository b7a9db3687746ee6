"""atlas_io: the message boundary shared by the module adapters and the framework.

It holds every message representation and codec of a run: the lean message classes
(``messages``), the CDR encoders and decoders generated from the message types for every
topic, the lockstep protocol and /clock included (``cdr``, with the one lookup of a message
class and the one table of primitive layouts), the visualisation messages (``viz``), the
bulk decoder of recorded columns (``cdrbulk``) and the rosbags type store (``typestore``);
sim-time stamps and headers, array fields (``msgutil``). It imports neither atlas_sim nor
rclpy (tests/test_layout.py checks). It sits between the pure models and the adapters:
atlas_core <- models <- atlas_io <- module adapters <- atlas_sim.
"""
