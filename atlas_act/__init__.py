"""atlas_act: main engines and RCS of the lander (delays, limits, errors, modulation, propellant).

Pure models: params, rcs_geometry, main_engine, rcs, propellant, profile, errors, command,
model. Adapter: module.ActModule (imports atlas_msgs). Benchmark: bench.bench().
"""
