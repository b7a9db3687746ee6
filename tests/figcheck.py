"""What a person checks on a figure at a glance, as assertions: every axis label names its
unit, nothing is cut at the canvas edge, every labelled trace has one legend entry and no entry
is repeated. Used by the tests of the run, campaign, linearize and tune figures."""

import re

UNIT = re.compile(r"\[[^\]]+\]")


def legend_labels(fig):
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    return [t.get_text() for lg in legends for t in lg.get_texts()]


def traces(ax):
    return [
        a
        for a in list(ax.lines) + list(ax.collections) + list(ax.patches)
        if a.get_label() and not a.get_label().startswith("_")
    ]


def _categorical(axis) -> bool:
    texts = [t.get_text().replace("\u2212", "-") for t in axis.get_ticklabels() if t.get_text()]
    try:
        [float(t) for t in texts]
    except ValueError:
        return True
    return False


def draw(fig, dpi=80):
    """(fig, renderer) of the figure drawn as the tools save it (Agg, at ``dpi``)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig.set_dpi(dpi)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return fig, canvas.get_renderer()


def assert_reads_at_a_glance(fig, renderer, kind):
    canvas = fig.bbox
    # every axis label names its unit (the first column's y label and the bottom row's x label
    # at least: a row or column may share them)
    for ax in fig.axes:
        spec = ax.get_subplotspec()
        if spec is None:  # a colour bar or inset
            continue
        for label, needed, axis in (
            (ax.get_ylabel(), spec.is_first_col(), ax.yaxis),
            (ax.get_xlabel(), spec.is_last_row(), ax.xaxis),
        ):
            if not label and _categorical(axis):  # named ticks (parameters, pass/fail) need no unit
                continue
            if needed or label:
                assert UNIT.search(label), f"{kind}: axis label {label!r} has no unit"

    # every title, axis label and legend, and each axes with its drawn tick labels, lies inside
    def inside(what, bb):
        assert (
            bb.x0 >= canvas.x0 - 1 and bb.y0 >= canvas.y0 - 1 and bb.x1 <= canvas.x1 + 1 and bb.y1 <= canvas.y1 + 1
        ), f"{kind}: {what} cut at the edge: {bb} outside {canvas}"

    texts = [t for ax in fig.axes for t in (ax.title, ax.xaxis.label, ax.yaxis.label)]
    texts += [fig._suptitle] if fig._suptitle is not None else []
    for t in texts:
        if t.get_visible() and t.get_text().strip():
            inside(repr(t.get_text()), t.get_window_extent(renderer))
    for lg in list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]:
        inside(f"legend {[x.get_text() for x in lg.get_texts()]}", lg.get_window_extent(renderer))
    for ax in fig.axes:
        inside(f"axes {ax.get_title()!r} with its tick labels", ax.get_tightbbox(renderer))
    # every labelled trace has exactly one legend entry, and no entry is repeated
    labels = legend_labels(fig)
    assert len(labels) == len(set(labels)), f"{kind}: repeated legend entries {labels}"
    for ax in fig.axes:
        for a in traces(ax):
            assert a.get_label() in labels, f"{kind}: trace {a.get_label()!r} has no legend entry"
