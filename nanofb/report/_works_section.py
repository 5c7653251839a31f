"""Report section "What works": a validated design file beside the paper's design.

The design is read from a file (``nanofb reproduce --design FILE``; by default the committed
``examples/weak-noise-quiet-design.toml`` written by ``nanofb design preset:weak-noise-quiet
--validate``). The section shows its gains, sample period and estimator, its ``check`` and
``validate`` tables, and its trajectories beside the paper's design (same plant, the paper's gains
and estimator) on its own plant and at the paper's thermal noise, under its own friction law and
under friction linear about v*. Under linear friction the paper's ``D_xi`` is a tip at the
fluctuation-dissipation temperature :func:`~nanofb.report._regimes.fd_temperature` (about 1000 K),
and the design is also judged there by :func:`~nanofb.validate.validate_design` against its spec.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

from .._design_file import load_design
from .._params import Design
from .._presets import PRESETS
from ..check import check_design
from ..design import LimitReport, spec_limits
from ..sim import design_controller
from ..validate import Runner, ValidationResult, stick_slip, validate_design
from . import _figures
from ._markdown import check_md, md_table
from ._regimes import LINEAR_FRICTION, fd_temperature, regime_design, regime_run_size

__all__ = ["works_section", "DEFAULT_DESIGN_FILE", "default_design_file", "design_estimator"]

#: The validated design the report shows when ``--design`` is not given (repository-relative).
DEFAULT_DESIGN_FILE = Path("examples") / "weak-noise-quiet-design.toml"
#: The repository of a source checkout (the package's parent folder).
_REPO = Path(__file__).resolve().parents[2]


def default_design_file() -> Path | None:
    """:data:`DEFAULT_DESIGN_FILE` in the working folder or beside the package's checkout; None if absent."""
    for path in (DEFAULT_DESIGN_FILE, _REPO / DEFAULT_DESIGN_FILE):
        if path.is_file():
            return path
    return None
#: Longest run of the section at the paper's noise [s] (the tip is hot there: ~1e6 steps per second).
PAPER_NOISE_T_END = 2.0
#: Size of the design's own trajectory runs: a validated design samples fast (``Ts`` ~ 1e-5 s), and its
#: estimator may run on the simulator's Python path, so its runs are short and few.
DESIGN_RUN = {"n_paths": 4, "t_end": 1.0}
#: Paths of the validation at the paper's noise under linear friction (validate's own duration, which
#: the spec's scan length sets: 3.3 s for the default design). Its margins are wide: at 8 paths (seed 0)
#: sigma_x = 0.012 nm with a standard error of 2e-4 nm against the spec's 0.0625 nm, and a stick-slip
#: index of 1.2 with a noise floor of 0.1 v* against 2; 20 paths would cost 2.5 times more for nothing.
LINEAR_VALIDATE_PATHS = 8


def design_estimator(design: Design) -> str:
    """The estimator (controller key of :mod:`nanofb.sim`) a design chooses; ``paper`` by default."""
    return str(getattr(design.controller, "estimator", "paper"))


def _paper_controller_on(design: Design) -> Design:
    """The paper's gains, filter and estimator on ``design``'s plant, motion and start."""
    return replace(
        design, controller=PRESETS["paper-feedback"].controller, name=f"paper design on {design.name}"
    )


def _at_paper_noise(design: Design, friction: str | None = None) -> Design:
    """``design`` with the paper's ``D_xi`` (its own ``D_eta``), under ``friction`` (default its own law)."""
    D = PRESETS["paper-feedback"].plant.D_xi
    law = design.plant.friction if friction is None else friction
    tag = "" if law == design.plant.friction else f",{law}-friction"
    return replace(design, plant=replace(design.plant, D_xi=D, friction=law, temperature=None),
                   name=f"{design.name}@paper-Dxi{tag}")


def limits_md(design: Design) -> tuple[list[str], LimitReport]:
    """Why no design meets the spec on ``design``'s plant (:func:`nanofb.design.spec_limits`), as Markdown."""
    rep = spec_limits(design)
    verdict = ("the analysis predicts that a design in the search box meets the spec" if rep.feasible else
               "the analysis predicts that **no** causal design in the search box meets the spec")
    lines = [f"On the plant of `{design.name}` (`{design.plant.friction}` friction, D_xi = "
             f"{design.plant.D_xi:g} nN^2 s, D_eta = "
             f"{design.plant.D_eta:g} nN^2 s; `nanofb.design.spec_limits`, analysis only) {verdict}:", ""]
    lines += [f"- {line}" for line in rep.lines()] + [""]
    return lines, rep


