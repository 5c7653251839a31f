"""The report's numbered conclusions: one sentence each, with the anchor of its section."""

from __future__ import annotations

from typing import Any

from ._regimes import LINEAR_FRICTION, NOISE_REGIMES, RegimeRow
from ._sampled_section import HOT_TIP_GAINS

__all__ = ["conclusions"]


#: How a sentence names each regime.
_PHRASE = {"noise-free": "without noise", "weak noise": "at weak noise",
           "paper noise": "at the paper's noise (`smooth` friction)",
           LINEAR_FRICTION: "at the paper's noise with friction linear about v*"}


def _where(regimes: list[str]) -> str:
    return " and ".join(_PHRASE[r] for r in regimes) if regimes else "in no regime"


def _verdicts_in(row: RegimeRow, verdict: str) -> list[str]:
    return [c.regime for c in row.cells if c.verdict == verdict]


def _open_loop(regimes: dict[str, RegimeRow], numbers: dict[str, Any]) -> str:
    sm, st = regimes["open_loop_smooth"], regimes["open_loop_stickslip"]
    both = [r for r in NOISE_REGIMES if sm.cell(r).verdict == st.cell(r).verdict == "reproduced"]
    differs = [r for r in NOISE_REGIMES if "differs" in (sm.cell(r).verdict, st.cell(r).verdict)]
    undecided = [r for r in NOISE_REGIMES if r not in differs and "not checkable" in (sm.cell(r).verdict,
                                                                                 st.cell(r).verdict)]
    floors = [numbers[r]["slip"]["sticky"].noise_floor for r in undecided if numbers[r]["slip"]["sticky"]]
    parts = []
    if differs:
        parts.append(f"not {_where(differs)}")
    if floors:
        parts.append(f"{_where(undecided)} the thermal jitter of the mean path (up to {max(floors):.3g} "
                     "times "
                     "the pushing speed) hides the difference")
    tail = ("; " + "; ".join(parts)) if parts else ""
    return (f"Pushed at constant speed, the simulated tip sticks and slips on the strong lattice (15 nN) and "
            f"slides smoothly on the weak one (0.25 nN), as the paper says, {_where(both)}{tail}.")


def _feedback(regimes: dict[str, RegimeRow], numbers: dict[str, Any]) -> str:
    row = regimes["feedback_suppresses"]
    nf = numbers["noise-free"]["slip"]
    fb, ol = nf["fb_paper"], nf["sticky"]
    detail = (f": without noise the tip still jumps at up to {fb.index:.3g} times the pushing speed "
              f"({ol.index:.3g} times in open loop)" if fb is not None and ol is not None else "")
    ok, bad = _verdicts_in(row, "reproduced"), _verdicts_in(row, "differs")
    verb = (f"removes the stick-slip {_where(ok)}" if ok else
            f"does not remove the stick-slip wherever this can be decided ({_where(bad)})")
    return f"The paper's feedback, with its own causal estimator, {verb}{detail}."


def _robust(regimes: dict[str, RegimeRow]) -> str:
    row = regimes["robust_tracking"]
    ok, bad, na = (_verdicts_in(row, v) for v in ("reproduced", "differs", "not checkable"))
    parts = [f"holds {_where(ok)}"] if ok else []
    parts += [f"fails {_where(bad)}"] if bad else []
    parts += [f"cannot be judged {_where(na)}"] if na else []
    joined = parts[0] if len(parts) == 1 else ", ".join(parts[:-1]) + " and " + parts[-1]
    return ("With the paper's parameter uncertainties, its claim that the controlled mean trajectory matches "
            f"the ideal one (error below a quarter lattice constant, no stick-slip) {joined}.")


def _estimator(est: dict[str, Any]) -> str:
    p = est["prediction"]
    nf = [r for r in est["rows"] if r["run"] == "noise-free"]
    agree = sum(r["agrees"] for r in est["rows"])
    first = nf[0] if nf else (est["rows"][0] if est["rows"] else None)
    meas = (
        f" (noise-free, {first['window'][0]:g}-{first['window'][1]:g} s: predicted "
        f"{first['predicted_nm']:.3g} nm, measured {first['measured_nm']:.3g} nm)"
        if first
        else ""
    )
    return (
        f"The cause is the paper's estimator: its estimate-and-control loop has many solutions and locks on "
        f"the lowest one, so its lattice compensation becomes a constant {p['F_ff']:.3g} nN and the tip "
        f"slides against the full lattice; this predicts the mean tracking error without simulation{meas}, "
        f"within tolerance in {agree} of {len(est['rows'])} windows{_misses(est)}."
    )


