"""Markdown helpers of the report's sections, and the writer of ``report.md`` from their parts.

The lowest module of :mod:`nanofb.report`: it imports no other module of the package.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from .._io import atomic_text_stream
from ..check import PAPER_NUMBERS, CheckResult

__all__ = ["write_report", "md_table", "check_md", "conclusion_lines", "number_of"]


def md_table(head: list[str], rows: list[list[str]]) -> str:
    """A GitHub-flavoured Markdown table (pipes in cells escaped)."""
    esc = [[str(c).replace("|", "\\|") for c in r] for r in rows]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in esc]
    return "\n".join(lines)


def number_of(source: str) -> str:
    """`` (Eq. (11), Sec. IV.A)`` for a label of the paper, else empty."""
    number = PAPER_NUMBERS.get(source)
    return f" ({number})" if number else ""


def check_md(res: CheckResult) -> str:
    """The conditions of a ``check`` as a Markdown table, with the count of failures."""
    rows = []
    for c in res.conditions:
        lhs, rhs, unit = c.shown
        rows.append(
            [
                f"`{c.name}`",
                f"{lhs:.3g}",
                f"{rhs:.3g}",
                unit,
                f"{c.ratio:.3g}",
                c.relation,
                "pass" if c.passed else "**FAIL**",
                c.citation,
            ]
        )
    head = ["condition", "lhs", "rhs", "unit", "ratio", "relation", "result", "source"]
    n_fail = len(res.failed)
    return md_table(head, rows) + (
        f"\n\n{n_fail} of {len(res.conditions)} conditions fail (margin {res.margin:g} for `<<`)."
    )


def conclusion_lines(conclusions: list[tuple[str, str]]) -> list[str]:
    """Numbered conclusions, each with a link to its section (``(text, anchor)`` pairs)."""
    if len(conclusions) > 10:
        raise ValueError(f"at most ten conclusions, got {len(conclusions)}")
    return [f"{i}. {text} [(section)](#{anchor})" for i, (text, anchor) in enumerate(conclusions, 1)]


def write_report(path: Path, sections: Iterable[str]) -> Path:
    """Write the Markdown of ``sections`` (in order) to ``path``, a blank line between two sections.

    The sections are streamed to a temporary file beside ``path`` that replaces it once every one
    is written (:func:`nanofb._io.atomic_text_stream`), so the report's whole text is never held at once
    and a section that fails leaves an older report in place.

    Returns
    -------
    Path
        ``path``.
    """
    with atomic_text_stream(path) as fh:
        for i, text in enumerate(sections):
            fh.write(text if i == 0 else "\n\n" + text)
    return path
