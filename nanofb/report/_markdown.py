"""Write ``report.md`` of a reproduction."""

from __future__ import annotations

from typing import TYPE_CHECKING

from .._io import atomic_write_text
from ..check import PAPER_NUMBERS

if TYPE_CHECKING:
    from ..check import CheckResult
    from ..validate import RunSettings
    from ._reproduce import Reproduction  # _reproduce imports this module

__all__ = ["write_report", "md_table", "check_md"]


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


def write_report(result: Reproduction, settings: RunSettings, sections: dict[str, str]) -> None:
    """Write ``result.report`` from a :class:`~nanofb.report.Reproduction`.

    ``sections`` holds the Markdown of ``regimes``, ``noise``, ``estimator``, ``works``,
    ``analysis``, ``weak`` and ``sampled``, placed in that order around the tables written here.
    """
    s = settings
    lines: list[str] = [
        "# nanofb reproduction of Zhang et al., *Suppressing nano-scale stick-slip motion by feedback*",
        "",
        "The paper proposes a feedback that makes the tip of an atomic force microscope slide at a constant "
        "velocity over a crystal lattice instead of sticking and slipping. nanofb re-derives its analysis "
        "and re-simulates its model; every number below is computed by nanofb from the paper's equations "
        "(symbolic derivation) or from its nonlinear simulator, and the paper's quoted values appear only "
        "in the 'paper says' column.",
        "",
    ]
    mode = (
        "**QUICK MODE**: fewer paths, shorter runs and fewer sweep cells; statistics are rough. "
        if result.quick
        else ""
    )
    interval = f"{s.save_every:g} s" if s.save_every else "a few ms (see Runs)"
    lines += [
        f"{mode}Ensembles at the paper's noise: {s.n_paths} paths x {s.t_end:g} s per run, seed {s.seed}, "
        f"output every {interval}; the other regimes' sizes are stated where they are used.",
        "",
        '<a id="conclusions"></a>',
        "## Conclusions",
        "",
    ]
    lines += conclusion_lines(result.conclusions)
    lines += ["", '<a id="claims"></a>', "## The paper's numbers against nanofb's", "",
              "Claims about trajectories are decided here at the paper's noise; the "
              "[next section](#regimes) decides them in each regime.", ""]
    rows = [
        [r.claim.statement, f"`{r.claim.source}`{_number_of(r.claim.source)}", r.quoted, r.computed,
         f"**{r.verdict}**", r.why]
        for r in result.rows
    ]
    lines.append(md_table(["claim", "where", "paper says", "nanofb computes", "verdict", "why / how"], rows))
    lines += ["", sections["regimes"], "", sections["noise"], "", sections["estimator"], "",
              sections["works"], "", '<a id="paper-noise"></a>', "## Statistics at the paper's noise", ""]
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
    lines += ['<a id="check"></a>', "## `nanofb check` of the paper's designs", ""]
    for name, res in result.checks.items():
        lines += [f"### {name}", "", check_md(res), ""]
    lines += [sections["analysis"], "", sections["weak"], "", sections["sampled"], "",
              '<a id="runs"></a>', "## Runs", ""]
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