def _misses(est: dict[str, Any]) -> str:
    runs = sorted({r["run"] for r in est["rows"] if not r["agrees"]})
    return f" (not: {', '.join(runs)})" if runs else ""


def _weak(weak: dict[str, Any]) -> str:
    if not weak or "sim" not in weak:
        return ""
    lin = weak["linear"]["sigma_x_full_nm"]
    matched, missed = [], []
    for design, per in weak["sim"].items():
        for est, v in per.items():
            (matched if abs(v["ratio"] - 1) <= 3 * v["rel_se"] else missed).append(f"`{est}` at {design}")
    return (f"With weak noise, where the paper's linear theory is meant to hold, its position spread "
            f"({lin:.3g} nm) is matched within 3 standard errors by {', '.join(matched) or 'no run'}, and "
            "not by "
            f"{', '.join(missed) or 'any other'}.")


def _sampled(extra: dict) -> str:
    v = extra["hot_tip"][HOT_TIP_GAINS[0]]
    diverged = v["status"].get("diverged", 0)
    verb = "diverge" if diverged else "do not diverge here, although"
    return (
        f"At the paper's noise and sample period, the idealized estimators that pass the measured position "
        f"through (`ideal`, `analysis`) {verb}: the hot tip settles within a sample, so the sampled loop "
        f"multiplies the error by k_x/k_c = {v['predicted_radius']:.3g} per sample."
    )


def _limits(works: dict[str, Any]) -> str:
    lim = works.get("limits") or {}
    if lim.get("feasible", True) or not lim.get("limits"):
        return ""
    first = lim["limits"][0]
    law = works.get("limits_friction", "smooth")
    return (f"at the paper's noise (`{law}` friction) the analysis finds no causal design that meets the "
            f"spec, limited by "
            f"{first['limited_by']} (needed {first['limited_by']} <= {first['needed']:.3g} "
            f"{first['needed_unit']})")


def _works(works: dict[str, Any]) -> str:
    limits = _limits(works)
    if works.get("design") is None:
        return f"No validated design file was given; {limits}." if limits else ""
    verdict = "passes" if works["validate_all_passed"] else "does not pass"
    runs = works.get("runs", {})
    own = next((v for k, v in runs.items() if k.startswith("its plant") and k.endswith("this design")), {})
    err = f" (mean error {own['mean_error_nm']:.2g} nm)" if "mean_error_nm" in own else ""
    text = (f"The design `{works['design']}` ({works['estimator']} estimator) {verdict} `nanofb validate` "
            "on its "
            f"own plant{err}")
    text += f", but {limits}" if limits else ""
    lin = works.get("paper_noise_linear")
    if lin:
        text += (f"; with friction linear about v*, where the paper's D_xi is a tip at "
                 f"{lin['temperature_K']:.3g} K, it {'passes' if lin['validate_all_passed'] else 'fails'} "
                 "at the paper's noise")
    return text + "."


def conclusions(
    *,
    rows: list,
    regimes: list[RegimeRow],
    regime_numbers: dict[str, Any],
    checks: dict,
    weak: dict,
    sampled: dict,
    noise: dict,
    estimator: dict,
    works: dict,
) -> list[tuple[str, str]]:
    """At most ten ``(sentence, anchor)`` pairs, in the report's order of importance."""
    by_key = {r.claim.key: r for r in regimes}
    v = {r.claim.key: r.verdict for r in rows}
    out = [
        (_open_loop(by_key, regime_numbers), "regimes"),
        (_feedback(by_key, regime_numbers), "regimes"),
        (_estimator(estimator), "estimator"),
        (noise["statement"], "noise"),
        (_robust(by_key), "regimes"),
        (
            "The paper's own example violates its weak-noise condition on the velocity and, with its stated "
            "uncertainties, its bound Delta_x < k_c + k_x, so its robustness claim is not covered by its "
            "theory "
            f"(`weak_noise`: {v['weak_noise']}, `delta_x`: {v['delta_x']}).",
            "check",
        ),
        (
            "The quoted velocity spread sigma_v (0.38 and 0.26 nm/s) does not follow from the paper's model, "
            f"while the position spread sigma_x = 0.05 nm does (`sigma_x_formula`: {v['sigma_x_formula']}, "
            f"`sigma_v_formula`: {v['sigma_v_formula']}).",
            "claims",
        ),
        (_weak(weak), "weak"),
        (_sampled(sampled), "sampled"),
        (_works(works), "works"),
    ]
    return [(text, anchor) for text, anchor in out if text][:10]