def _trajectory_rows(
    design: Design, paper: Design, columns: dict[str, dict[str, Any]]
) -> tuple[list[list[str]], dict[str, Any]]:
    """Stationary error, spread and stick-slip of each run of ``columns``: table rows and numbers."""
    rows, numbers_runs = [], {}
    for col, runs in columns.items():
        for label, res in runs.items():
            own = col.startswith("its")
            d = design if label == "this design" else paper if own else PRESETS["paper-feedback"]
            if res.n_ok < 3:
                rows.append(
                    [col, label, ("every path stopped: " if res.n_ok == 0 else f"{res.n_ok} paths: ")
                     + ", ".join(f"{k} {v}" for k, v in sorted(res.status_counts().items())), "", ""]
                )
                numbers_runs[f"{col} / {label}"] = {"status": res.status_counts()}
                continue
            st = res.stationary()
            sl = stick_slip(res, d)
            numbers_runs[f"{col} / {label}"] = {
                "mean_error_nm": st["mean_error_nm"],
                "sigma_x_nm": st["sigma_x_nm"],
                "stick_slip_index": sl.index,
                "present": sl.present,
                "status": res.status_counts(),
            }
            verdict = {True: "stick-slip", False: "no stick-slip", None: "undecidable"}[sl.present]
            rows.append(
                [
                    col,
                    label,
                    f"{st['mean_error_nm']:.3g} +- {st['mean_error_se_nm']:.2g}",
                    f"{st['sigma_x_nm']:.3g}",
                    f"{sl.index:.3g} (floor {sl.noise_floor:.2g}): {verdict}",
                ]
            )
    return rows, numbers_runs


def _run_columns(
    design: Design, paper: Design, ctrl: Any, runner: Runner
) -> tuple[dict[str, dict[str, Any]], dict[str, Any], dict[str, Any]]:
    """The design's and the paper's runs, on the design's plant and at the paper's noise, with their sizes."""
    s = runner.settings
    t_hot = min(s.t_end, PAPER_NOISE_T_END)
    size = {"n_paths": min(DESIGN_RUN["n_paths"], s.n_paths), "t_end": min(DESIGN_RUN["t_end"], s.t_end)}
    hot = {"n_paths": size["n_paths"], "t_end": min(size["t_end"], t_hot)}
    fb = PRESETS["paper-feedback"]
    columns: dict[str, dict[str, Any]] = {
        f"its plant (D_xi = {design.plant.D_xi:.3g})": {
            "this design": runner.run(design, ctrl, **size),
            "paper's design": runner.run(paper, "paper"),
        },
        f"paper's noise (D_xi = {fb.plant.D_xi:g}), `{design.plant.friction}` friction": {
            "this design": runner.run(_at_paper_noise(design), ctrl, **hot),
            "paper's design": runner.run(fb, "paper"),  # the report's own run
        },
        f"paper's noise (D_xi = {fb.plant.D_xi:g}), `linear` friction": {
            "this design": runner.run(_at_paper_noise(design, "linear"), ctrl, **hot),
            "paper's design": runner.run(regime_design(fb, LINEAR_FRICTION), "paper",  # the regime's run
                                         **regime_run_size(LINEAR_FRICTION, s, "feedback")),
        },
    }
    return columns, size, hot


def _validate_rows(val: ValidationResult) -> list[list[str]]:
    """The conditions of a :func:`~nanofb.validate.validate_design` result as table rows."""
    return [
        [
            f"`{x.name}`",
            f"{x.lhs:.3g}",
            f"{x.rhs:.3g}",
            x.unit,
            "pass" if x.passed else "**FAIL**",
            x.description,
        ]
        for x in val.check.conditions
    ]


