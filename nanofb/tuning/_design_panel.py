"""The notebooks' "design and validate" button: ``nanofb design --validate`` on the chosen preset.

:class:`DesignPanel` runs :func:`nanofb.design.design_validate` on the design its ``get_design``
returns (the tuner's chosen preset), shows each stage of the search in a progress line as it
happens, then the verdict, the controller with units, the validation table and, when not validated,
the limits. Its button callback is wrapped by the app's :func:`guarded_callback`.
"""

from __future__ import annotations

import html
from collections.abc import Callable
from typing import Any

from .._params import Design
from ..design import DesignSearch, design_validate

__all__ = ["DesignPanel"]

_PRE = '<pre style="font-family:monospace;font-size:12px;margin:0">{}</pre>'


class DesignPanel:
    """A button, a progress line and a result area for :func:`~nanofb.design.design_validate`.

    Parameters
    ----------
    get_design : callable
        Returns the design to search from (the chosen preset).
    guard : callable
        Wraps the button callback (the app's :func:`guarded_callback`).
    seed : int
        Seed of the final validation.

    Attributes
    ----------
    widget : ipywidgets.VBox
    result : DesignSearch or None
        The latest search.
    lines : list of str
        The progress lines of the latest search.
    """

    def __init__(self, get_design: Callable[[], Design], *, guard: Callable[[Any], Any], seed: int = 0):
        import ipywidgets as w  # ipywidgets is slow to import and only needed in Jupyter

        self.get_design = get_design
        self.seed = int(seed)
        self.result: DesignSearch | None = None
        self.lines: list[str] = []
        self.button = w.Button(description="design and validate", icon="cogs",
                               tooltip="nanofb design --validate on the chosen preset (about a minute)")
        self.progress = w.HTML()
        self.out = w.HTML()
        self.button.on_click(guard(lambda _: self.run()))
        self.widget = w.VBox([self.button, self.progress, self.out])

    def _say(self, text: str) -> None:
        self.lines.append(text)
        self.progress.value = _PRE.format(html.escape(f"design: {text}"))

    def run(self) -> DesignSearch:
        """Run the search (the button); the panel shows progress, then the outcome."""
        design = self.get_design()
        self.lines = []
        self.out.value = ""
        self.button.disabled = True
        try:
            res = design_validate(design, seed=self.seed, progress=self._say)
        finally:
            self.button.disabled = False
        self.result = res
        self.out.value = _PRE.format(html.escape(res.header()))
        return res
