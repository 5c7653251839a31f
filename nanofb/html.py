"""HTML for notebooks: the ``nanofb check`` table with pass/fail colouring, and result summaries.

``CheckResult._repr_html_`` and the tuner use :func:`check_table_html`; the other result classes
use :func:`result_html` (a table of their fields) as their ``_repr_html_``. A low layer (numpy and
the standard library only), so that every package's results can import it: the check table takes
any object with the fields of a :class:`~nanofb.check.CheckResult` (:class:`ConditionTable`).
"""

from __future__ import annotations

import dataclasses
import html
import math
from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np

__all__ = ["PASS_COLOR", "FAIL_COLOR", "ConditionRow", "ConditionTable", "check_table_html", "error_html",
           "result_html"]

#: Row background of a condition that holds / fails.
PASS_COLOR = "#e6f4ea"
FAIL_COLOR = "#fce8e6"


class ConditionRow(Protocol):
    """What the check table reads of a condition (:class:`nanofb.check.Condition` has it)."""

    name: str
    relation: str
    passed: bool
    ratio: float
    gain_dependent: bool
    citation: str
    description: str

    @property
    def shown(self) -> tuple[float, float, str]:
        """Left side, right side and unit in the design file's units."""


class ConditionTable(Protocol):
    """What the check table reads of a result (:class:`nanofb.check.CheckResult` has it)."""

    design: str
    margin: float

    @property
    def conditions(self) -> Sequence[ConditionRow]:
        """The conditions, in the table's order."""


def _num(x: float) -> str:
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.3g}"


def check_table_html(result: ConditionTable, *, title: str | None = None) -> str:
    """Render a :class:`~nanofb.check.CheckResult` as an HTML table.

    One row per condition, in the order of ``result.conditions``: name, left
    and right side in the design file's units (nm, nN, N/m, ...), unit, ratio, what the
    ratio must be, the verdict, whether the gains can change it, and the paper's equation
    label with its printed number. Rows that pass get
    the background :data:`PASS_COLOR`, failing rows :data:`FAIL_COLOR`; each
    ``<tr>`` carries ``class="pass"`` or ``class="fail"`` and
    ``data-condition="<name>"``. All text is HTML-escaped.

    Parameters
    ----------
    result : CheckResult or ConditionTable
    title : str, optional
        Caption (default: the design name and the pass count).

    Returns
    -------
    str
        A self-contained ``<div>`` with inline styles (no external CSS).
    """
    conds = list(result.conditions)
    n_fail = sum(not c.passed for c in conds)
    summary = ("all conditions pass" if n_fail == 0
               else f"{n_fail} of {len(conds)} conditions FAIL")
    caption = title if title is not None else f"nanofb check: {result.design} ({summary})"
    head = ("condition", "lhs", "rhs", "unit", "ratio", "need", "result", "gains can fix", "source")
    cell = "padding:2px 6px;border-bottom:1px solid #ddd;text-align:left"
    parts = [
        '<div class="nanofb-check">',
        '<table style="border-collapse:collapse;font-family:monospace;font-size:12px">',
        f'<caption style="text-align:left;font-weight:bold;padding:4px">{html.escape(caption)}</caption>',
        "<thead><tr>" + "".join(f'<th style="{cell}">{html.escape(h)}</th>' for h in head) + "</tr></thead>",
        "<tbody>",
    ]
    for c in conds:
        need = f"<= {1 / result.margin:.3g}" if c.relation == "<<" else "< 1"
        verdict = "pass" if c.passed else "FAIL"
        color = PASS_COLOR if c.passed else FAIL_COLOR
        lhs, rhs, unit = c.shown
        cells = (c.name, _num(lhs), _num(rhs), unit, _num(c.ratio), need, verdict,
                 "yes" if c.gain_dependent else "no (plant)", c.citation)
        row = "".join(f'<td style="{cell}">{html.escape(str(v))}</td>' for v in cells)
        title_attr = html.escape(c.description, quote=True)
        cls = "pass" if c.passed else "fail"
        name_attr = html.escape(c.name, quote=True)
        parts.append(f'<tr class="{cls}" data-condition="{name_attr}" title="{title_attr}" '
                     f'style="background:{color}">{row}</tr>')
    parts += ["</tbody>", "</table>",
              f'<div style="font-size:11px;color:#555">margin {result.margin:g} for "&lt;&lt;" conditions; '
              f"hover a row for what it guards</div>", "</div>"]
    return "\n".join(parts)


def error_html(message: str) -> str:
    """A one-line red message box (an invalid widget value, a failed computation)."""
    return (f'<div class="nanofb-error" style="color:#a50e0e;background:{FAIL_COLOR};padding:4px;'
            f'font-family:monospace">{html.escape(message)}</div>')


def _value_text(value: Any) -> str:
    if isinstance(value, bool | np.bool_):
        return str(bool(value))
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        return _num(float(value))
    if isinstance(value, complex | np.complexfloating):
        return f"{value:.3g}"
    if isinstance(value, str):
        return value if len(value) <= 80 else value[:77] + "..."
    if isinstance(value, np.ndarray):
        if value.size <= 4 and value.ndim <= 1:
            return "[" + ", ".join(_value_text(v) for v in value.tolist()) + "]"
        return f"array {value.dtype} {value.shape}"
    if isinstance(value, list | tuple) and len(value) <= 4 and all(
            isinstance(v, int | float | str | np.number) for v in value):
        return "(" + ", ".join(_value_text(v) for v in value) + ")"
    if isinstance(value, list | tuple | dict):
        return f"{type(value).__name__} of {len(value)}"
    return type(value).__name__


def result_html(self: Any) -> str:
    """``_repr_html_`` of a result dataclass: its class name and a table of its fields.

    Scalars are shown, arrays by dtype and shape, nested objects by type; everything is escaped.
    """
    name = type(self).__name__
    items = [(f.name, getattr(self, f.name)) for f in dataclasses.fields(self)] if dataclasses.is_dataclass(
        self) else list(vars(self).items())
    cell = "padding:1px 6px;text-align:left;border-bottom:1px solid #eee"
    rows = "".join(f'<tr><td style="{cell}"><b>{html.escape(k)}</b></td>'
                   f'<td style="{cell}">{html.escape(_value_text(v))}</td></tr>' for k, v in items)
    return (f'<div class="nanofb-result"><table style="border-collapse:collapse;font-family:monospace;'
            f'font-size:12px"><caption style="text-align:left;font-weight:bold">{html.escape(name)}</caption>'
            f"<tbody>{rows}</tbody></table></div>")
