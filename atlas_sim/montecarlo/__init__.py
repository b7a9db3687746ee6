"""Monte Carlo campaigns of atlas scenarios: campaign files, dispersions, seeds, Dask
execution, the campaign table, statistics and plots. ``engine`` runs a campaign end to end
(``atlas_sim.api.mc`` calls it); ``cli`` is the command (``./atlas mc``), which calls
``atlas_sim.api.mc``."""
