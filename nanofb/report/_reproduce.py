"""``nanofb reproduce``: the paper's analysis and simulations, checked end to end."""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .._io import output_dir
from .._params import Design
from .._presets import PRESETS
from ..check import CheckResult, check_design
from ..sim import MIN_STATIONARY_PATHS, SimResult
from ..validate import Runner, RunSettings, StickSlip, stick_slip
from . import _figures
from ._analysis_section import analysis_section
from ._check_section import checks_markdown
from ._claims_section import Row, claim_rows, claims_markdown
from ._conclusions import conclusions as make_conclusions
from ._estimator_section import estimator_section
from ._intro_section import intro_markdown
from ._markdown import write_report
from ._noise_section import NOISE_PLAN, NOISE_PLAN_QUICK, noise_section, regime_point
from ._regimes import (
    PRESET_FRICTION_REGIMES,
    decide_regimes,
    regime_design,
    regimes_markdown,
)
from ._runs_section import runs_markdown
from ._sampled_section import sampled_data_section
from ._sections import ESTIMATORS
from ._statistics_section import statistics_markdown
from ._weak_section import weak_noise_section, weak_run_size
from ._works_section import default_design_file, works_section

__all__ = ["Reproduction", "reproduce", "ESTIMATORS"]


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
    d = _PaperDesigns.from_presets()
    runner.preflight("reproduce", [(x, "open-loop") for x in (d.smooth, d.sticky, d.uncertain)]
                     + [(x, est) for x in (d.feedback, d.uncertain, *d.weak) for est in ESTIMATORS])
    checks = {x.name: check_design(x) for x in (d.feedback, d.uncertain, *d.weak)}
    runs = _paper_noise_runs(runner, d)
    regime_rows, regime_numbers = decide_regimes(runner, d.by_kind(), runs.by_key())
    figures = _regime_figures(regime_numbers, out, d.feedback.motion.v_star)
    sections = _run_sections(d, runner, regime_numbers, out, figures, quick=quick,
                             design_file=None if design_file is None else Path(design_file))
    slip = runs.slip(d)
    stats, stats_unc = runs.stationary()
    rows = claim_rows(d.feedback, d.uncertain, checks, slip, stats, stats_unc)
    numbers = {key: extra for key, (_, extra) in sections.items()}
    conclusions = make_conclusions(rows=rows, regimes=regime_rows, regime_numbers=regime_numbers,
                                   checks=checks, weak=numbers["weak_noise"], sampled=numbers["sampled_data"],
                                   noise=numbers["noise"], estimator=numbers["estimator"],
                                   works=numbers["works"])
    regime_summary = {r: {k: v for k, v in n.items() if k != "runs"} for r, n in regime_numbers.items()}
    extra = {"stick_slip": slip, "stationary": stats, "stationary_uncertain": stats_unc,
             **{k: numbers[k] for k in ("analysis", "weak_noise", "sampled_data")},
             "regimes": regime_rows, "regime_numbers": regime_summary,
             **{k: numbers[k] for k in ("noise", "estimator", "works")}}
    result = Reproduction(out=out, rows=rows, figures=figures, checks=checks, runs=runner.log,
                          conclusions=conclusions, wall_time_s=time.perf_counter() - t_start, quick=quick,
                          extra=extra)
    write_report(result.report, _report_parts(result, settings, {k: md for k, (md, _) in sections.items()}))
    return result


def _report_parts(result: Reproduction, settings: RunSettings, md: dict[str, str]) -> Iterator[str]:
    """The report's sections in order, each made when the writer asks for it.

    The tables come from ``result``; ``md`` holds the Markdown of the sections that ran their own
    ensembles or analyses, by their ``extra`` key.
    """
    x = result.extra
    yield intro_markdown(quick=result.quick, settings=settings, conclusions=result.conclusions)
    yield claims_markdown(result.rows, friction=PRESETS["paper-feedback"].plant.friction)
    yield regimes_markdown(x["regimes"], x["regime_numbers"])
    yield from (md[k] for k in ("noise", "estimator", "works"))
    yield statistics_markdown(x["stationary"], x["stationary_uncertain"], x["stick_slip"])
    yield checks_markdown(result.checks)
    yield from (md[k] for k in ("analysis", "weak_noise", "sampled_data"))
    yield runs_markdown(result.runs, result.wall_time_s)


@dataclass(frozen=True)
class _PaperDesigns:
    """The presets the reproduction runs."""

    feedback: Design
    uncertain: Design
    smooth: Design
    sticky: Design
    weak: tuple[Design, Design]

    @classmethod
    def from_presets(cls) -> _PaperDesigns:
        return cls(feedback=PRESETS["paper-feedback"], uncertain=PRESETS["paper-uncertain"],
                   smooth=PRESETS["paper-open-loop-smooth"], sticky=PRESETS["paper-open-loop-stickslip"],
                   weak=(PRESETS["weak-noise"], PRESETS["weak-noise-fast"]))

    def by_kind(self) -> dict[str, Design]:
        """The designs by the kinds of :func:`~nanofb.report._regimes.decide_regimes`."""
        return {"smooth": self.smooth, "sticky": self.sticky, "feedback": self.feedback,
                "uncertain": self.uncertain}


