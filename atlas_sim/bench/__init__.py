"""Benchmarks: ``./atlas bench`` (cli), the flight software's benchmark (gnc), the message
path (msgpath), null modules (mods) and the scenarios they fly (scenarios/); the DDS transport
and QoS settings, run on its own (transport: ``./atlas python -m atlas_sim.bench.transport``).

May import every room; nothing imports it but atlas_sim.cli.
"""
