"""atlas_io: the message boundary shared by the module adapters and the framework.

Sim-time stamps and headers, array fields (``msgutil``). It sits between the pure models
and the adapters: atlas_core <- models <- atlas_io <- module adapters <- atlas_sim.
"""