@dataclass(frozen=True)
class _PaperNoiseRuns:
    """The ensembles at the paper's noise: both open loops, and every estimator on both plants."""

    smooth: SimResult
    sticky: SimResult
    nominal: dict[str, SimResult]  # "open-loop" (the 15 nN one) and each estimator
    uncertain: dict[str, SimResult]  # "open-loop" and each estimator

    def by_key(self) -> dict[str, SimResult]:
        """The runs by the keys of :func:`~nanofb.report._regimes.decide_regimes`'s ``paper_runs``."""
        return {"smooth": self.smooth, "sticky": self.sticky,
                **{f"fb_{e}": self.nominal[e] for e in ESTIMATORS}, "unc_paper": self.uncertain["paper"]}

    def slip(self, d: _PaperDesigns) -> dict[str, StickSlip | None]:
        """The stick-slip criterion of every run, by the keys of the claims table."""
        return {
            "open_smooth": _slip(self.smooth, d.smooth),
            "open_sticky": _slip(self.sticky, d.sticky),
            **{f"fb_{k}": _slip(v, d.feedback) for k, v in self.nominal.items() if k != "open-loop"},
            **{f"unc_{k}": _slip(v, d.uncertain) for k, v in self.uncertain.items()},
        }

    def stationary(self) -> tuple[dict[str, Any], dict[str, Any]]:
        """Stationary statistics per controller (nominal, uncertain), where enough paths survived."""
        nominal = {k: v.stationary() for k, v in self.nominal.items() if v.n_ok >= MIN_STATIONARY_PATHS}
        uncertain = {k: v.stationary() for k, v in self.uncertain.items() if v.n_ok >= MIN_STATIONARY_PATHS}
        return nominal, uncertain


def _paper_noise_runs(runner: Runner, d: _PaperDesigns) -> _PaperNoiseRuns:
    smooth = runner.run(d.smooth, "open-loop")
    sticky = runner.run(d.sticky, "open-loop")
    nominal = {"open-loop": sticky}
    uncertain = {"open-loop": runner.run(d.uncertain, "open-loop")}
    for est in ESTIMATORS:
        nominal[est] = runner.run(d.feedback, est)
        uncertain[est] = runner.run(d.uncertain, est)
    return _PaperNoiseRuns(smooth=smooth, sticky=sticky, nominal=nominal, uncertain=uncertain)


def _run_sections(
    d: _PaperDesigns,
    runner: Runner,
    regime_numbers: dict[str, Any],
    out: Path,
    figures: dict[str, Path],
    *,
    quick: bool,
    design_file: Path | None,
) -> dict[str, tuple[str, dict[str, Any]]]:
    """Markdown and numbers of the sections that run or analyse on their own, by their ``extra`` key."""
    fb = d.feedback
    sections = {
        "analysis": analysis_section(fb, d.uncertain, out, figures),
        "weak_noise": weak_noise_section(d.weak, runner),
        "sampled_data": sampled_data_section(fb, runner),
    }
    extra_points = {  # the regime runs as points of the noise table
        name: {x.plant.D_xi: regime_point(regime_numbers[r]["slip"][key], regime_numbers[r]["n_paths"],
                                          f"{r} run")
               for r, x in (("weak noise", regime_design(src, "weak noise")), ("paper noise", src))}
        for name, key, src in (("smooth", "smooth", d.smooth), ("sticky", "sticky", d.sticky),
                               ("paper", "fb_paper", fb))
    }
    sections["noise"] = noise_section(d.by_kind(), extra_points, NOISE_PLAN_QUICK if quick else NOISE_PLAN,
                                      seed=runner.settings.seed, store=out / "noise-sweep",
                                      paper_D_xi=fb.plant.D_xi)
    est_runs = {r: (regime_design(fb, r), regime_numbers[r]["runs"]["fb_paper"])
                for r in PRESET_FRICTION_REGIMES}  # the estimator's prediction is checked on the presets' law
    shown = {x.name for x, _ in est_runs.values()}  # `weak-noise` is the weak regime's feedback design
    est_runs.update({x.name: (x, runner.run(x, "paper", **weak_run_size(x, "paper", runner)))
                     for x in d.weak if x.name not in shown})
    sections["estimator"] = estimator_section(fb, est_runs, out, figures)
    sections["works"] = works_section(design_file, runner, out, figures)
    return sections


def _regime_figures(numbers: dict[str, Any], out: Path, v_star: float) -> dict[str, Path]:
    """The paper's open-loop and feedback figures, one column per noise regime."""
    cols_open = {r: {"F_f2 = 0.25 nN": n["runs"]["smooth"], "F_f2 = 15 nN": n["runs"]["sticky"]}
                 for r, n in numbers.items()}
    cols_fb = {r: {"open-loop": n["runs"]["sticky"], **{e: n["runs"][f"fb_{e}"] for e in ESTIMATORS}}
               for r, n in numbers.items()}
    cols_unc = {r: {"paper": n["runs"]["unc_paper"]} for r, n in numbers.items()}
    # one lattice period, where the hot tip's jitter hides the curves (not under linear friction: it
    # would also erase a sawtooth of one lattice period)
    period = {"smooth": {"paper noise": PRESETS["paper-feedback"].plant.a / v_star}}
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
