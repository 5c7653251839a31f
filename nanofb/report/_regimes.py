"""The paper's claims about trajectories, decided in four regimes side by side.

At the paper's noise the stick-slip criterion is noise-dominated (the thermal jitter of the
mean path exceeds the threshold by itself), so a claim about trajectories cannot be decided
there. Noise-free (``D_xi = D_eta = 0``) the runs are deterministic and the criterion always
decides; with the weak noise of the ``weak-noise`` preset it decides as long as its noise floor
is small. The fourth regime keeps the paper's noise but applies friction linear about ``v*``
(``[plant] friction = "linear"``): there the thermal noise obeys fluctuation-dissipation, the tip is
at the temperature :func:`fd_temperature` (about 1000 K for the paper's numbers) instead of running
hot under the log law, and the criterion decides again. Each claim gets one verdict per regime, each
verdict names its friction law, and "not checkable" only where the regime's noise floor makes the
criterion undecidable.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

from .._params import FRICTION_CHOICES, Design, Plant
from .._presets import PRESETS
from .._schema import K_B
from ..sim import MIN_STATIONARY_PATHS, SimResult
from ..validate import STICK_SLIP_THRESHOLD, Runner, RunSettings, StickSlip, stick_slip
from ._claims import PAPER_CLAIMS, Claim
from ._markdown import md_table
from ._sections import ESTIMATORS

__all__ = [
    "NOISE_REGIMES",
    "PRESET_FRICTION_REGIMES",
    "LINEAR_FRICTION",
    "fd_temperature",
    "TRAJECTORY_CLAIMS",
    "RegimeCell",
    "RegimeRow",
    "regime_design",
    "regime_run_size",
    "slip_verdict",
    "suppression_verdict",
    "tracking_verdict",
    "decide_regimes",
    "index_text",
    "regimes_markdown",
]

#: The regime of the paper's noise with friction linear about v* (fluctuation-dissipation consistent).
LINEAR_FRICTION = "paper noise, linear friction"
#: The regimes that keep the presets' own friction law (``smooth``).
PRESET_FRICTION_REGIMES = ("noise-free", "weak noise", "paper noise")
#: The regimes, in the order of the report's columns.
NOISE_REGIMES = (*PRESET_FRICTION_REGIMES, LINEAR_FRICTION)
#: The claims of the paper about trajectories (keys of :data:`PAPER_CLAIMS`).
TRAJECTORY_CLAIMS = ("open_loop_smooth", "open_loop_stickslip", "feedback_suppresses", "robust_tracking")
#: Duration of the noise-free runs [s]: the paper's 20 s (deterministic, so cheap).
NOISE_FREE_T_END = 20.0
#: Shortest weak-noise runs [s] per kind: past the release of the pinned tip at F_p = F_creep (~8 s in
#: the 15 nN open loop, ~3.7 s at 0.25 nN, 1.85 s under the `paper` controller), with a window after it.
WEAK_T_END = {"sticky": 12.0, "smooth": 8.0, "feedback": 4.0}


def fd_temperature(plant: Plant, v_star: float) -> float:
    """Temperature [K] at which ``plant.D_xi`` obeys fluctuation-dissipation under friction linear about v*.

    ``D_xi = 2 k_B T gamma`` with ``gamma = F_f1/v*`` (MODEL.md trap 9): ``T = D_xi v*/(2 F_f1 k_B)``.
    """
    return plant.D_xi * v_star / (2.0 * plant.F_f1 * K_B)


def regime_design(design: Design, regime: str) -> Design:
    """``design`` in a regime: noise off, the ``weak-noise`` preset's ``D_xi``, unchanged, or linear friction.

    ``noise-free`` sets ``D_xi = D_eta = 0``; ``weak noise`` sets ``D_xi`` to that of the
    ``weak-noise`` preset (``D_eta`` unchanged); ``paper noise`` returns ``design``;
    :data:`LINEAR_FRICTION` keeps the noise and sets ``plant.friction = "linear"``. Where the result
    equals a preset but for its name (the paper's feedback design at weak noise is ``weak-noise``),
    that preset is returned.
    """
    if regime == "paper noise":
        return design
    if regime == "noise-free":
        plant, tag = design.plant.noise_free(), "noise-free"
    elif regime == "weak noise":
        plant, tag = replace(design.plant, D_xi=PRESETS["weak-noise"].plant.D_xi), "weak-Dxi"
    elif regime == LINEAR_FRICTION:
        plant, tag = replace(design.plant, friction="linear"), "linear-friction"
    else:
        raise ValueError(f"unknown regime {regime!r}; known: {', '.join(NOISE_REGIMES)}")
    out = replace(design, plant=plant, name=f"{design.name}@{tag}")
    for preset in PRESETS.values():  # a preset in all but its name is that preset (its runs are shared)
        if replace(out, name=preset.name) == preset:
            return preset
    return out


def regime_run_size(regime: str, settings: RunSettings, kind: str = "sticky") -> dict[str, Any]:
    """``n_paths`` and ``t_end`` of a regime's run of ``kind`` (``{}``: the settings' own).

    Noise-free runs are deterministic: :data:`MIN_STATIONARY_PATHS` identical paths over the paper's
    20 s. Weak-noise runs keep the settings' paths over :data:`WEAK_T_END` of their kind (``sticky``,
    ``smooth``, ``feedback``), or the settings' duration where longer. The paper's noise: the settings.
    :data:`LINEAR_FRICTION`: the settings' paths over the paper's 20 s (or the settings' duration where
    longer): the tip is not hot under linear friction, so the step is that of a cool tip (20 paths x
    20 s of the six runs: about 30 s on 2 cores), and the 15 nN tip is pinned for its first ~8 s.
    """
    if regime == "noise-free":
        return {"n_paths": MIN_STATIONARY_PATHS, "t_end": max(NOISE_FREE_T_END, settings.t_end)}
    if regime == LINEAR_FRICTION:
        return {"t_end": max(NOISE_FREE_T_END, settings.t_end)}
    if regime == "weak noise":
        return {"t_end": max(WEAK_T_END[kind], settings.t_end)}
    return {}


@dataclass(frozen=True)
class RegimeCell:
    """One claim in one regime: the verdict, what it rests on and the friction law it belongs to."""

    regime: str
    verdict: str  # "reproduced", "differs" or "not checkable"
    computed: str
    friction: str = "smooth"  # the simulated plant's `[plant] friction`

    def __post_init__(self) -> None:
        if self.regime not in NOISE_REGIMES:
            raise ValueError(f"RegimeCell.regime must be one of {NOISE_REGIMES}, got {self.regime!r}")
        if self.verdict not in ("reproduced", "differs", "not checkable"):
            raise ValueError(f"RegimeCell.verdict: unknown verdict {self.verdict!r}")
        if self.friction not in FRICTION_CHOICES:
            raise ValueError(f"RegimeCell.friction must be one of {FRICTION_CHOICES}, got {self.friction!r}")


@dataclass(frozen=True)
class RegimeRow:
    """One claim of the paper with its verdict in each regime (order of :data:`NOISE_REGIMES`)."""

    claim: Claim
    cells: tuple[RegimeCell, ...]

    def cell(self, regime: str) -> RegimeCell:
        """The cell of ``regime``."""
        for c in self.cells:
            if c.regime == regime:
                return c
        raise KeyError(regime)

    @property
    def decided(self) -> tuple[str, ...]:
        """Regimes in which the claim is decided (not "not checkable")."""
        return tuple(c.regime for c in self.cells if c.verdict != "not checkable")


def index_text(st: StickSlip | None) -> str:
    """The stick-slip index with its noise floor, as the report prints it."""
    if st is None:
        return "every path stopped"
    verdict = {True: "stick-slip", False: "no stick-slip", None: "undecidable"}[st.present]
    return f"index {st.index:.3g}, noise floor {st.noise_floor:.2g} v* ({verdict})"


def _verdict(ok: bool | None) -> str:
    return "not checkable" if ok is None else ("reproduced" if ok else "differs")


def slip_verdict(st: StickSlip | None, *, expect_present: bool) -> str:
    """Verdict on "stick-slip is present" (``expect_present``) or "absent" from the criterion.

    "not checkable" exactly when the criterion is noise-dominated (``st.present is None``, i.e.
    ``3 * noise floor >= threshold``); "differs" when every path was stopped.
    """
    if st is None:
        return "differs"
    return _verdict(None if st.present is None else st.present == expect_present)


def suppression_verdict(open_loop: StickSlip | None, feedback: StickSlip | None) -> str:
    """Verdict on "the feedback greatly reduces the stick-slip of the open loop".

    Reproduced when the open loop sticks and slips and the feedback does not; "differs" when the
    feedback's paths were stopped, the feedback sticks and slips, or the open loop does not;
    "not checkable" when either criterion is noise-dominated (and nothing else decides).
    """
    if feedback is None or open_loop is None:
        return "differs"
    if feedback.present is True or open_loop.present is False:
        return "differs"
    if feedback.present is None or open_loop.present is None:
        return "not checkable"
    return "reproduced"


def tracking_verdict(mean_error: float | None, a: float, st: StickSlip | None) -> str:
    """Verdict on "the controlled mean trajectory matches the ideal" (uncertain plant).

    Reproduced when ``|E(x) - x*| < a/4`` and no stick-slip; "differs" when the error is that
    large, the paths were stopped or the tip sticks and slips; "not checkable" when the error is
    small but the stick-slip criterion is noise-dominated.
    """
    if mean_error is None or st is None or not abs(mean_error) < a / 4:
        return "differs"
    if st.present is None:
        return "not checkable"
    return _verdict(not st.present)


def _mean_error(res: SimResult) -> float | None:
    """Stationary mean tracking error [nm] (second half), or None without enough surviving paths."""
    return res.stationary()["mean_error_nm"] if res.n_ok >= MIN_STATIONARY_PATHS else None


def _slip(res: SimResult, design: Design) -> StickSlip | None:
    return stick_slip(res, design) if res.n_ok >= 1 else None


def decide_regimes(
    runner: Runner, designs: dict[str, Design], paper_runs: dict[str, SimResult]
) -> tuple[list[RegimeRow], dict[str, Any]]:
    """Run the trajectory claims' ensembles in each regime and decide every claim in each.

    Parameters
    ----------
    runner : Runner
        Runs (and caches) the ensembles.
    designs : dict
        ``smooth``, ``sticky`` (open-loop presets), ``feedback`` and ``uncertain`` (feedback presets).
    paper_runs : dict
        The paper-noise runs already made: ``smooth``, ``sticky``, ``fb_<estimator>``, ``unc_paper``.

    Returns
    -------
    (list of RegimeRow, dict)
        The rows (order of :data:`TRAJECTORY_CLAIMS`) and, per regime, the runs (``runs``), their
        stick-slip criteria (``slip``), the uncertain plant's mean error (``robust_error_nm``) and the
        friction law simulated (``friction``).
    """

    claims = {c.key: c for c in PAPER_CLAIMS}
    a = designs["uncertain"].true_plant().a
    cells: dict[str, list[RegimeCell]] = {k: [] for k in TRAJECTORY_CLAIMS}
    numbers: dict[str, Any] = {}
    for regime in NOISE_REGIMES:
        if regime == "paper noise":
            runs = dict(paper_runs)
        else:

            def size(kind: str, regime: str = regime) -> dict[str, Any]:
                return regime_run_size(regime, runner.settings, kind)

            runs = {
                k: runner.run(regime_design(designs[k], regime), "open-loop", **size(k))
                for k in ("smooth", "sticky")
            }
            for est in ESTIMATORS:
                runs[f"fb_{est}"] = runner.run(
                    regime_design(designs["feedback"], regime), est, **size("feedback")
                )
            runs["unc_paper"] = runner.run(
                regime_design(designs["uncertain"], regime), "paper", **size("feedback")
            )
        src = {"smooth": designs["smooth"], "sticky": designs["sticky"], "unc_paper": designs["uncertain"]}
        slip = {k: _slip(r, src.get(k, designs["feedback"])) for k, r in runs.items()}
        err = _mean_error(runs["unc_paper"])
        numbers[regime] = {
            "runs": runs,
            "slip": slip,
            "robust_error_nm": err,
            "t_end": {k: float(r.ds["time"].values[-1]) for k, r in runs.items()},
            "n_paths": int(runs["sticky"].ds.attrs["n_paths"]),
            "friction": (law := regime_design(designs["sticky"], regime).plant.friction),
        }
        sm, st, fb = slip["smooth"], slip["sticky"], slip["fb_paper"]
        cells["open_loop_smooth"].append(
            RegimeCell(regime, slip_verdict(sm, expect_present=False), index_text(sm), law)
        )
        cells["open_loop_stickslip"].append(
            RegimeCell(regime, slip_verdict(st, expect_present=True), index_text(st), law)
        )
        errors = {e: _mean_error(runs[f"fb_{e}"]) for e in ESTIMATORS}
        numbers[regime]["feedback_error_nm"] = errors

        def est_text(e: str, slip: dict = slip, errors: dict = errors) -> str:
            err = "" if errors[e] is None else f", mean error {errors[e]:.3g} nm"
            return f"`{e}`: {index_text(slip['fb_' + e])}{err}"

        others = "; ".join(est_text(e) for e in ESTIMATORS if e != "paper")
        cells["feedback_suppresses"].append(
            RegimeCell(
                regime,
                suppression_verdict(st, fb),
                f"{est_text('paper')}; open loop: {index_text(st)} ({others})",
                law,
            )
        )
        se = "" if err is None else f" +- {runs['unc_paper'].stationary()['mean_error_se_nm']:.2g}"
        err_text = ("no surviving paths" if err is None else
                    f"mean error {err:.3g}{se} nm (a/4 = {a / 4:g} nm)")
        cells["robust_tracking"].append(
            RegimeCell(
                regime,
                tracking_verdict(err, a, slip["unc_paper"]),
                f"{err_text}, {index_text(slip['unc_paper'])}",
                law,
            )
        )
    rows = [RegimeRow(claims[k], tuple(cells[k])) for k in TRAJECTORY_CLAIMS]
    return rows, numbers


def threshold_note() -> str:
    """The criterion in one sentence (the report's table caption)."""
    return (
        f"Stick-slip when the mean path's windowed velocity over a quarter lattice period exceeds "
        f"{STICK_SLIP_THRESHOLD:g} v*; undecidable when 3 x its noise floor (standard error of that "
        "velocity from the spread between paths) reaches the threshold."
    )


def regimes_markdown(rows: list[RegimeRow], numbers: dict[str, Any]) -> str:
    """The section: a table of every trajectory claim per regime, and the regime figures."""

    def durations(r: str) -> str:
        t = numbers[r]["t_end"]
        return (
            f"{t['sticky']:g} s (15 nN open loop), {t['smooth']:g} s (0.25 nN), "
            f"{t['fb_paper']:g} s (feedback)"
        )

    sizes = "; ".join(f"{r}: {numbers[r]['n_paths']} paths x {durations(r)}" for r in NOISE_REGIMES)
    fb = PRESETS["paper-feedback"]
    lin = regime_design(fb, LINEAR_FRICTION).plant
    law = {r: numbers[r]["friction"] for r in NOISE_REGIMES}
    preset_law = ", ".join(sorted({law[r] for r in PRESET_FRICTION_REGIMES}))
    table = [
        [f"{row.claim.statement} (`{row.claim.source}`)"]
        + [f"**{c.verdict}**: {c.computed}" for c in row.cells]
        for row in rows
    ]
    return "\n".join(
        [
            '<a id="regimes"></a>',
            "## The paper's trajectory claims, decided per noise regime",
            "",
            "Noise-free: D_xi = D_eta = 0 (deterministic). Weak noise: D_xi of the `weak-noise` preset "
            f"({PRESETS['weak-noise'].plant.D_xi:.3g} nN^2 s), D_eta as in the paper's presets. Paper "
            "noise: the "
            f"paper's presets (sqrt(D_xi) = {fb.plant.D_xi ** 0.5:g} nN s^1/2). These three simulate the "
            f"presets' friction law `{preset_law}` (the log law F_f0 + F_f1 ln(v/v_1), regularized near "
            "v = 0) on the instantaneous velocity, which runs a tip at the paper's noise hot. "
            f"{LINEAR_FRICTION.capitalize()}: the paper's D_xi and D_eta with `[plant] friction = "
            f"\"{law[LINEAR_FRICTION]}\"` (the law linearized about v*, damping F_f1/v*), under which the "
            "thermal force obeys fluctuation-dissipation: k_B T = D_xi v*/(2 F_f1) puts the tip at "
            f"{fd_temperature(lin, fb.motion.v_star):.4g} K. Each column header names the friction law its "
            f"verdicts belong to. Runs: {sizes}; "
            "windows: the second half of each run (the tip is pinned until the push reaches the force that "
            "breaks it loose, about 8 s in the 15 nN open loop without noise). " + threshold_note(),
            "",
            md_table(["claim", *(f"{r} (`{law[r]}` friction)" for r in NOISE_REGIMES)], table),
            "",
            "Open loop u = v* t (the paper's `Plot of the motion of the sample pushed by constant control`): "
            "ideal trajectory red with plus signs, F_f2 = 0.25 nN green dashed with triangles, 15 nN blue "
            "solid.",
            "",
            "![open loop per regime](open_loop.png)",
            "",
            "Feedback (the paper's `Plot of the motion of the sample pushed by feedback control`, (a)-(c), "
            "and the "
            "tracking error): open loop green dashed with triangles, the paper's causal controller "
            "(`paper`) blue "
            "solid, the estimator of its analysis (`analysis`: xhat - x decays as exp(-gamma_ft t)) orange "
            "dashed, "
            "the ideal estimator (`ideal`: xhat = x) purple dotted.",
            "",
            "![feedback per regime](feedback.png)",
            "",
            "With the paper's uncertainties ((d) of the same figure), tracking error of the `paper` "
            "controller:",
            "",
            "![feedback with uncertainties per regime](feedback_uncertain.png)",
            "",
        ]
    )
