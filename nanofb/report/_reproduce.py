"""``nanofb reproduce``: the paper's analysis and simulations, checked end to end."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .._io import output_dir
from .._params import Design
from .._presets import PRESETS
from ..check import CheckResult, Condition, check_design
from ..sim import MIN_STATIONARY_PATHS, SimResult
from ..validate import STICK_SLIP_THRESHOLD, Runner, RunSettings, StickSlip, linear_prediction, stick_slip
from . import _figures
from ._claims import PAPER_CLAIMS, Claim
from ._markdown import write_report
from ._sampled_section import HOT_TIP_GAINS, sampled_data_section
from ._sections import ESTIMATORS, analysis_section, weak_noise_section

__all__ = ["Row", "Reproduction", "reproduce", "ESTIMATORS", "printed_match"]


@dataclass(frozen=True)
class Row:
    """One line of the claims table: the paper's value, nanofb's, and the verdict."""

    claim: Claim
    quoted: str
    computed: str
    verdict: str  # "reproduced", "differs" or "not checkable"
    why: str


@dataclass
class Reproduction:
    """Result of :func:`reproduce`: the rows, the figures and where they went."""

    out: Path
    rows: list[Row]
    figures: dict[str, Path]
    checks: dict[str, CheckResult]
    runs: list[dict[str, Any]]
    conclusions: list[str]
    wall_time_s: float
    quick: bool
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def report(self) -> Path:
        """Path of ``report.md``."""
        return self.out / "report.md"

    def row(self, key: str) -> Row:
        """The row of claim ``key``."""
        for r in self.rows:
            if r.claim.key == key:
                return r
        raise KeyError(key)


def printed_match(computed: float, quoted: float) -> bool:
    """True when ``computed`` rounds to ``quoted`` at the precision the paper printed.

    The paper prints one or two significant digits (``0.05``, ``0.38``); a value
    is reproduced when it lies within half a unit of the last printed digit.
    """
    text = f"{quoted:g}"
    decimals = len(text.split(".")[1]) if "." in text else 0
    return abs(computed - quoted) <= 0.5 * 10 ** (-decimals) + 1e-12


def _g(x: float, unit: str = "") -> str:
    return f"{x:.3g} {unit}".strip() if math.isfinite(x) else str(x)


def _cond_rows(res: CheckResult) -> dict[str, Condition]:
    return {c.name: c for c in res.conditions}


def reproduce(
    *,
    out: str | Path = "nanofb-report",
    quick: bool = False,
    seed: int = 0,
    progress: bool = True,
    settings: RunSettings | None = None,
    force: bool = False,
) -> Reproduction:
    """Reproduce the paper on its built-in presets and write ``out/report.md`` with PNG figures.

    Parameters
    ----------
    out : str or Path
        Output folder (created).
    quick : bool
        Fewer paths and shorter runs (the report says so).
    seed : int
        Seed of every ensemble.
    progress : bool
        Show progress bars.
    settings : RunSettings or None
        Ensemble sizes; overrides ``quick``, ``seed``, ``progress`` and ``force``.
    force : bool
        Run even when the cost pre-flight finds the runs absurdly long or large.

    Returns
    -------
    Reproduction

    Raises
    ------
    CostError
        The planned runs together exceed the pre-flight limits (unless forced).
    OutputPathError
        ``out`` is a file, lies below a file, or cannot be created or written.
    """
    t_start = time.perf_counter()
    out = output_dir(out)
    if settings is None:
        settings = RunSettings.for_mode(quick=quick, seed=seed, progress=progress, force=force)
    runner = Runner(settings)
    fb, unc = PRESETS["paper-feedback"], PRESETS["paper-uncertain"]
    smooth, sticky = PRESETS["paper-open-loop-smooth"], PRESETS["paper-open-loop-stickslip"]
    weak = (PRESETS["weak-noise"], PRESETS["weak-noise-fast"])
    runner.preflight("reproduce", [(smooth, "open-loop"), (sticky, "open-loop"), (unc, "open-loop")]
                     + [(d, est) for d in (fb, unc, *weak) for est in ESTIMATORS])
    checks = {d.name: check_design(d) for d in (fb, unc, PRESETS["weak-noise"], PRESETS["weak-noise-fast"])}
    v_star = fb.motion.v_star

    # --- simulations -------------------------------------------------------------------
    open_runs = {
        "F_f2 = 0.25 nN": runner.run(smooth, "open-loop"),
        "F_f2 = 15 nN": runner.run(sticky, "open-loop"),
    }
    nominal = {"open-loop": open_runs["F_f2 = 15 nN"]}
    uncertain = {"open-loop": runner.run(unc, "open-loop")}
    for est in ESTIMATORS:
        nominal[est] = runner.run(fb, est)
        uncertain[est] = runner.run(unc, est)

    figures = {
        "open_loop": _figures.save(_figures.open_loop_figure(open_runs, v_star), out / "open_loop.png"),
        "feedback": _figures.save(_figures.feedback_figure(nominal, uncertain, v_star), out / "feedback.png"),
    }
    analysis_md, analysis_extra = analysis_section(fb, unc, out, figures)
    weak_md, weak_extra = weak_noise_section(weak, runner)
    sampled_md, sampled_extra = sampled_data_section(fb, runner)

    slip = {
        "open_smooth": _slip(open_runs["F_f2 = 0.25 nN"], smooth),
        "open_sticky": _slip(open_runs["F_f2 = 15 nN"], sticky),
        **{f"fb_{k}": _slip(v, fb) for k, v in nominal.items() if k != "open-loop"},
        **{f"unc_{k}": _slip(v, unc) for k, v in uncertain.items()},
    }
    stats = {k: v.stationary() for k, v in nominal.items() if v.n_ok >= MIN_STATIONARY_PATHS}
    stats_unc = {k: v.stationary() for k, v in uncertain.items() if v.n_ok >= MIN_STATIONARY_PATHS}
    rows = _rows(fb, unc, checks, slip, stats, stats_unc, settings)
    conclusions = _conclusions(rows, checks, slip, weak_extra) + _sampled_conclusions(sampled_extra)
    result = Reproduction(
        out=out,
        rows=rows,
        figures=figures,
        checks=checks,
        runs=runner.log,
        conclusions=conclusions,
        wall_time_s=time.perf_counter() - t_start,
        quick=quick,
        extra={
            "stick_slip": slip,
            "stationary": stats,
            "stationary_uncertain": stats_unc,
            "analysis": analysis_extra,
            "weak_noise": weak_extra,
            "sampled_data": sampled_extra,
        },
    )
    write_report(result, settings, analysis_md, weak_md + "\n\n" + sampled_md)
    return result


def _slip(res: SimResult, design: Design) -> StickSlip | None:
    """Stick-slip criterion, or None when every path of the ensemble was stopped."""
    return stick_slip(res, design) if res.n_ok >= 1 else None


def _index(st: StickSlip | None) -> str:
    if st is None:
        return "all paths stopped"
    if st.present is None:
        return f"index {st.index:.3g}, noise-dominated (noise floor {st.noise_floor:.3g} v*)"
    return f"index {st.index:.3g}"


def _absent(st: StickSlip | None) -> bool | None:
    return None if st is None or st.present is None else not st.present


def _rows(fb, unc, checks, slip, stats, stats_unc, settings) -> list[Row]:
    lin = linear_prediction(fb)
    c_fb, c_unc = _cond_rows(checks[fb.name]), _cond_rows(checks[unc.name])
    claims = {c.key: c for c in PAPER_CLAIMS}
    quoted = {k: c.quoted for k, c in claims.items()}
    rows: list[Row] = []

    def add(key: str, computed: str, ok: bool | None, why: str) -> None:
        cl = claims[key]
        quoted = _g(cl.quoted, cl.unit) if cl.quoted is not None else cl.statement
        verdict = "not checkable" if ok is None else ("reproduced" if ok else "differs")
        rows.append(Row(cl, quoted, computed, verdict, why))

    sx, sv = lin["sigma_x_paper_nm"], lin["sigma_v_paper_nm_per_s"]
    add(
        "sigma_x_formula",
        _g(sx, "nm"),
        printed_match(sx, quoted["sigma_x_formula"]),
        "V_x = D_xi v*/(2 F_f1 (k_c+k_x)) from the Lyapunov equation of the derived system",
    )
    add(
        "sigma_v_formula",
        _g(sv, "nm/s"),
        printed_match(sv, quoted["sigma_v_formula"]),
        f"V_v = D_xi v*/(2 F_f1 m) gives {sv:.4g} nm/s, {sv / quoted['sigma_v_formula']:.3g} x the quoted "
        "value; "
        "the quoted number does not follow from the paper's formula and parameters",
    )
    paper_run = stats.get("paper")
    if paper_run is None:
        add("sigma_x_sim", "no surviving paths", None, "the `paper` estimator ensemble diverged")
        add("sigma_v_sim", "no surviving paths", None, "the `paper` estimator ensemble diverged")
    else:
        s, se = paper_run["sigma_x_nm"], paper_run["sigma_x_se_nm"]
        add(
            "sigma_x_sim",
            f"{s:.3g} +- {se:.2g} nm ({paper_run['n_paths']} paths, `paper` estimator)",
            abs(s - quoted["sigma_x_sim"]) <= max(3 * se, 0.005),
            f"stationary window {paper_run['window_s'][0]:g}-{paper_run['window_s'][1]:g} s; "
            "tolerance max(3 SE, half the printed digit)",
        )
        add(
            "sigma_v_sim",
            f"{paper_run['sigma_v_nm_per_s']:.3g} nm/s (instantaneous v)",
            abs(paper_run["sigma_v_nm_per_s"] - quoted["sigma_v_sim"]) <= 0.005,
            "the velocity relaxes in m v*/F_f1 = 1.5e-10 s, so its stationary spread is set by "
            "D_xi/(2 F_f1 m); a value of 0.26 nm/s would need D_xi 3e9 times smaller",
        )
    k = c_fb["kI_nominal"]
    add(
        "kI_nominal", f"k_I = 1 N/(m*s) < {k.rhs:.3g} N/(m*s)", k.passed, "Routh-Hurwitz of the derived cubic"
    )
    wp, wv = c_fb["weak_noise_position"], c_fb["weak_noise_velocity"]
    add(
        "weak_noise",
        f"position ratio {wp.ratio:.3g} ({'pass' if wp.passed else 'FAIL'}), "
        f"velocity ratio {wv.ratio:.3g} ({'pass' if wv.passed else 'FAIL'})",
        wp.passed and wv.passed,
        "D_xi << 2 F_f1 m v* = 3e-10 nN**2*s is violated by the paper's D_xi = 0.01 nN**2*s",
    )
    f = c_fb["filtering"]
    add("filtering", f"gamma_ft T = {f.ratio:.3g}", f.passed, "margin 10 for '<<'")
    dx = c_unc["uncertainty_delta_x"]
    add(
        "delta_x",
        f"Delta_x = {dx.lhs:.3g} N/m vs k_c + k_x = {dx.rhs:.3g} N/m",
        dx.passed,
        "the lattice-constant term 2 pi F_f2 |Da|/a^2 = 15.1 N/m alone exceeds k_c + k_x",
    )
    kr = c_unc["kI_robust"]
    add(
        "kI_robust",
        f"bound = {kr.rhs:.3g} N/(m*s)",
        kr.passed,
        "the bound is negative because Delta_x > k_c + k_x",
    )
    sm, st_ = slip["open_smooth"], slip["open_sticky"]
    add("open_loop_smooth", f"stick-slip {_index(sm)}", _absent(sm),
        f"criterion: max windowed velocity / v* > {STICK_SLIP_THRESHOLD:g} (nanofb/validate/_metrics.py)")
    add("open_loop_stickslip", f"stick-slip {_index(st_)}", None if _absent(st_) is None else st_.present,
        "same criterion")
    fbp = slip["fb_paper"]
    add("feedback_suppresses",
        "; ".join(f"{e}: {_index(slip['fb_' + e])}" for e in ESTIMATORS) + f"; open loop: {_index(st_)}",
        None if _absent(fbp) is None or _absent(st_) is None else (not fbp.present) and st_.present,
        "the `paper` realization is the paper's causal controller; `analysis`/`ideal` are idealizations; "
        "stopped paths are flagged in the Runs table")
    ur = stats_unc.get("paper")
    if ur is None:
        add("robust_tracking", "no surviving paths", False, "the uncertain ensemble diverged")
    else:
        err, a = ur["mean_error_nm"], unc.true_plant().a
        add(
            "robust_tracking",
            f"mean error {err:.3g} +- {ur['mean_error_se_nm']:.2g} nm, "
            f"stick-slip {_index(slip['unc_paper'])}",
            abs(err) < a / 4 and bool(_absent(slip["unc_paper"])),
            "reproduced if |E(x) - x*| < a/4 in the stationary window and no stick-slip",
        )
    add(
        "charpoly",
        "s^3 + w_v/m s^2 + w_x/m s + kappa k_I/m (derived)",
        False,
        "the paper's cubic misses the factor 1/m on w_v, w_x and k_I",
    )
    return rows


def _sampled_conclusions(extra: dict) -> list[str]:
    hot = extra["hot_tip"]
    paper_g = HOT_TIP_GAINS[0]  # the paper's k_x / k_c
    v = hot[paper_g]
    parts = [f"k_x = {g:g} k_c: predicted {h['predicted_radius']:.3g}, measured {h['measured_growth']:.3g}"
             for g, h in hot.items() if h["measured_growth"] is not None]
    diverged = v["status"].get("diverged", 0)
    verb = "diverge" if diverged else "do not diverge here, although"
    return [
        f"Sampled data: position-passing estimators (`ideal`, `analysis`) {verb} at the paper's noise: "
        "the hot tip settles within a sample, and the loop map grows by k_x/k_c = "
        f"{v['predicted_radius']:.3g} per sample ({'; '.join(parts) or 'growth not measurable'}). The held "
        f"lattice feed-forward drifts by {extra['sampled_lattice_feedforward_ratio']:.3g} F_f1 per sample "
        "(`sampled_lattice_feedforward`)."
    ]


def _conclusions(rows, checks, slip, weak) -> list[str]:
    v = {r.claim.key: r.verdict for r in rows}
    out = []
    both = v["open_loop_stickslip"] == v["open_loop_smooth"] == "reproduced"
    out.append(
        "Open loop: stick-slip for F_f2 = 15 nN and smooth sliding for 0.25 nN are "
        f"{'confirmed' if both else 'NOT both confirmed'} by the simulator."
    )
    fbp = slip["fb_paper"]
    absent = _absent(fbp)
    state = "undecided" if absent is None else ("suppressed" if absent else "NOT suppressed")
    out.append(f"Feedback with the paper's causal estimator: stick-slip {state} "
               f"({_index(fbp)} vs {_index(slip['open_sticky'])} open loop).")
    out.append(
        "The paper's own example violates its weak-noise velocity condition and, with its stated "
        "uncertainties, its bound Delta_x < k_c + k_x; its robustness claim is not covered by its theory."
    )
    out.append(
        "The quoted sigma_v (0.38 and 0.26 nm/s) does not follow from the model; sigma_x = 0.05 nm does."
    )
    if weak:
        out.append(weak.get("conclusion", ""))
    return [c for c in out if c]
