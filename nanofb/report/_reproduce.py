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
from ._conclusions import conclusions as make_conclusions
from ._estimator_section import estimator_section
from ._markdown import write_report
from ._noise_section import NOISE_PLAN, NOISE_PLAN_QUICK, noise_section, regime_point
from ._regimes import (
    REGIMES,
    decide_regimes,
    regime_design,
    regimes_markdown,
    slip_verdict,
    suppression_verdict,
    tracking_verdict,
)
from ._sampled_section import sampled_data_section
from ._sections import ESTIMATORS, analysis_section, weak_noise_section, weak_run_size
from ._works_section import default_design_file, works_section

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
    conclusions: list[tuple[str, str]]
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
    design_file: str | Path | None = None,
) -> Reproduction:
    """Reproduce the paper on its built-in presets and write ``out/report.md`` with PNG figures.

    Parameters
    ----------
    out : str or Path
        Output folder (created). The noise sweep's cells are stored in ``out/noise-sweep`` and reused
        by a rerun with the same settings.
    quick : bool
        Fewer paths, shorter runs and fewer sweep cells (the report says so).
    seed : int
        Seed of every ensemble.
    progress : bool
        Show progress bars.
    settings : RunSettings or None
        Ensemble sizes; overrides ``quick``, ``seed``, ``progress`` and ``force`` (``quick`` still
        selects the sweep's cells).
    force : bool
        Run even when the cost pre-flight finds the runs absurdly long or large.
    design_file : str, Path or None
        Design file of the "What works" section; default ``examples/weak-noise-quiet-design.toml``
        where it exists (:func:`~nanofb.report._works_section.default_design_file`; the section says
        when there is none).

    Returns
    -------
    Reproduction

    Raises
    ------
    CostError
        The planned runs together exceed the pre-flight limits (unless forced).
    OutputPathError
        ``out`` is a file, lies below a file, or cannot be created or written.
    DesignError
        ``design_file`` cannot be read as a design.
    """
    t_start = time.perf_counter()
    out = output_dir(out)
    if settings is None:
        settings = RunSettings.for_mode(quick=quick, seed=seed, progress=progress, force=force)
    if design_file is None:
        design_file = default_design_file()
    runner = Runner(settings)
    fb, unc = PRESETS["paper-feedback"], PRESETS["paper-uncertain"]
    smooth, sticky = PRESETS["paper-open-loop-smooth"], PRESETS["paper-open-loop-stickslip"]
    weak = (PRESETS["weak-noise"], PRESETS["weak-noise-fast"])
    runner.preflight("reproduce", [(smooth, "open-loop"), (sticky, "open-loop"), (unc, "open-loop")]
                     + [(d, est) for d in (fb, unc, *weak) for est in ESTIMATORS])
    checks = {d.name: check_design(d) for d in (fb, unc, PRESETS["weak-noise"], PRESETS["weak-noise-fast"])}
    v_star = fb.motion.v_star

    # --- simulations at the paper's noise ----------------------------------------------
    open_runs = {
        "F_f2 = 0.25 nN": runner.run(smooth, "open-loop"),
        "F_f2 = 15 nN": runner.run(sticky, "open-loop"),
    }
    nominal = {"open-loop": open_runs["F_f2 = 15 nN"]}
    uncertain = {"open-loop": runner.run(unc, "open-loop")}
    for est in ESTIMATORS:
        nominal[est] = runner.run(fb, est)
        uncertain[est] = runner.run(unc, est)
    paper_runs = {"smooth": open_runs["F_f2 = 0.25 nN"], "sticky": open_runs["F_f2 = 15 nN"],
                  **{f"fb_{e}": nominal[e] for e in ESTIMATORS}, "unc_paper": uncertain["paper"]}
    designs = {"smooth": smooth, "sticky": sticky, "feedback": fb, "uncertain": unc}
    regime_rows, regime_numbers = decide_regimes(runner, designs, paper_runs)

    figures = _regime_figures(regime_numbers, out, v_star)
    analysis_md, analysis_extra = analysis_section(fb, unc, out, figures)
    weak_md, weak_extra = weak_noise_section(weak, runner)
    sampled_md, sampled_extra = sampled_data_section(fb, runner)
    extra_points = {  # the regime runs as points of the noise table
        name: {d.plant.D_xi: regime_point(regime_numbers[r]["slip"][key], regime_numbers[r]["n_paths"],
                                          f"{r} run")
               for r, d in (("weak noise", regime_design(src, "weak noise")), ("paper noise", src))}
        for name, key, src in (("smooth", "smooth", smooth), ("sticky", "sticky", sticky),
                               ("paper", "fb_paper", fb))
    }
    noise_md, noise_extra = noise_section(designs, extra_points, NOISE_PLAN_QUICK if quick else NOISE_PLAN,
                                          seed=settings.seed, store=out / "noise-sweep",
                                          paper_D_xi=fb.plant.D_xi)
    est_runs = {r: (regime_design(fb, r), regime_numbers[r]["runs"]["fb_paper"]) for r in REGIMES}
    shown = {d.name for d, _ in est_runs.values()}  # `weak-noise` is the weak regime's feedback design
    est_runs.update({d.name: (d, runner.run(d, "paper", **weak_run_size(d, "paper", runner)))
                     for d in weak if d.name not in shown})
    est_md, est_extra = estimator_section(fb, est_runs, out, figures)
    works_md, works_extra = works_section(None if design_file is None else Path(design_file), runner, out,
                                          figures)

    slip = {
        "open_smooth": _slip(open_runs["F_f2 = 0.25 nN"], smooth),
        "open_sticky": _slip(open_runs["F_f2 = 15 nN"], sticky),
        **{f"fb_{k}": _slip(v, fb) for k, v in nominal.items() if k != "open-loop"},
        **{f"unc_{k}": _slip(v, unc) for k, v in uncertain.items()},
    }
    stats = {k: v.stationary() for k, v in nominal.items() if v.n_ok >= MIN_STATIONARY_PATHS}
    stats_unc = {k: v.stationary() for k, v in uncertain.items() if v.n_ok >= MIN_STATIONARY_PATHS}
    rows = _rows(fb, unc, checks, slip, stats, stats_unc, settings)
    conclusions = make_conclusions(rows=rows, regimes=regime_rows, regime_numbers=regime_numbers,
                                   checks=checks, weak=weak_extra, sampled=sampled_extra, noise=noise_extra,
                                   estimator=est_extra, works=works_extra)
    regime_summary = {r: {k: v for k, v in n.items() if k != "runs"} for r, n in regime_numbers.items()}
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
            "regimes": regime_rows,
            "regime_numbers": regime_summary,
            "noise": noise_extra,
            "estimator": est_extra,
            "works": works_extra,
        },
    )
    write_report(result, settings, {"regimes": regimes_markdown(regime_rows, regime_numbers),
                                    "noise": noise_md, "estimator": est_md, "works": works_md,
                                    "analysis": analysis_md, "weak": weak_md, "sampled": sampled_md})
    return result


