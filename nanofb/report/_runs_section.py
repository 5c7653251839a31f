"""Report section: every ensemble the reproduction ran, with its size, step, status and wall time."""

from __future__ import annotations

from typing import Any

from ._markdown import md_table

__all__ = ["runs_markdown"]


def runs_markdown(runs: list[dict[str, Any]], wall_time_s: float) -> str:
    """The section "Runs": one row per entry of :attr:`nanofb.validate.Runner.log`, and the total time."""
    rows = [
        [
            r["design"],
            r["controller"],
            str(r["paths"]),
            f"{r['t_end_s']:g}",
            f"{r['dt_s']:.3g}",
            ", ".join(f"{k}: {v}" for k, v in r["status"].items()),
            f"{r['wall_time_s']:.1f}",
        ]
        for r in runs
    ]
    return "\n".join([
        '<a id="runs"></a>',
        "## Runs",
        "",
        md_table(["design", "controller", "paths", "t_end [s]", "dt [s]", "status", "wall [s]"], rows),
        "",
        f"Total wall time {wall_time_s:.1f} s.",
        "",
    ])
