"""Report sections: linear analysis of the paper's design, and the weak-noise regime."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .._io import atomic_savefig
from .._params import Design
from ..analysis import floquet, robust_margin, stability_region
from ..check import check_design
from ..estimators import ESTIMATOR_ENTRIES
from ..sim import MIN_STATIONARY_PATHS
from ..validate import Runner, linear_prediction, stick_slip
from ._markdown import md_table

__all__ = ["analysis_section", "weak_noise_section", "weak_run_size", "ESTIMATORS", "FAST_SAMPLED_PATHS"]

#: The estimator realizations the report runs side by side (controller keys of :mod:`nanofb.sim`):
#: on the paper's designs, and in the weak-noise regime where the linear theory is meant to hold
#: (the entries of :data:`nanofb.estimators.ESTIMATOR_ENTRIES` marked ``in_report``: a view).
ESTIMATORS = tuple(name for name, e in ESTIMATOR_ENTRIES.items() if e.in_report)


#: Paths of a weak-noise `paper` run with more than :data:`FAST_SAMPLES` controller samples per path:
#: its root solve at every sample makes it the report's most expensive run (``weak-noise-fast``,
#: 1e5 samples per path), and its result (sigma_x ~2e5 times the linear value, the lock's mean
#: error) needs no 20 paths.
FAST_SAMPLED_PATHS = 8
FAST_SAMPLES = 2e4


def weak_run_size(design: Design, estimator: str, runner: Runner) -> dict[str, Any]:
    """``n_paths`` of a weak-noise run (``{}``: the settings'), capped for fast-sampled `paper` runs."""
    s = runner.settings
    if estimator == "paper" and s.t_end / design.controller.sample_period > FAST_SAMPLES:
        return {"n_paths": min(s.n_paths, FAST_SAMPLED_PATHS)}
    return {}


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


def weak_noise_section(designs: Design | tuple[Design, ...], runner: Runner) -> tuple[str, dict]:
    """Linear predictions against the simulator where the weak-noise condition holds.

    Parameters
    ----------
    designs : Design or tuple of Design
        Weak-noise designs (``weak-noise``, ``weak-noise-fast``: the same plant, sampled at
        ``T/100`` and ``T/2000``); the first one's conditions are quoted.
    runner : Runner

    Returns
    -------
    (str, dict)
        Markdown text and the numbers (``sim[design][estimator]``), with a one-line ``conclusion``.
    """
    designs = (designs,) if isinstance(designs, Design) else tuple(designs)
    design = designs[0]
    lin = linear_prediction(design)
    chk = {c.name: c for c in check_design(design).conditions}
    rows, numbers, ok = [], {}, []
    for d in designs:
        ff = check_design(d)["sampled_lattice_feedforward"].ratio
        numbers[d.name] = {}
        label = f"{d.name} (Ts = {d.controller.sample_period:g} s, ff ratio {ff:.3g})"
        for name in ESTIMATORS:
            res = runner.run(d, name, **weak_run_size(d, name, runner))
            if res.n_ok < MIN_STATIONARY_PATHS:
                rows.append([label, name, "diverged", "", "", ""])
                continue
            st = res.stationary()
            ratio = st["sigma_x_nm"] / lin["sigma_x_full_nm"]
            rel_se = st["sigma_x_se_nm"] / lin["sigma_x_full_nm"]
            slip = stick_slip(res, d)
            numbers[d.name][name] = {
                "sigma_x_nm": st["sigma_x_nm"],
                "ratio": ratio,
                "rel_se": rel_se,
                "mean_error_nm": st["mean_error_nm"],
                "mean_error_se_nm": st["mean_error_se_nm"],
                "stick_slip_index": slip.index,
            }
            if abs(ratio - 1) <= 3 * rel_se:
                ok.append(f"{name} @ {d.name}")
            rows.append(
                [
                    label,
                    name,
                    f"{st['sigma_x_nm']:.3g} +- {st['sigma_x_se_nm']:.2g}",
                    f"{ratio:.3g} +- {rel_se:.2g}",
                    f"{st['mean_error_nm']:.3g} +- {st['mean_error_se_nm']:.2g}",
                    f"{slip.index:.3g}",
                ]
            )
    tried = [f"{n} @ {d}" for d, v in numbers.items() for n in v]
    conclusion = (
        f"Weak-noise regime (D_xi = {design.plant.D_xi:.3g} nN**2*s): sigma_x of the linear theory "
        f"({lin['sigma_x_full_nm']:.3g} nm) is matched within 3 standard errors by: "
        f"{', '.join(ok) if ok else 'none'} (of {', '.join(tried)})."
    )
    md = [
        '<a id="weak"></a>',
        "## Weak-noise regime, where the linear theory is meant to hold",
        "",
        f"Design `{design.name}`: the paper's feedback design with D_xi = {design.plant.D_xi:.3g} nN**2*s, "
        "so that "
        f"`weak_noise_position` (ratio {chk['weak_noise_position'].ratio:.3g}) and `weak_noise_velocity` "
        f"(ratio {chk['weak_noise_velocity'].ratio:.3g}) hold by the default margin 10. Linear predictions: "
        f"sigma_x = {lin['sigma_x_full_nm']:.3g} nm (Lyapunov, with k_I; paper's formula "
        f"{lin['sigma_x_paper_nm']:.3g} nm), sigma_v = {lin['sigma_v_paper_nm_per_s']:.3g} nm/s, "
        "mean tracking error 0. The same plant is run at two sample periods; the ff ratio is the "
        "`sampled_lattice_feedforward` condition (needs <= 0.1)."
        + ("".join(f" `paper` at {d.name}: {weak_run_size(d, 'paper', runner)['n_paths']} paths (more than "
                   f"{FAST_SAMPLES:g} samples per path, each with the loop's root solve)."
                   for d in designs if weak_run_size(d, "paper", runner))),
        "",
        md_table(
            ["design", "estimator", "sigma_x [nm]", "sigma_x / linear", "mean error [nm]",
             "stick-slip index"], rows
        ),
        "",
        conclusion,
    ]
    return "\n".join(md), {"linear": lin, "sim": numbers, "conclusion": conclusion}
