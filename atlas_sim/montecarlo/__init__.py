"""Monte Carlo campaigns of atlas scenarios: campaign files, dispersions, seeds, Dask
execution, the campaign table, statistics and plots. ``cli`` is the command
(``./atlas mc``)."""
