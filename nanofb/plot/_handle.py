"""The handle every nanofb plot function returns."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from .._io import atomic_savefig

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["PlotHandle"]


@dataclass
class PlotHandle:
    """What a plot drew: every ``.plot()`` of nanofb returns one (python-control's ``ControlPlot``).

    Every ``.plot()`` takes ``ax=`` (an Axes to draw into; for a multi-panel plot a sequence
    of them) and returns this handle.

    Attributes
    ----------
    figure : matplotlib.figure.Figure
    axes : matplotlib.axes.Axes or numpy.ndarray of Axes
        The Axes drawn into; an array of them for a multi-panel plot (``SimResult.plot``).
    lines : dict of str to list
        Artists by layer name (``"nominal"``, ``"robust"``, ``"design"``, ...).
    """

    figure: Figure
    axes: Any
    lines: dict[str, list] = field(default_factory=dict)

    @property
    def axes_list(self) -> list[Axes]:
        """The Axes drawn into, as a flat list (one for a single-panel plot)."""
        items = self.axes.ravel().tolist() if hasattr(self.axes, "ravel") else [self.axes]
        return list(items)

    def add(self, layer: str, artists: Any) -> None:
        """Record ``artists`` (one or a list) under ``layer``."""
        items = list(artists) if isinstance(artists, list | tuple) else [artists]
        self.lines.setdefault(layer, []).extend(items)

    def savefig(self, path: str, **kwargs: Any) -> None:
        """``figure.savefig`` with a tight bounding box, atomically (:func:`nanofb._io.atomic_savefig`)."""
        kwargs.setdefault("bbox_inches", "tight")
        kwargs.setdefault("dpi", 150)
        atomic_savefig(self.figure, path, **kwargs)
