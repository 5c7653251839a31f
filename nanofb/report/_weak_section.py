"""Report section: the weak-noise regime, where the linear theory is meant to hold."""

from __future__ import annotations

from typing import Any

from .._params import Design
from ..check import check_design
from ..sim import MIN_STATIONARY_PATHS
from ..validate import Runner, linear_prediction, stick_slip
from ._markdown import md_table
from ._sections import ESTIMATORS

__all__ = ["weak_noise_section", "weak_run_size", "FAST_SAMPLED_PATHS"]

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
