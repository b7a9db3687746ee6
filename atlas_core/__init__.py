"""atlas_core: the shared kernel of atlas.

Everything the truth models, the flight software and the framework agree on, with no
dependency but numpy/scipy: frames and constants (``frames``), the vehicle description
with its engine and RCS geometry (``vehicle``, ``rcs_geometry``), the mission and the
nominal initial state (``mission``), typed configuration (``config``), random streams
(``seeding``) and the module contract (``module``).

Layers, imports pointing down only: atlas_core <- models of atlas_dke, atlas_sen,
atlas_act, atlas_gnc <- their module adapters <- atlas_sim (framework). The flight
software (atlas_gnc) imports atlas_core and atlas_msgs only, as an outside team's GNC
would know the vehicle through the interface control document.
"""
