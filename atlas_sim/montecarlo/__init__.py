"""Monte Carlo campaigns of atlas scenarios: campaign files, dispersions, seeds, Dask
execution, the campaign table, statistics and plots. ``atlas_sim.mc`` is the command."""
