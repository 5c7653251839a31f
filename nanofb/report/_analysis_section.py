"""Report section: linear analysis of the paper's design (stability regions, robust margin, Floquet)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .._io import atomic_savefig
from .._params import Design
from ..analysis import floquet, robust_margin, stability_region
from ..check import check_design
from ._markdown import md_table

__all__ = ["analysis_section"]


def _save(handle: Any, path: Path) -> Path:
    import matplotlib.pyplot as plt  # matplotlib is slow to import: only when a figure is written

    fig = getattr(handle, "figure", None) or plt.gcf()
    atomic_savefig(fig, path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def analysis_section(fb: Design, unc: Design, out: Path, figures: dict[str, Path]) -> tuple[str, dict]:
    """Stability region with the design point, robust and Floquet results; writes PNGs.

    Returns
    -------
    (str, dict)
        Markdown text and the numbers it shows.
    """
    nominal = stability_region(fb, k_x=np.logspace(-1, 3, 81), k_I=np.logspace(-2, 12, 81), progress=False)
    figures["region_nominal"] = _save(nominal.plot(), out / "region_nominal.png")
    robust = stability_region(unc, k_x=np.logspace(-1, 4, 41), k_I=np.logspace(-2, 14, 41), robust=True,
                              floquet=True, floquet_grid=16, mc_samples=50, mc_grid=8, progress=False)
    figures["region_robust"] = _save(robust.plot(), out / "region_robust.png")
    locked = robust_margin(unc, phase="locked")
    indep = robust_margin(unc, phase="independent")
    flo = floquet(unc)
    chk = {c.name: c for c in check_design(unc).conditions}
    kI_nom = chk["kI_nominal"].rhs
    mods = ", ".join(f"{abs(m):.3g}" for m in flo.multipliers[:3])
    rows = [
        ["nominal Routh-Hurwitz bound on k_I at k_x = 5 N/m", f"{kI_nom:.3g} N/(m*s)",
         "paper's `kI without uncertainties`, same expression once the 1/m is restored"],
        ["paper's `Upper bound of kI` with its uncertainties", f"{chk['kI_robust'].rhs:.3g} N/(m*s)",
         "negative: the paper's sufficient robust set is empty at k_x = 5"],
        ["paper's Delta_x vs k_c + k_x",
         f"{chk['uncertainty_delta_x'].lhs:.3g} vs {chk['uncertainty_delta_x'].rhs:.3g} N/m",
         "`Bounds of the uncertainties`"],
        ["exact worst-case stiffness loss, locked phases", f"{locked.delta_x:.3g} N/m",
         "plant phase = controller phase + Dphi (short travel)"],
        ["exact worst-case stiffness loss, independent phases", f"{indep.delta_x:.3g} N/m",
         "Da != 0 lets the phases drift apart as travel grows"],
        ["robustly stable at the paper's gains (locked / independent)",
         f"{locked.stable} / {indep.stable}", "frozen time, every parameter of the box and every phase"],
        ["largest tolerated fraction of the paper's box (locked)", f"{locked.scale_margin:.3g}",
         "factor on every |D| that keeps robust stability"],
        ["Floquet multipliers |mu| of the signed uncertain plant (3 largest)", mods,
         f"Floquet {'stable' if flo.stable else 'UNSTABLE'}; frozen-time stable over the period: "
         f"{flo.frozen_stable}"],
        ["region grid: eigenvalues agree with Routh-Hurwitz", f"{nominal.summary()['eig_agreement']:.3g}",
         "fraction of grid points"],
    ]
    md = ['<a id="analysis"></a>', "## Stability regions (linearized error system)", "",
          "Nominal region in the (k_x, k_I) plane from the Routh-Hurwitz boundary of the derived cubic, "
          "verified by batched eigenvalues of the scaled realization.", "",
          "![nominal region](region_nominal.png)", "",
          "Robust region for the paper's uncertainty box (every parameter in [-|D|, |D|] and every lattice "
          "phase, frozen time), the paper's sufficient bound `Upper bound of kI`, the Monte Carlo "
          "cross-check, and the Floquet (time-periodic) stability of the signed uncertain plant "
          "beside its frozen-time stability:", "", "![robust region](region_robust.png)", "",
          md_table(["quantity", "value", "note"], rows), ""]
    numbers = {"kI_nominal_bound": kI_nom, "kI_robust_paper": chk["kI_robust"].rhs,
               "delta_x_locked": locked.delta_x, "delta_x_independent": indep.delta_x,
               "robust_stable_locked": locked.stable, "robust_stable_independent": indep.stable,
               "scale_margin_locked": locked.scale_margin, "floquet_radius": flo.spectral_radius,
               "floquet_stable": flo.stable, "frozen_stable": flo.frozen_stable,
               "region_nominal": nominal.summary(), "region_robust": robust.summary()}
    return "\n".join(md), numbers
