"""Report section: ``nanofb check`` of the paper's designs, one table per design."""

from __future__ import annotations

from ..check import CheckResult
from ._markdown import check_md

__all__ = ["checks_markdown"]


def checks_markdown(checks: dict[str, CheckResult]) -> str:
    """The section: a heading and, per design name, the table of its conditions (Markdown)."""
    lines = ['<a id="check"></a>', "## `nanofb check` of the paper's designs"]
    for name, res in checks.items():
        lines += ["", f"### {name}", "", check_md(res)]
    return "\n".join(lines)
