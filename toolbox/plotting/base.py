"""What every plotting module shares."""

from __future__ import annotations

from matplotlib.axes import Axes
from matplotlib.figure import Figure

__all__ = ["figure_axes"]


def figure_axes(ax: Axes | None, figsize: tuple[float, float]) -> tuple[Figure, Axes]:
    """The figure of ``ax``, or a new figure of ``figsize`` inches with one axes.

    Figures are built without pyplot, so the library never touches global figure state.

    Examples
    --------
    >>> fig, ax = figure_axes(None, (4.0, 3.0))
    >>> fig.get_size_inches().tolist(), figure_axes(ax, (1.0, 1.0))[0] is fig
    ([4.0, 3.0], True)
    """
    if ax is not None:
        fig = ax.figure
        assert isinstance(fig, Figure)
        return fig, ax
    fig = Figure(figsize=figsize, layout="constrained")
    return fig, fig.add_subplot()
