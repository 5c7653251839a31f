"""Report section: why the paper's estimator leaves a mean error and slips (the lowest-root lock).

The prediction is :func:`nanofb.validate.paper_estimator_bias` (no simulation); the measurement is
:func:`nanofb.validate.measure_paper_loop` on the report's own ``paper`` runs. The mechanism is
derived in docs/paper-estimator.md.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from .._params import Design
from ..sim import SimResult
from ..validate import PaperLoopPrediction, measure_paper_loop, paper_estimator_bias
from . import _figures
from ._markdown import md_table

__all__ = ["estimator_section", "explained", "slips", "SLIP_FRACTION"]

#: A rise of ``x`` by more than this fraction of ``a`` within one output interval counts as a slip.
SLIP_FRACTION = 0.5


def explained(measured: float, se: float, predicted: float, tolerance: float) -> bool:
    """Whether a measured window mean agrees with the prediction: ``|m - p| <= tol + 3 se``.

    ``tolerance`` is the prediction's own bound (:attr:`PaperLoopPrediction.tolerance_nm`); ``se``
    the standard error of the measurement (0 for deterministic runs, nan counts as 0).
    """
    se = 0.0 if not math.isfinite(se) else se
    return bool(abs(measured - predicted) <= tolerance + 3.0 * se)


def slips(
    res: SimResult, a: float, v_star: float, *, after: float, window: tuple[float, float]
) -> dict[str, float]:
    """Slip sizes and period of the first path of a (deterministic) run.

    A slip is a rise of ``x`` by more than :data:`SLIP_FRACTION` ``a`` within one output interval
    (a slip lasts microseconds, the creep between slips covers ``v* dt``).

    Parameters
    ----------
    res : SimResult
    a, v_star : float
        Lattice constant [nm] and reference velocity [nm/s].
    after : float
        Only slips after this time [s] (the release) count for the largest slip.
    window : (float, float)
        Window [s] of the steady slip period.

    Returns
    -------
    dict
        ``largest_nm`` (largest slip after ``after``), ``steady_size_nm`` (median slip in
        ``window``), ``steady_period_s`` (median interval between slips there; nan below two
        slips), ``first_time_s`` (time of the first slip).
    """
    t = res.ds["time"].values
    x = res.ds["x"].values[np.flatnonzero(res.ok)[0]]
    dx = np.diff(x) - v_star * np.diff(t)
    k = np.flatnonzero(dx > SLIP_FRACTION * a)
    tk = t[k + 1]
    late = k[(tk > after)]
    inw = k[(tk >= window[0]) & (tk <= window[1])]
    tw = t[inw + 1]
    return {
        "largest_nm": float(dx[late].max()) if late.size else math.nan,
        "steady_size_nm": float(np.median(dx[inw])) if inw.size else math.nan,
        "steady_period_s": float(np.median(np.diff(tw))) if tw.size >= 2 else math.nan,
        "first_time_s": float(tk[0]) if tk.size else math.nan,
    }


def _windows(t_end: float) -> list[tuple[float, float]]:
    cands = [(2.0, 4.0), (4.0, 8.0), (t_end - 4.0, t_end)]
    return [w for i, w in enumerate(cands) if w[1] <= t_end + 1e-9 and w[0] >= 0 and w not in cands[:i]]


def _noise_free_key(d: Design) -> Design:
    """``d`` without noise and name: the prediction does not depend on either."""
    return replace(d, plant=d.plant.noise_free(), name="")


def _agreement(
    fb: Design, pred: PaperLoopPrediction, runs: dict[str, tuple[Design, SimResult]]
) -> tuple[list[dict[str, Any]], list[list[str]]]:
    """Per run and window, the prediction against the measurement: the numbers and the table rows."""
    preds = {_noise_free_key(fb): pred}
    rows, table = [], []
    for label, (design, res) in runs.items():
        if res.n_ok < 1:
            table.append([label, "-", "-", "every path stopped", "-", "-", "-", "-"])
            continue
        p = (
            preds[_noise_free_key(design)]
            if _noise_free_key(design) in preds
            else preds.setdefault(_noise_free_key(design), paper_estimator_bias(design))
        )
        t_end = float(res.ds["time"].values[-1])
        for w in _windows(t_end) if label == "noise-free" else [(0.5 * t_end, t_end)]:
            m = measure_paper_loop(res, design, window=w)
            predicted = p.mean_error(*w)
            se = m.mean_error_se_nm if math.isfinite(m.mean_error_se_nm) else 0.0
            ok = explained(m.mean_error_nm, se, predicted, p.tolerance_nm)
            rows.append(
                {
                    "run": label,
                    "window": w,
                    "predicted_nm": predicted,
                    "measured_nm": m.mean_error_nm,
                    "se_nm": se,
                    "tolerance_nm": p.tolerance_nm,
                    "agrees": ok,
                    "measurement": m.to_dict(),
                    "F_ff_predicted": p.F_ff,
                    "F_slide": p.F_slide,
                }
            )
            table.append(
                [
                    label,
                    f"{w[0]:g}-{w[1]:g}",
                    f"{predicted:.3f}",
                    f"{m.mean_error_nm:.3f}" + (f" +- {se:.2g}" if se > 0 else ""),
                    f"{p.tolerance_nm:.2g}" + (" + 3 se" if se > 0 else ""),
                    "yes" if ok else "**no**",
                    f"{m.feedforward:.3g} (pred. {p.F_ff:.3g})",
                    f"{m.lowest_root_fraction:.3f}",
                ]
            )
    return rows, table


def _mechanism(fb: Design, pred: PaperLoopPrediction) -> list[str]:
    """The lock explained, with the predicted numbers (Markdown lines)."""
    return [
        '<a id="estimator"></a>',
        "## Why the paper's estimator leaves a mean error and slips",
        "",
        "The `paper` controller solves the loop `K xhat - F_f2 sin(2 pi xhat/a) = R` of its estimator and "
        "law at each sample (K = k_c + k_x + k_I Ts/2) and keeps the root nearest the last estimate. "
        f"With 2 pi F_f2/a = {2 * math.pi * fb.plant.F_f2 / fb.plant.a:.3g} N/m > K = {pred.K:.3g} N/m the "
        f"loop has up to {pred.roots_max} roots; as R grows with x* = v* t, the followed root climbs to a "
        "fold, vanishes, and the estimate jumps to the *lowest* root, where it stays "
        f"(lattice phase {pred.landing_phase:.3f}-{pred.fold_phase:.3f}). The lattice feed-forward "
        f"F_f2 sin(2 pi xhat/a) is then a constant F_ff = {pred.F_ff:.3g} nN instead of a cancellation, "
        "so the tip slides against the full lattice and sticks and slips like the open loop. "
        "`nanofb.validate.paper_estimator_bias` predicts from this (no simulation; docs/paper-estimator.md):",
        "",
        f"- the push that slides the plant at v* over the full lattice, F_slide = {pred.F_slide:.3g} nN, "
        f"and the push a pinned tip needs, F_creep = {pred.F_creep:.3g} nN;",
        f"- the steady estimator bias -F_slide (1/k_c - G/k_c) = {pred.bias_nm:.3g} nm, where the filter's "
        f"DC gain alone (G = {pred.dc_gain:.3g} applied to the mean friction) would give "
        f"{pred.bias_dc_only_nm:.3g} nm;",
        f"- the pinned start until t_s = {pred.release_time:.3g} s, then the integrator's transient "
        f"(deficit D = {pred.deficit:.3g} nN, time constant K/k_I = {1 / pred.rate:.3g} s) "
        f"relaxing to the bias;"
        if pred.rate > 0
        else f"- the pinned start until t_s = {pred.release_time:.3g} s, then a constant error;",
        f"- one slip of about one lattice constant every a/v* = {pred.slip_period:.3g} s in steady sliding, "
        f"and slips of up to (F_creep - F_slide)/k_c = {pred.slip_big_nm:.3g} nm when a pinned tip breaks "
        f"loose. The slips peak near {pred.v_peak:.2g} nm/s for about a microsecond, so a sampled velocity "
        "(the 813 nm/s of an earlier report) is no measure of them.",
        "",
    ]


def _noise_free_slips(
    runs: dict[str, tuple[Design, SimResult]], pred: PaperLoopPrediction, out: Path, figures: dict[str, Path]
) -> dict[str, float]:
    """Slips of the ``noise-free`` run (empty without one) and its figure ``paper_estimator.png``."""
    if "noise-free" not in runs or runs["noise-free"][1].n_ok < 1:
        return {}
    d, r = runs["noise-free"]
    t_end = float(r.ds["time"].values[-1])
    slip = slips(r, d.true_plant().a, d.motion.v_star, after=pred.release_time, window=(t_end - 4.0, t_end))
    h = pred.plot(t_end=t_end, results=r)
    figures["paper_estimator"] = _figures.save(h.figure, out / "paper_estimator.png")
    return slip


def estimator_section(
    fb: Design, runs: dict[str, tuple[Design, SimResult]], out: Path, figures: dict[str, Path]
) -> tuple[str, dict[str, Any]]:
    """Prediction of the ``paper`` controller's tracking error and slips against the report's runs.

    Parameters
    ----------
    fb : Design
        The paper's feedback design (its prediction is the section's reference).
    runs : dict
        Label -> (design, ``paper`` run); the label ``noise-free`` (a deterministic run over the
        paper's 20 s) also gives the slips and the figure.
    out : Path
        Folder of ``paper_estimator.png``.
    figures : dict
        Gets ``paper_estimator``.

    Returns
    -------
    (str, dict)
        Markdown and the numbers: ``prediction`` (dict of :class:`PaperLoopPrediction`),
        ``rows`` (per run and window: predicted, measured, se, tolerance, agrees), ``slips``.
    """
    pred: PaperLoopPrediction = paper_estimator_bias(fb)
    rows, table = _agreement(fb, pred, runs)
    misses = [r for r in rows if not r["agrees"]]
    notes = [
        f"`{r['run']}` ({r['window'][0]:g}-{r['window'][1]:g} s): the lock holds (feed-forward "
        f"{r['measurement']['feedforward']:.3g} nN, lowest root in "
        f"{100 * r['measurement']['lowest_root_fraction']:.3g} % of the samples) but the plant does not "
        f"slide on the noise-free orbit: its mean push is {r['measurement']['push_force']:.3g} nN against "
        f"F_slide = {r['F_slide']:.3g} nN"
        for r in misses
    ]
    slip = _noise_free_slips(runs, pred, out, figures)
    lines = _mechanism(fb, pred) + [
        "Prediction against the report's own `paper` runs (mean of x - x* over the window, nm; the tolerance "
        "is the prediction's bound on big-slip episodes, plus 3 standard errors for noisy runs):",
        "",
        md_table(
            [
                "run",
                "window [s]",
                "predicted",
                "measured",
                "tolerance",
                "agrees",
                "feed-forward [nN]",
                "lowest-root fraction",
            ],
            table,
        ),
        "",
    ]
    if notes:
        lines += [
            "Where the prediction misses, the cause is on the plant's side: " + "; ".join(notes) + ".",
            "",
        ]
    if slip:
        lines += [
            f"Slips of the noise-free run: the first at {slip['first_time_s']:.3g} s (predicted release "
            f"{pred.release_time:.3g} s); the largest {slip['largest_nm']:.3g} nm against the bound "
            f"{pred.slip_big_nm:.3g} nm; in the last 4 s a median slip of {slip['steady_size_nm']:.3g} nm "
            f"every {slip['steady_period_s']:.3g} s against a = {fb.plant.a:g} nm every "
            f"{pred.slip_period:.3g} s.",
            "",
            "The noise-free run (grey) against the prediction (red, with its tolerance band) and the value "
            "the filter's DC gain alone would give (blue dotted):",
            "",
            "![paper estimator](paper_estimator.png)",
            "",
        ]
    return "\n".join(lines), {"prediction": pred.to_dict(), "rows": rows, "slips": slip}
