"""Report sections: linear analysis of the paper's design, and the weak-noise regime."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .._params import Design
from ._markdown import md_table
from ._metrics import linear_prediction, stick_slip

__all__ = ["analysis_section", "weak_noise_section", "WEAK_NOISE_CONTROLLERS"]

#: Estimators run in the weak-noise regime, where the linear theory is meant to hold.
WEAK_NOISE_CONTROLLERS = ("analysis", "ideal", "paper")


def analysis_section(fb: Design, unc: Design, out: Path, figures: dict[str, Path]) -> tuple[str, dict]:
    """Stability region with the design point, robust and Floquet results; writes PNGs.

    Returns
    -------
    (str, dict)
        Markdown text and the numbers it shows.
    """
    import matplotlib.pyplot as plt

    from ..analysis import robust_margin, stability_region

    k_x = np.logspace(-1, 3, 81)
    k_I = np.logspace(-2, 12, 81)
    nominal = stability_region(fb, k_x=k_x, k_I=k_I, progress=False)
    h = nominal.plot()
    fig = getattr(h, "figure", None) or plt.gcf()
    figures["region_nominal"] = out / "region_nominal.png"
    fig.savefig(figures["region_nominal"], dpi=110)
    plt.close(fig)

    k_x_r = np.logspace(-1, 4, 41)
    k_I_r = np.logspace(-2, 14, 41)
    robust = stability_region(
        unc,
        k_x=k_x_r,
        k_I=k_I_r,
        robust=True,
        floquet=True,
        floquet_grid=16,
        mc_samples=50,
        mc_grid=8,
        progress=False,
    )
    h = robust.plot()
    fig = getattr(h, "figure", None) or plt.gcf()
    figures["region_robust"] = out / "region_robust.png"
    fig.savefig(figures["region_robust"], dpi=110)
    plt.close(fig)
    margin = robust_margin(unc)
    s_nom, s_rob = nominal.summary(), robust.summary()
    md = [
        "## Stability regions (linearized error system)",
        "",
        "Nominal region in the (k_x, k_I) plane from the Routh-Hurwitz boundary of the derived cubic, "
        "verified by batched eigenvalues of the scaled realization; the paper's bound `kI without "
        "uncertainties` coincides with the exact nominal boundary.",
        "",
        "![nominal region](region_nominal.png)",
        "",
        "Robust region for the paper's uncertainty box (every parameter in [-|D|, |D|] and every lattice "
        "phase, frozen time), the paper's sufficient bound `Upper bound of kI`, Monte Carlo cross-check "
        "and the Floquet (time-periodic) stability of the signed uncertain plant:",
        "",
        "![robust region](region_robust.png)",
        "",
        md_table(
            ["quantity", "value"],
            [
                [k, f"{v}"]
                for k, v in {
                    **{f"nominal: {k}": v for k, v in s_nom.items()},
                    **{f"robust: {k}": v for k, v in s_rob.items()},
                }.items()
            ],
        ),
        "",
        f"Robust margin of the paper's design: {margin}",
        "",
    ]
    return "\n".join(md), {"nominal": s_nom, "robust": s_rob, "margin": str(margin)}


def weak_noise_section(design: Design, runner: Any) -> tuple[str, dict]:
    """Linear predictions against the simulator where the weak-noise condition holds.

    Returns
    -------
    (str, dict)
        Markdown text and the numbers, with a one-line ``conclusion``.
    """
    from ..check import check_design

    lin = linear_prediction(design)
    chk = {c.name: c for c in check_design(design).conditions}
    rows, numbers = [], {}
    for name in WEAK_NOISE_CONTROLLERS:
        res = runner.run(design, name)
        if res.n_ok < 2:
            rows.append([name, "diverged", "", "", ""])
            continue
        st = res.stationary()
        ratio = st["sigma_x_nm"] / lin["sigma_x_full_nm"]
        rel_se = st["sigma_x_se_nm"] / lin["sigma_x_full_nm"]
        slip = stick_slip(res, design)
        numbers[name] = {
            "sigma_x_nm": st["sigma_x_nm"],
            "ratio": ratio,
            "rel_se": rel_se,
            "mean_error_nm": st["mean_error_nm"],
            "mean_error_se_nm": st["mean_error_se_nm"],
            "stick_slip_index": slip.index,
        }
        rows.append(
            [
                name,
                f"{st['sigma_x_nm']:.3g} +- {st['sigma_x_se_nm']:.2g}",
                f"{ratio:.3f} +- {rel_se:.2g}",
                f"{st['mean_error_nm']:.3g} +- {st['mean_error_se_nm']:.2g}",
                f"{slip.index:.3g}",
            ]
        )
    ok = [n for n, v in numbers.items() if abs(v["ratio"] - 1) <= 3 * v["rel_se"] + 0.05]
    conclusion = (
        f"Weak-noise regime (D_xi = {design.plant.D_xi:.3g} nN^2 s): sigma_x of the linear theory "
        f"({lin['sigma_x_full_nm']:.3g} nm) is matched (3 SE + 5%) by: "
        f"{', '.join(ok) if ok else 'none'} of {', '.join(numbers)}."
    )
    md = [
        "## Weak-noise regime, where the linear theory is meant to hold",
        "",
        f"Design `weak-noise`: the paper's feedback design with D_xi = {design.plant.D_xi:.3g} nN^2 s, so "
        "that "
        f"`weak_noise_position` (ratio {chk['weak_noise_position'].ratio:.3g}) and `weak_noise_velocity` "
        f"(ratio {chk['weak_noise_velocity'].ratio:.3g}) hold by the default margin 10. Linear predictions: "
        f"sigma_x = {lin['sigma_x_full_nm']:.3g} nm (Lyapunov, with k_I; paper's formula "
        f"{lin['sigma_x_paper_nm']:.3g} nm), sigma_v = {lin['sigma_v_paper_nm_per_s']:.3g} nm/s, "
        "mean tracking error 0.",
        "",
        md_table(
            ["estimator", "sigma_x [nm]", "sigma_x / linear", "mean error [nm]", "stick-slip index"], rows
        ),
        "",
        conclusion,
    ]
    return "\n".join(md), {"linear": lin, "sim": numbers, "conclusion": conclusion}
