"""Report section: stationary statistics and the stick-slip criterion of the runs at the paper's noise."""

from __future__ import annotations

from typing import Any

from ..validate import StickSlip
from ._markdown import md_table

__all__ = ["statistics_markdown"]


def _stat_rows(stats: dict[str, Any], stats_unc: dict[str, Any]) -> list[list[str]]:
    rows = []
    for label, per in (("nominal", stats), ("uncertain", stats_unc)):
        for name, st in per.items():
            rows.append(
                [
                    label,
                    name,
                    f"{st['mean_error_nm']:.3g} +- {st['mean_error_se_nm']:.2g}",
                    f"{st['sigma_x_nm']:.3g} +- {st['sigma_x_se_nm']:.2g}",
                    f"{st['sigma_v_nm_per_s']:.3g}",
                    f"{st['window_s'][0]:g}-{st['window_s'][1]:g}",
                ]
            )
    return rows


def _slip_rows(slip: dict[str, StickSlip | None]) -> list[list[str]]:
    return [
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
        for k, v in slip.items()
    ]


def statistics_markdown(
    stats: dict[str, Any], stats_unc: dict[str, Any], slip: dict[str, StickSlip | None]
) -> str:
    """The section "Statistics at the paper's noise".

    Parameters
    ----------
    stats, stats_unc : dict
        Per controller, :meth:`nanofb.sim.SimResult.stationary` of the nominal and uncertain runs.
    slip : dict
        Per run, its stick-slip criterion (None where every path stopped).

    Returns
    -------
    str
        Markdown.
    """
    return "\n".join([
        '<a id="paper-noise"></a>',
        "## Statistics at the paper's noise",
        "",
        md_table(
            [
                "plant",
                "controller",
                "mean error E(x)-x* [nm]",
                "sigma_x [nm]",
                "sigma_v (instantaneous) [nm/s]",
                "window [s]",
            ],
            _stat_rows(stats, stats_unc),
        ),
        "",
        "Stick-slip criterion (on the ensemble-mean path): the windowed velocity over a quarter "
        "lattice period exceeds 2 v*.",
        "",
        md_table(
            ["run", "max windowed velocity / v*", "stuck fraction", "F_p peak-to-peak [nN]",
             "noise floor / v*", "stick-slip"],
            _slip_rows(slip),
        ),
    ])
