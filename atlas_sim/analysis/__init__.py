"""Post-run analysis of atlas bags: reading (bagread), figures (metrics), plots, report.

``atlas_sim.analysis.cli`` is the command; this package holds the pure pieces it chains:
bag -> column arrays -> metrics dict -> PNG plots -> report.html.
"""