def works_section(
    path: Path | None, runner: Runner, out: Path, figures: dict[str, Path]
) -> tuple[str, dict[str, Any]]:
    """The "What works" section for the design file ``path`` (None: says that none was found).

    Parameters
    ----------
    path : Path or None
        Design file.
    runner : Runner
        Runs the trajectories: the design's at most :data:`DESIGN_RUN` (and
        :data:`PAPER_NOISE_T_END`), the paper's design at the settings' size (under linear friction:
        the regime table's run). The validation at the paper's noise under linear friction uses at
        most :data:`LINEAR_VALIDATE_PATHS` paths.
    out : Path
        Folder of ``works.png``.
    figures : dict
        Gets ``works``.

    Returns
    -------
    (str, dict)
        Markdown and the numbers (``design``, ``estimator``, ``check``, ``validate``, ``runs``,
        ``limits``, ``limits_friction`` and ``paper_noise_linear``: the validation at the paper's
        ``D_xi`` under linear friction, with the tip's temperature).
    """
    limits, rep = limits_md(PRESETS["paper-feedback"])
    law = PRESETS["paper-feedback"].plant.friction  # the friction law the limits belong to
    head = ['<a id="works"></a>', "## What works", "", "### Why no design works at the paper's noise", "",
            *limits]
    if path is None:
        head.append(
            f"No design file: `{DEFAULT_DESIGN_FILE}` is not in this checkout; "
            "`nanofb reproduce --design FILE` shows a design here."
        )
        return "\n".join(head) + "\n", {"design": None, "limits": rep.to_dict(), "limits_friction": law}
    head += ["### A validated design", ""]
    design = load_design(path)
    est = design_estimator(design)
    c = design.controller
    s = runner.settings
    chk = check_design(design)
    val = validate_design(
        design,
        controller=None,
        n_paths=s.n_paths,
        seed=s.seed,
        corners=False,
        progress=runner.progress,
        force=s.force,
    )
    lin = _at_paper_noise(design, "linear")
    n_lin = min(LINEAR_VALIDATE_PATHS, s.n_paths)
    val_lin = validate_design(lin, controller=None, n_paths=n_lin, seed=s.seed, corners=False,
                              progress=runner.progress, force=s.force)
    ctrl = design_controller(**c.choice())  # the design's estimator with its options
    paper = _paper_controller_on(design)
    columns, size, hot = _run_columns(design, paper, ctrl, runner)
    rows, numbers_runs = _trajectory_rows(design, paper, columns)
    fig = _figures.regime_figure(
        columns,
        design.motion.v_star,
        rows=("x", "v_avg", "F_p", "err"),
        title=f"{design.name} ({est} estimator) beside the paper's design",
        smooth={list(columns)[1]: design.plant.a / design.motion.v_star},  # the hot tip's column
    )
    figures["works"] = _figures.save(fig, out / "works.png")
    md = head + [
        f"Design `{design.name}` from `{path}`: k_x = {c.k_x:g} N/m, k_I = {c.k_I:g} N/(m s), "
        f"T = {c.T:g} s, gamma_ft = {c.gamma_ft:g} 1/s, Ts = {c.sample_period:g} s, estimator `{est}`; "
        f"plant D_xi = {design.plant.D_xi:.3g} nN^2 s, D_eta = {design.plant.D_eta:.3g} nN^2 s.",
        "",
        "`nanofb check`:",
        "",
        check_md(chk),
        "",
        f"`nanofb validate` against the design's spec ({s.n_paths} paths, seed {s.seed}, its default "
        "duration, no corners): "
        f"{'**all pass**' if val.all_passed else '**not all pass**'}.",
        "",
        md_table(["condition", "lhs", "rhs", "unit", "result", "what"], _validate_rows(val)),
        "",
        *_linear_md(lin, val_lin, design.plant.friction, n_lin, s.seed),
        f"Trajectories of the design ({size['n_paths']} paths x {size['t_end']:g} s on its plant, "
        f"{hot['t_end']:g} s with the paper's D_xi and its own D_eta, under its `{design.plant.friction}` "
        "friction and under `linear` friction) beside the paper's design: the paper's gains and `paper` "
        "estimator on the same plant, and the report's `paper-feedback` runs at the paper's noise "
        f"(`{PRESETS['paper-feedback'].plant.friction}` friction: {s.n_paths} paths x {s.t_end:g} s; "
        f"`linear`: the regime table's run, {_linear_run_size(s)}):",
        "",
        "![what works](works.png)",
        "",
        md_table(["plant", "controller", "mean error [nm]", "sigma_x [nm]", "stick-slip"], rows),
        "",
    ]
    numbers = {
        "limits": rep.to_dict(),
        "limits_friction": law,
        "design": design.name,
        "file": str(path),
        "estimator": est,
        "check": chk.to_dict(),
        "validate_all_passed": val.all_passed,
        "validate": [
            {"name": x.name, "passed": x.passed, "lhs": x.lhs, "rhs": x.rhs} for x in val.check.conditions
        ],
        "runs": numbers_runs,
        "paper_noise_linear": {
            "design": lin.name,
            "friction": lin.plant.friction,
            "temperature_K": fd_temperature(lin.plant, lin.motion.v_star),
            "n_paths": n_lin,
            "t_end_s": val_lin.t_end,
            "validate_all_passed": val_lin.all_passed,
            "validate_wall_time_s": sum(r["wall_time_s"] for r in val_lin.runs),
            "validate": [{"name": x.name, "passed": x.passed, "lhs": x.lhs, "rhs": x.rhs}
                         for x in val_lin.check.conditions],
        },
    }
    return "\n".join(md), numbers


def _linear_run_size(settings: Any) -> str:
    """Paths and duration of the regime table's linear-friction runs, as the section prints them."""
    size = regime_run_size(LINEAR_FRICTION, settings, "feedback")
    return f"{size.get('n_paths', settings.n_paths)} paths x {size.get('t_end', settings.t_end):g} s"


def _linear_md(lin: Design, val: ValidationResult, own_law: str, n: int, seed: int) -> list[str]:
    """The validation at the paper's noise under linear friction: the tip's temperature, verdict and table."""
    T = fd_temperature(lin.plant, lin.motion.v_star)
    verdict = "**all pass**" if val.all_passed else "**not all pass**"
    why = f"; {val.stopped}" if val.stopped else ""
    return [
        f"At the paper's noise (D_xi = {lin.plant.D_xi:g} nN^2 s, the design's D_eta) with `[plant] friction "
        f"= \"linear\"` (friction linear about v*): fluctuation-dissipation, k_B T = D_xi v*/(2 F_f1), puts "
        f"the tip at {T:.4g} K. `nanofb validate` of `{lin.name}` against the design's spec ({n} paths, seed "
        f"{seed}, its default duration {val.t_end:.6g} s, no corners): "
        f"{verdict}{why}. These verdicts belong to the `linear` law; under the design's own `{own_law}` law "
        "the same noise runs the tip hot (its column below).",
        "",
        md_table(["condition", "lhs", "rhs", "unit", "result", "what"], _validate_rows(val)),
        "",
    ]
