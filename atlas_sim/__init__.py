"""atlas_sim: the atlas framework (scheduler, lockstep, runtime, recorder, CLI)."""
