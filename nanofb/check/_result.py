"""Result objects of ``nanofb check``: one :class:`Condition` per inequality."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .._params import to_display
from ..html import check_table_html
from ..plot import PlotHandle
from ._junit import junit_xml
from ._rule import RELATIONS
from ._sources import cite

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = ["Condition", "CheckResult"]


@dataclass(frozen=True)
class Condition:
    """One inequality ``lhs < rhs`` (or ``lhs << rhs``) evaluated for a design.

    Attributes
    ----------
    name : str
        Stable identifier (e.g. ``"kI_nominal"``).
    passed : bool
        ``lhs < rhs`` for ``"<"``; ``lhs * margin <= rhs`` for ``"<<"``.
    lhs, rhs : float
        Both sides in SI units (``nan`` when undefined, ``inf`` allowed).
    unit : str
        SI unit of both sides.
    ratio : float
        ``lhs / rhs``.
    source : str
        The paper's LaTeX ``\\label`` or ``"nanofb: <doc anchor>"``.
    relation : str
        ``"<"`` or ``"<<"``.
    gain_dependent : bool
        Whether ``k_x``, ``k_I``, ``T`` or ``gamma_ft`` can change it.
    description : str
        One sentence: what the inequality guards.
    """

    name: str
    passed: bool
    lhs: float
    rhs: float
    unit: str
    ratio: float
    source: str
    relation: str
    gain_dependent: bool
    description: str

    def __post_init__(self) -> None:
        if self.relation not in RELATIONS:
            raise ValueError(f"relation must be one of {RELATIONS}, got {self.relation!r}")

    @property
    def shown(self) -> tuple[float, float, str]:
        """``(lhs, rhs, unit)`` in the units tables show (the design file's: nm, nN, N/m, ...)."""
        lhs, unit = to_display(self.lhs, self.unit)
        rhs, _ = to_display(self.rhs, self.unit)
        return lhs, rhs, unit

    def brief(self) -> str:
        """``name lhs vs rhs unit`` in the displayed units: one failing row in a sentence."""
        lhs, rhs, unit = self.shown
        return f"{self.name} {lhs:.3g} vs {rhs:.3g} {unit}"

    @property
    def citation(self) -> str:
        """:attr:`source` with the paper's printed number: ``Filtering condition (Eq. (11), Sec. IV.A)``."""
        return cite(self.source)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (SI units); non-finite numbers become ``None`` (JSON ``null``)."""
        return {
            "name": self.name,
            "passed": bool(self.passed),
            "lhs": _json_float(self.lhs),
            "rhs": _json_float(self.rhs),
            "unit": self.unit,
            "ratio": _json_float(self.ratio),
            "source": self.source,
            "relation": self.relation,
            "gain_dependent": bool(self.gain_dependent),
            "description": self.description,
        }


def _json_float(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _fmt(x: float) -> str:
    return "nan" if math.isnan(x) else f"{x:.3g}"


@dataclass(frozen=True)
class CheckResult:
    """All conditions of one design (the result of :func:`nanofb.check.check_design`).

    Attributes
    ----------
    design : str
        Design name.
    conditions : tuple of Condition
    margin : float
        Factor by which ``"<<"`` sides must differ.
    travel : float
        Travel [m] used by the travel-dependent conditions.
    """

    design: str
    conditions: tuple[Condition, ...]
    margin: float
    travel: float

    @property
    def all_passed(self) -> bool:
        """Whether every condition holds."""
        return all(c.passed for c in self.conditions)

    @property
    def success(self) -> bool:
        """Alias of :attr:`all_passed`."""
        return self.all_passed

    @property
    def failed(self) -> tuple[Condition, ...]:
        """The conditions that do not hold."""
        return tuple(c for c in self.conditions if not c.passed)

    def __getitem__(self, name: str) -> Condition:
        for c in self.conditions:
            if c.name == name:
                return c
        raise KeyError(f"no condition {name!r}; known: {', '.join(c.name for c in self.conditions)}")

    def names(self) -> tuple[str, ...]:
        """Condition names in order."""
        return tuple(c.name for c in self.conditions)

    def to_dict(self) -> dict[str, Any]:
        """``{"design", "all_passed", "margin", "travel", "conditions": [...]}``, values SI."""
        return {
            "design": self.design,
            "all_passed": self.all_passed,
            "margin": self.margin,
            "travel": self.travel,
            "conditions": [c.to_dict() for c in self.conditions],
        }

    def to_json(self) -> str:
        """:meth:`to_dict` as strict JSON (no NaN/Infinity literals)."""
        return json.dumps(self.to_dict(), indent=2, allow_nan=False)

    def table(self) -> str:
        """Plain-text table: name, lhs, rhs, unit (the design file's), ratio, need, pass/fail, source."""
        head = ("condition", "lhs", "rhs", "unit", "ratio", "need", "result", "source")
        rows = [head]
        for c in self.conditions:
            need = f"<= {1 / self.margin:.3g}" if c.relation == "<<" else "< 1"
            lhs, rhs, unit = c.shown
            rows.append((c.name, _fmt(lhs), _fmt(rhs), unit, _fmt(c.ratio), need,
                         "pass" if c.passed else "FAIL", c.citation))
        widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
        lines = ["  ".join(cell.ljust(w) for cell, w in zip(r, widths, strict=True)).rstrip() for r in rows]
        lines.insert(1, "  ".join("-" * w for w in widths))
        n_fail = len(self.failed)
        total = len(self.conditions)
        summary = "all conditions pass" if not n_fail else f"{n_fail} of {total} conditions FAIL"
        lines.append("")
        lines.append(f"design {self.design!r}: {summary} (margin {self.margin:g} for '<<', "
                     f"travel {self.travel * 1e9:.3g} nm)")
        return "\n".join(lines)

    def _repr_html_(self) -> str:
        """The check table, pass/fail coloured (Jupyter shows this for a result on its own line)."""
        return check_table_html(self)

    def to_junit_xml(self, *, command: str = "check") -> str:
        """JUnit XML, one test case per condition; the suite is ``nanofb <command> <design>``."""
        return junit_xml(self, command=command)

    def plot(self, ax: Axes | None = None) -> PlotHandle:
        """Bar chart of ``|lhs/rhs|`` per condition (log scale), green for pass and red for fail.

        Parameters
        ----------
        ax : matplotlib Axes, optional
            Where to draw (default a new figure).

        Returns
        -------
        PlotHandle
            Layers ``"bars"`` and ``"limits"`` (the ``<`` and ``<<`` thresholds).
        """
        if ax is None:
            import matplotlib.pyplot as plt  # matplotlib is slow to import: only when drawing

            # constrained layout: the row names (up to 27 characters) stay inside the figure
            _, ax = plt.subplots(figsize=(7, 0.35 * len(self.conditions) + 1.2), layout="constrained")
        handle = PlotHandle(ax.figure, ax)
        names = [c.name for c in self.conditions]
        ratios = np.array([abs(c.ratio) if math.isfinite(c.ratio) else np.nan for c in self.conditions])
        # undefined or infinite ratios are drawn at the right edge, in red when failed
        shown = np.clip(np.where(np.isfinite(ratios), ratios, 1e12), 1e-12, 1e12)
        colors = ["tab:green" if c.passed else "tab:red" for c in self.conditions]
        y = np.arange(len(names))
        handle.add("bars", list(ax.barh(y, shown, color=colors)))
        ax.set_xscale("log")
        ax.set_yticks(y, names)
        ax.invert_yaxis()
        handle.add("limits", [ax.axvline(1.0, color="k", lw=1),
                              ax.axvline(1.0 / self.margin, color="k", lw=1, ls="--")])
        ax.set_xlabel("|lhs / rhs|  (solid: '<' limit, dashed: '<<' limit)")
        ax.set_title(f"nanofb check: {self.design}")
        return handle
