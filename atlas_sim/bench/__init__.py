"""Benchmarks: ``./atlas bench`` (cli), the flight software's benchmark (gnc), the message
path (msgpath), null modules (mods) and the scenarios they fly (scenarios/).

May import every room; nothing imports it but atlas_sim.cli.
"""
