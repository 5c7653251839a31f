"""Write ``report.md`` of a reproduction."""

from __future__ import annotations

from typing import TYPE_CHECKING

from .._io import atomic_write_text
from ..check import PAPER_NUMBERS

if TYPE_CHECKING:
    from ..check import CheckResult
    from ..validate import RunSettings
    from ._reproduce import Reproduction  # _reproduce imports this module

__all__ = ["write_report", "md_table"]


def md_table(head: list[str], rows: list[list[str]]) -> str:
    """A GitHub-flavoured Markdown table (pipes in cells escaped)."""
    esc = [[str(c).replace("|", "\\|") for c in r] for r in rows]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in esc]
    return "\n".join(lines)


def _number_of(source: str) -> str:
    """`` (Eq. (11), Sec. IV.A)`` for a label of the paper, else empty."""
    number = PAPER_NUMBERS.get(source)
    return f" ({number})" if number else ""


def _check_md(res: CheckResult) -> str:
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


def write_report(result: Reproduction, settings: RunSettings, analysis_md: str, weak_md: str) -> None:
    """Write ``result.report`` from a :class:`~nanofb.report.Reproduction`."""
    s = settings
    lines: list[str] = [
        "# nanofb reproduction of Zhang et al., *Suppressing nano-scale stick-slip motion by feedback*",
        "",
    ]
    mode = (
        "**QUICK MODE**: fewer paths and shorter runs than the paper; statistics are rough. "
        if result.quick
        else ""
    )
    interval = f"{s.save_every:g} s" if s.save_every else "a few ms (see Runs)"
    lines += [
        f"{mode}Ensembles: {s.n_paths} paths x {s.t_end:g} s per run, seed {s.seed}, output every "
        f"{interval}. Every number below is computed by nanofb from the paper's equations "
        "(symbolic derivation) or from its nonlinear simulator; the paper's quoted values appear only "
        "in the 'paper says' column.",
        "",
        "## Conclusions",
        "",
    ]
    lines += [f"- {c}" for c in result.conclusions]
    lines += ["", "## The paper's numbers against nanofb's", ""]
    rows = [
        [r.claim.statement, f"`{r.claim.source}`{_number_of(r.claim.source)}", r.quoted, r.computed,
         f"**{r.verdict}**", r.why]
        for r in result.rows
    ]
    lines.append(md_table(["claim", "where", "paper says", "nanofb computes", "verdict", "why / how"], rows))
    lines += [
        "",
        "## Open loop (`Plot of the motion of the sample pushed by constant control`)",
        "",
        "![open loop](open_loop.png)",
        "",
        "## Feedback vs open loop (`Plot of the motion of the sample pushed by feedback control`)",
        "",
        "Three realizations of the estimator run side by side: `paper` (the causal sampled-data window "
        "filter and position estimate of the paper), `analysis` (the paper's analysis assumption, "
        "`xhat - x` decays as exp(-gamma_ft t)) and `ideal` (`xhat = x`). The gap between them is a result.",
        "",
        "![feedback](feedback.png)",
        "",
    ]
    stat_rows = []
    for label, stats in (
        ("nominal", result.extra["stationary"]),
        ("uncertain", result.extra["stationary_uncertain"]),
    ):
        for name, st in stats.items():
            stat_rows.append(
                [
                    label,
                    name,
                    f"{st['mean_error_nm']:.3g} +- {st['mean_error_se_nm']:.2g}",
                    f"{st['sigma_x_nm']:.3g} +- {st['sigma_x_se_nm']:.2g}",
                    f"{st['sigma_v_nm_per_s']:.3g}",
                    f"{st['window_s'][0]:g}-{st['window_s'][1]:g}",
                ]
            )
    lines.append(
        md_table(
            [
                "plant",
                "controller",
                "mean error E(x)-x* [nm]",
                "sigma_x [nm]",
                "sigma_v (instantaneous) [nm/s]",
                "window [s]",
            ],
            stat_rows,
        )
    )
    slip_rows = [
        [
            k,
            f"{v.index:.3g}",
            f"{v.stuck_fraction:.2f}",
            f"{v.force_peak_to_peak:.3g}",
            f"{v.noise_floor:.3g}",
            {True: "yes", False: "no", None: "undecided (noise)"}[v.present],
        ]
        if v is not None
        else [k, "every path stopped", "", "", "", ""]
        for k, v in result.extra["stick_slip"].items()
    ]
    lines += [
        "",
        "Stick-slip criterion (on the ensemble-mean path): the windowed velocity over a quarter "
        "lattice period exceeds 2 v*.",
        "",
        md_table(
            ["run", "max windowed velocity / v*", "stuck fraction", "F_p peak-to-peak [nN]",
             "noise floor / v*", "stick-slip"],
            slip_rows,
        ),
        "",
    ]
    lines += ["## `nanofb check` of the paper's designs", ""]
    for name, res in result.checks.items():
        lines += [f"### {name}", "", _check_md(res), ""]
    lines += [analysis_md, "", weak_md, "", "## Runs", ""]
    run_rows = [
        [
            r["design"],
            r["controller"],
            str(r["paths"]),
            f"{r['t_end_s']:g}",
            f"{r['dt_s']:.3g}",
            ", ".join(f"{k}: {v}" for k, v in r["status"].items()),
            f"{r['wall_time_s']:.1f}",
        ]
        for r in result.runs
    ]
    lines.append(
        md_table(["design", "controller", "paths", "t_end [s]", "dt [s]", "status", "wall [s]"], run_rows)
    )
    lines += ["", f"Total wall time {result.wall_time_s:.1f} s.", ""]
    atomic_write_text(result.report, "\n".join(lines))