def _regime_figures(numbers: dict[str, Any], out: Path, v_star: float) -> dict[str, Path]:
    """The paper's open-loop and feedback figures, one column per noise regime."""
    cols_open = {r: {"F_f2 = 0.25 nN": n["runs"]["smooth"], "F_f2 = 15 nN": n["runs"]["sticky"]}
                 for r, n in numbers.items()}
    cols_fb = {r: {"open-loop": n["runs"]["sticky"], **{e: n["runs"][f"fb_{e}"] for e in ESTIMATORS}}
               for r, n in numbers.items()}
    cols_unc = {r: {"paper": n["runs"]["unc_paper"]} for r, n in numbers.items()}
    period = {"smooth": {"paper noise": PRESETS["paper-feedback"].plant.a / v_star}}  # one lattice period
    return {
        "open_loop": _figures.save(_figures.regime_figure(
            cols_open, v_star, title="Open loop u = v* t: F_f2 = 0.25 nN and 15 nN", **period),
            out / "open_loop.png"),
        "feedback": _figures.save(_figures.regime_figure(
            cols_fb, v_star, rows=("x", "v_avg", "F_p", "err"),
            title="Feedback (three estimator realizations) against the open loop, F_f2 = 15 nN", **period),
            out / "feedback.png"),
        "feedback_uncertain": _figures.save(_figures.regime_figure(
            cols_unc, v_star, rows=("err",), title="Feedback with the paper's uncertainties (`paper` "
                                                   "estimator)",
            **period),
            out / "feedback_uncertain.png"),
    }


def _slip(res: SimResult, design: Design) -> StickSlip | None:
    """Stick-slip criterion, or None when every path of the ensemble was stopped."""
    return stick_slip(res, design) if res.n_ok >= 1 else None


def _index(st: StickSlip | None) -> str:
    if st is None:
        return "all paths stopped"
    if st.present is None:
        return f"index {st.index:.3g}, noise-dominated (noise floor {st.noise_floor:.3g} v*)"
    return f"index {st.index:.3g}"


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

    def add_verdict(key: str, computed: str, verdict: str, why: str) -> None:
        cl = claims[key]
        rows.append(Row(cl, cl.statement, computed, verdict, why))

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
    # the trajectory claims: the verdict functions of the per-regime table, at the paper's noise
    sm, st_ = slip["open_smooth"], slip["open_sticky"]
    per_regime = "; every regime in [the regime table](#regimes)"
    add_verdict("open_loop_smooth", f"stick-slip {_index(sm)}", slip_verdict(sm, expect_present=False),
                f"criterion: max windowed velocity / v* > {STICK_SLIP_THRESHOLD:g} "
                "(nanofb/validate/_metrics.py)"
                + per_regime)
    add_verdict("open_loop_stickslip", f"stick-slip {_index(st_)}", slip_verdict(st_, expect_present=True),
                "same criterion" + per_regime)
    fbp = slip["fb_paper"]
    add_verdict("feedback_suppresses",
                "; ".join(f"{e}: {_index(slip['fb_' + e])}" for e in ESTIMATORS) + "; open loop: "
                                                                                   f"{_index(st_)}",
                suppression_verdict(st_, fbp),
                "the `paper` realization is the paper's causal controller; `analysis`/`ideal` are "
                "idealizations; "
                "stopped paths are flagged in the Runs table" + per_regime)
    ur = stats_unc.get("paper")
    a = unc.true_plant().a
    err = None if ur is None else ur["mean_error_nm"]
    add_verdict(
        "robust_tracking",
        "no surviving paths" if ur is None else
        f"mean error {err:.3g} +- {ur['mean_error_se_nm']:.2g} nm, stick-slip {_index(slip['unc_paper'])}",
        tracking_verdict(err, a, slip["unc_paper"]),
        "reproduced if |E(x) - x*| < a/4 in the stationary window and no stick-slip" + per_regime,
    )
    add(
        "charpoly",
        "s^3 + w_v/m s^2 + w_x/m s + kappa k_I/m (derived)",
        False,
        "the paper's cubic misses the factor 1/m on w_v, w_x and k_I",
    )
    return rows
