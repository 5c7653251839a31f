"""Report section "The paper's numbers against nanofb's": one row per claim of :data:`PAPER_CLAIMS`.

The formula rows come from the linear prediction of the paper's feedback design, the condition
rows from ``nanofb check``, the simulation rows from the stationary statistics of the report's
runs at the paper's noise and the trajectory rows from the verdict functions of the regime table
(:mod:`nanofb.report._regimes`), applied at the paper's noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from .._params import Design
from ..check import CheckResult, Condition
from ..validate import STICK_SLIP_THRESHOLD, StickSlip, linear_prediction
from ._claims import PAPER_CLAIMS, Claim
from ._markdown import md_table, number_of
from ._regimes import slip_verdict, suppression_verdict, tracking_verdict
from ._sections import ESTIMATORS

__all__ = ["Row", "printed_match", "claim_rows", "claims_markdown"]


@dataclass(frozen=True)
class Row:
    """One line of the claims table: the paper's value, nanofb's, and the verdict."""

    claim: Claim
    quoted: str
    computed: str
    verdict: str  # "reproduced", "differs" or "not checkable"
    why: str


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


def _index(st: StickSlip | None) -> str:
    if st is None:
        return "all paths stopped"
    if st.present is None:
        return f"index {st.index:.3g}, noise-dominated (noise floor {st.noise_floor:.3g} v*)"
    return f"index {st.index:.3g}"


class _Rows:
    """The rows being built, in the order of the table."""

    def __init__(self) -> None:
        self.claims = {c.key: c for c in PAPER_CLAIMS}
        self.quoted = {k: c.quoted for k, c in self.claims.items()}
        self.rows: list[Row] = []

    def add(self, key: str, computed: str, ok: bool | None, why: str) -> None:
        """A row whose verdict is ``ok`` (None: not checkable) against the quoted value."""
        cl = self.claims[key]
        quoted = _g(cl.quoted, cl.unit) if cl.quoted is not None else cl.statement
        verdict = "not checkable" if ok is None else ("reproduced" if ok else "differs")
        self.rows.append(Row(cl, quoted, computed, verdict, why))

    def add_verdict(self, key: str, computed: str, verdict: str, why: str) -> None:
        """A row of a claim without a quoted value, with its verdict decided elsewhere."""
        cl = self.claims[key]
        self.rows.append(Row(cl, cl.statement, computed, verdict, why))


def _formula_rows(b: _Rows, fb: Design) -> None:
    lin = linear_prediction(fb)
    sx, sv = lin["sigma_x_paper_nm"], lin["sigma_v_paper_nm_per_s"]
    b.add(
        "sigma_x_formula",
        _g(sx, "nm"),
        printed_match(sx, b.quoted["sigma_x_formula"]),
        "V_x = D_xi v*/(2 F_f1 (k_c+k_x)) from the Lyapunov equation of the derived system",
    )
    b.add(
        "sigma_v_formula",
        _g(sv, "nm/s"),
        printed_match(sv, b.quoted["sigma_v_formula"]),
        f"V_v = D_xi v*/(2 F_f1 m) gives {sv:.4g} nm/s, {sv / b.quoted['sigma_v_formula']:.3g} x the quoted "
        "value; "
        "the quoted number does not follow from the paper's formula and parameters",
    )


def _simulation_rows(b: _Rows, stats: dict[str, Any]) -> None:
    paper_run = stats.get("paper")
    if paper_run is None:
        b.add("sigma_x_sim", "no surviving paths", None, "the `paper` estimator ensemble diverged")
        b.add("sigma_v_sim", "no surviving paths", None, "the `paper` estimator ensemble diverged")
        return
    s, se = paper_run["sigma_x_nm"], paper_run["sigma_x_se_nm"]
    b.add(
        "sigma_x_sim",
        f"{s:.3g} +- {se:.2g} nm ({paper_run['n_paths']} paths, `paper` estimator)",
        abs(s - b.quoted["sigma_x_sim"]) <= max(3 * se, 0.005),
        f"stationary window {paper_run['window_s'][0]:g}-{paper_run['window_s'][1]:g} s; "
        "tolerance max(3 SE, half the printed digit)",
    )
    b.add(
        "sigma_v_sim",
        f"{paper_run['sigma_v_nm_per_s']:.3g} nm/s (instantaneous v)",
        abs(paper_run["sigma_v_nm_per_s"] - b.quoted["sigma_v_sim"]) <= 0.005,
        "the velocity relaxes in m v*/F_f1 = 1.5e-10 s, so its stationary spread is set by "
        "D_xi/(2 F_f1 m); a value of 0.26 nm/s would need D_xi 3e9 times smaller",
    )


def _condition_rows(b: _Rows, c_fb: dict[str, Condition], c_unc: dict[str, Condition]) -> None:
    k = c_fb["kI_nominal"]
    b.add(
        "kI_nominal", f"k_I = 1 N/(m*s) < {k.rhs:.3g} N/(m*s)", k.passed, "Routh-Hurwitz of the derived cubic"
    )
    wp, wv = c_fb["weak_noise_position"], c_fb["weak_noise_velocity"]
    b.add(
        "weak_noise",
        f"position ratio {wp.ratio:.3g} ({'pass' if wp.passed else 'FAIL'}), "
        f"velocity ratio {wv.ratio:.3g} ({'pass' if wv.passed else 'FAIL'})",
        wp.passed and wv.passed,
        "D_xi << 2 F_f1 m v* = 3e-10 nN**2*s is violated by the paper's D_xi = 0.01 nN**2*s",
    )
    f = c_fb["filtering"]
    b.add("filtering", f"gamma_ft T = {f.ratio:.3g}", f.passed, "margin 10 for '<<'")
    dx = c_unc["uncertainty_delta_x"]
    b.add(
        "delta_x",
        f"Delta_x = {dx.lhs:.3g} N/m vs k_c + k_x = {dx.rhs:.3g} N/m",
        dx.passed,
        "the lattice-constant term 2 pi F_f2 |Da|/a^2 = 15.1 N/m alone exceeds k_c + k_x",
    )
    kr = c_unc["kI_robust"]
    b.add(
        "kI_robust",
        f"bound = {kr.rhs:.3g} N/(m*s)",
        kr.passed,
        "the bound is negative because Delta_x > k_c + k_x",
    )


def _trajectory_rows(b: _Rows, unc: Design, slip: dict[str, Any], stats_unc: dict[str, Any]) -> None:
    """The trajectory claims: the verdict functions of the per-regime table, at the paper's noise."""
    sm, st_ = slip["open_smooth"], slip["open_sticky"]
    per_regime = "; every regime in [the regime table](#regimes)"
    b.add_verdict("open_loop_smooth", f"stick-slip {_index(sm)}", slip_verdict(sm, expect_present=False),
                  f"criterion: max windowed velocity / v* > {STICK_SLIP_THRESHOLD:g} "
                  "(nanofb/validate/_metrics.py)"
                  + per_regime)
    b.add_verdict("open_loop_stickslip", f"stick-slip {_index(st_)}", slip_verdict(st_, expect_present=True),
                  "same criterion" + per_regime)
    fbp = slip["fb_paper"]
    b.add_verdict("feedback_suppresses",
                  "; ".join(f"{e}: {_index(slip['fb_' + e])}" for e in ESTIMATORS) + "; open loop: "
                                                                                     f"{_index(st_)}",
                  suppression_verdict(st_, fbp),
                  "the `paper` realization is the paper's causal controller; `analysis`/`ideal` are "
                  "idealizations; "
                  "stopped paths are flagged in the Runs table" + per_regime)
    ur = stats_unc.get("paper")
    a = unc.true_plant().a
    err = None if ur is None else ur["mean_error_nm"]
    b.add_verdict(
        "robust_tracking",
        "no surviving paths" if ur is None else
        f"mean error {err:.3g} +- {ur['mean_error_se_nm']:.2g} nm, stick-slip {_index(slip['unc_paper'])}",
        tracking_verdict(err, a, slip["unc_paper"]),
        "reproduced if |E(x) - x*| < a/4 in the stationary window and no stick-slip" + per_regime,
    )


