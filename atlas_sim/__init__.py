"""atlas_sim: the atlas framework, in rooms (each says what it holds and may import).

- run/: scenario, schedule, runtime, run directory, summary, ICD (no mode, ros or bag);
- modes/: composed, hybrid, distributed;
- ros/: the only room that imports rclpy (lockstep, master, nodes, QoS);
- bag/: recorder, bag writer and tool, visualisation, live view (no mode, no ros);
- bench/: ``./atlas bench``;
- analysis/, linear/, montecarlo/, replay/: the tools, each with its command line (cli);
- here: cli (the ./atlas dispatcher), api, warmup, events, figures.

tests/test_layout.py checks the import rules.
"""
