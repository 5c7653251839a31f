"""Report section: what the sampled controller does that the continuous-time analysis does not."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from .._params import Design
from ..analysis import settled_loop_map
from ..check import check_design
from ..sim import SimResult
from ..validate import Runner
from ._markdown import md_table

__all__ = ["sampled_data_section", "log_growth_per_sample", "HOT_TIP_GAINS"]

#: Proportional gains (in units of k_c) at which the hot-tip loop is demonstrated.
HOT_TIP_GAINS = (5.0, 2.0, 0.5)
#: Paths of each hot-tip run (60 samples).
HOT_TIP_PATHS = 16


def log_growth_per_sample(
    res: SimResult, radius: float, *, lo: float = 100.0, hi: float = 1000.0
) -> tuple[float | None, float | None, int]:
    """Mean and standard error over paths of ``log|e_{k+1}/e_k|``, for ``lo < |e_k| < hi/radius`` [nm].

    The window is chosen from the predicted growth ``radius`` (never from the outcome), so that
    ``|e_{k+1}|`` stays below ``hi``, under the ~1800 nm beyond which Coulomb friction no longer
    stops the ringing within a sample, and ``|e_k|`` stays above the ~40 nm settling noise.
    Needs a run saved at every controller sample. Returns ``(mean, se, n_paths_used)``, with
    ``None`` where fewer than two paths have such samples.
    """
    e = np.abs((res.ds["x"] - res.ds["x_star"]).values)
    top = hi / max(radius, 1.0)
    per_path = []
    for row in e:
        k = np.flatnonzero((row[:-1] > lo) & (row[:-1] < top) & np.isfinite(row[1:]))
        if k.size:
            per_path.append(float(np.mean(np.log(row[k + 1] / row[k]))))
    if len(per_path) < 2:
        return None, None, len(per_path)
    arr = np.array(per_path)
    return float(arr.mean()), float(arr.std(ddof=1) / math.sqrt(arr.size)), arr.size


def sampled_data_section(fb: Design, runner: Runner) -> tuple[str, dict]:
    """Hot-tip loop of position-passing estimators, and the held lattice feed-forward.

    Short runs (0.06 s, saved at every sample) of the ``ideal`` estimator at the paper's noise for
    the gains :data:`HOT_TIP_GAINS`, against :func:`nanofb.analysis.settled_loop_map`.

    Returns
    -------
    (str, dict)
        Markdown text and the numbers it shows.
    """
    Ts = fb.controller.sample_period
    rows, numbers = [], {}
    for g in HOT_TIP_GAINS:
        d = replace(fb.with_gains(k_x=g * fb.plant.k_c), name=f"{fb.name}-kx{g:g}kc")
        pred = settled_loop_map(d)
        res = runner.run(d, "ideal", n_paths=HOT_TIP_PATHS, t_end=60 * Ts, save_every=Ts)
        counts = res.status_counts()
        mean, se, used = (log_growth_per_sample(res, pred.spectral_radius) if not pred.stable
                          else (None, None, 0))
        measured = (f"{math.exp(mean):.3g} (log s.e. {se:.2g}, {used} paths)" if mean is not None
                    else "no samples in the window")
        numbers[g] = {"predicted_radius": pred.spectral_radius,
                      "measured_growth": math.exp(mean) if mean is not None else None,
                      "log_se": se, "status": counts}
        rows.append([f"{g:g} k_c", f"{pred.spectral_radius:.3g}", "yes" if pred.stable else "no",
                     measured if not pred.stable else "-",
                     ", ".join(f"{k}: {v}" for k, v in sorted(counts.items()))])
    ff = check_design(fb)["sampled_lattice_feedforward"]
    md = [
        '<a id="sampled"></a>',
        "## Sampled-data effects (the analysis is in continuous time)",
        "",
        f"The controller is sampled at Ts = {Ts:g} s with zero-order hold. Two effects follow that the "
        "paper's continuous-time linear analysis cannot show:",
        "",
        f"1. **Held lattice feed-forward** (`sampled_lattice_feedforward`): over one hold the feed-forward "
        f"drifts from the plant's lattice force by up to 2 pi F_f2 v* Ts/a = {ff.lhs * 1e9:.3g} nN, "
        f"against F_f1 = {fb.plant.F_f1:g} nN (ratio {ff.ratio:.3g}). The tip sticks and slips once per "
        "sample even with weak noise; see the weak-noise section, where `weak-noise-fast` "
        "(Ts = T/2000) removes it.",
        "2. **Hot tip**: with the paper's noise the tip settles onto its spring anchor within ~1e-5 s, "
        "far faster than Ts. Under an estimator that passes the measured position through (`ideal`; "
        "`analysis` after its transient), the loop becomes the map e_{k+1} = -(k_x/k_c) e_k - ... "
        "(`nanofb.analysis.settled_loop_map`). It diverges by k_x/k_c per sample when k_x > k_c. This is "
        "why `ideal` and `analysis` diverge at the paper's gains in the runs above. The `paper` estimator "
        "reads the filtered force instead, which the settled tip holds constant.",
        "",
        f"Short `ideal` runs at the paper's noise ({HOT_TIP_PATHS} paths, 60 samples). The growth of |e| "
        "per sample is measured where 100 nm < |e_k| < 1000 nm / (predicted growth): above the ~40 nm "
        "settling noise, and below the ~1800 nm at which Coulomb friction no longer stops the ringing "
        "within a sample:",
        "",
        md_table(["k_x", "settled-map spectral radius", "stable", "measured growth / sample",
                  "path status"], rows),
        "",
    ]
    return "\n".join(md), {"hot_tip": numbers, "sampled_lattice_feedforward_ratio": ff.ratio}