def claim_rows(
    fb: Design,
    unc: Design,
    checks: dict[str, CheckResult],
    slip: dict[str, StickSlip | None],
    stats: dict[str, Any],
    stats_unc: dict[str, Any],
) -> list[Row]:
    """The rows of the claims table, in the order of the report.

    Parameters
    ----------
    fb, unc : Design
        The paper's feedback design and its uncertain variant.
    checks : dict
        ``nanofb check`` of each design, by design name.
    slip : dict
        Stick-slip criteria at the paper's noise: ``open_smooth``, ``open_sticky``,
        ``fb_<estimator>`` and ``unc_paper`` (None where every path stopped).
    stats, stats_unc : dict
        Stationary statistics per controller on the nominal and the uncertain plant.

    Returns
    -------
    list of Row
    """
    b = _Rows()
    _formula_rows(b, fb)
    _simulation_rows(b, stats)
    _condition_rows(b, _cond_rows(checks[fb.name]), _cond_rows(checks[unc.name]))
    _trajectory_rows(b, unc, slip, stats_unc)
    b.add(
        "charpoly",
        "s^3 + w_v/m s^2 + w_x/m s + kappa k_I/m (derived)",
        False,
        "the paper's cubic misses the factor 1/m on w_v, w_x and k_I",
    )
    return b.rows


def claims_markdown(rows: list[Row], *, friction: str) -> str:
    """The section: its anchor, heading, caption and the table of ``rows``.

    ``friction`` is the friction law of the paper-noise runs the trajectory rows were decided on.
    """
    table = [
        [r.claim.statement, f"`{r.claim.source}`{number_of(r.claim.source)}", r.quoted, r.computed,
         f"**{r.verdict}**", r.why]
        for r in rows
    ]
    return "\n".join([
        '<a id="claims"></a>', "## The paper's numbers against nanofb's", "",
        f"Claims about trajectories are decided here at the paper's noise with the `{friction}` friction "
        "law; the [next section](#regimes) decides them in each regime, one of them with friction "
        "linear about v*.", "",
        md_table(["claim", "where", "paper says", "nanofb computes", "verdict", "why / how"], table),
    ])
