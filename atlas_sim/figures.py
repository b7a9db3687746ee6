"""Figures without pyplot: every atlas plot is a matplotlib Figure built with the object API.

Purpose
    One way to make a figure for every plot module (the run plots, the campaign and
    sensitivity plots, Bode, Nichols and tune). Importing atlas never selects a backend
    (no ``matplotlib.use``) and creates no pyplot state, so a notebook's inline backend or
    a script's window backend keeps working after any atlas plot, and headless runs need
    no display: ``Figure.savefig`` renders with Agg whatever the backend is.
Assumptions
    A Figure made here is not managed by pyplot: ``plt.show()`` does not show it. A
    notebook displays it as a cell's value; a script saves it (``fig.savefig``), or
    passes a pyplot figure in (``fig=plt.figure()``) to draw into a window.
"""

from __future__ import annotations

from matplotlib.figure import Figure


def subplots(
    nrows: int = 1,
    ncols: int = 1,
    *,
    figsize: tuple[float, float] = (8.0, 5.0),
    fig: Figure | None = None,
    layout: str | None = None,
    **kwargs,
):
    """A Figure of ``figsize`` [in] and its axes (``Figure.subplots`` arguments).

    ``fig``: draw into this Figure (e.g. ``plt.figure()``, for a window) instead of a new one;
    it is cleared and resized first. ``layout``: the Figure's layout engine ("constrained").
    """
    if fig is None:
        fig = Figure(figsize=figsize, layout=layout)
    else:
        fig.clear()
        fig.set_size_inches(*figsize)
        fig.set_layout_engine(layout)
    return fig, fig.subplots(nrows, ncols, **kwargs)
