"""The paper's robustness bounds as the first-order worst case of the derived uncertain cubic."""

import numpy as np
import pytest
import sympy as sp

from nanofb import PRESETS
from nanofb.symbolic import (
    SYMBOLS,
    error_system,
    first_order_delta_x,
    first_order_stiffness,
    max_abs_over_phase,
    numeric_function,
    paper_bounds,
)

S = SYMBOLS
th = S["theta"]
PAPER_DELTA_X = sp.Abs(S["Dk_c"]) + 2 * sp.pi * S["F_f2"] * sp.Abs(S["Da"]) / S["a"] ** 2 \
    + 2 * sp.pi * sp.Abs(S["DF_f2"]) / S["a"]


def test_first_order_paper_form_is_the_papers_w_x():
    """With kappa = 1 and Dphi ignored the expansion is the appendix's w_x exactly."""
    nominal, c = first_order_stiffness(keep_kappa=False, keep_phase=False)
    linear = nominal + sum(S[k] * v for k, v in c.items())
    w_x = -2 * sp.pi / S["a"] * sp.cos(th) * (S["F_f2"] * S["Da"] / S["a"] - S["DF_f2"]) \
        + S["Dk_c"] + S["k_c"] + S["k_x"]
    assert sp.simplify(linear - w_x) == 0


def test_terms_the_paper_drops():
    """kappa = k_c'/k_c multiplies the control force; Dphi shifts the plant lattice phase."""
    _, full = first_order_stiffness(keep_kappa=True, keep_phase=True)
    _, paper = first_order_stiffness(keep_kappa=False, keep_phase=False)
    kappa_term = (S["k_x"] - 2 * sp.pi * S["F_f2"] / S["a"] * sp.cos(th)) / S["k_c"]
    assert sp.simplify(full["Dk_c"] - paper["Dk_c"] - kappa_term) == 0
    assert sp.simplify(full["Dphi"] - (-2 * sp.pi * S["F_f2"] / S["a"] * sp.sin(th))) == 0
    assert paper["Dphi"] == 0
    for k in ("DF_f2", "Da", "DF_f0", "DF_f1", "Dv_1"):
        assert sp.simplify(full[k] - paper[k]) == 0


def test_delta_x_is_the_papers_bound():
    assert sp.simplify(first_order_delta_x() - PAPER_DELTA_X) == 0
    full = first_order_delta_x(keep_kappa=True, keep_phase=True)
    extra = sp.Abs(S["Dk_c"]) * (S["k_x"] + 2 * sp.pi * S["F_f2"] / S["a"]) / S["k_c"] \
        + 2 * sp.pi * S["F_f2"] * sp.Abs(S["Dphi"]) / S["a"]
    assert sp.simplify(full - PAPER_DELTA_X - extra) == 0


def test_paper_bounds_are_the_papers_inequalities():
    pb = paper_bounds()
    assert sp.simplify(pb["F_f1_min"] - (S["F_f1"] - sp.Abs(S["DF_f1"]))) == 0
    F1_min = S["F_f1"] - sp.Abs(S["DF_f1"])
    paper_kI = F1_min * (S["k_c"] + S["k_x"] - PAPER_DELTA_X) / (S["m"] * S["v_star"])
    assert sp.simplify(pb["kI_max"] - paper_kI) == 0


def test_papers_own_example_violates_its_bounds():
    v = PRESETS["paper-uncertain"].values()
    dx = float(numeric_function(paper_bounds()["delta_x"])(v))
    assert dx == pytest.approx(0.1 + 2 * np.pi * 15 * 0.01 / 0.0625 + 2 * np.pi * 0.1 / 0.25, rel=1e-12)
    assert dx > v["k_c"] + v["k_x"]  # 17.7 > 6
    assert float(numeric_function(paper_bounds()["kI_max"])(v)) < 0


def test_max_abs_over_phase_against_a_grid():
    rng = np.random.default_rng(0)
    grid = np.linspace(0, 2 * np.pi, 20001)
    for _ in range(20):
        al, be, ga = rng.normal(size=3)
        expr = al + be * sp.cos(th) + ga * sp.sin(th)
        exact = float(max_abs_over_phase(expr))
        assert exact == pytest.approx(np.abs(al + be * np.cos(grid) + ga * np.sin(grid)).max(), rel=1e-7)
    with pytest.raises(ValueError, match="not linear"):
        max_abs_over_phase(sp.cos(th) ** 2)


def test_first_order_error_is_second_order():
    """Exact m a1 (drift dropped) minus its first-order expansion shrinks like eps^2."""
    es = error_system(True)
    exact = (S["m"] * es.cubic[2]).subs(S["theta_p"], th + S["Dphi"])
    nominal, c = first_order_stiffness()
    linear = nominal + sum(S[k] * v for k, v in c.items())
    f_exact, f_lin = numeric_function(exact), numeric_function(linear)
    base = PRESETS["paper-uncertain"].values()
    eps = np.array([1e-1, 3e-2, 1e-2, 3e-3, 1e-3])
    errs = []
    for e in eps:
        v = {**base, "theta": 0.7, "Dphi": 0.05 * e}
        for k in ("Dk_c", "DF_f2", "Da", "DF_f1"):
            v[k] = base[k] * e
        errs.append(abs(float(f_exact(v)) - float(f_lin(v))))
    slope = np.polyfit(np.log(eps), np.log(errs), 1)[0]
    assert slope == pytest.approx(2.0, abs=0.1)


def test_w0_first_order_against_the_paper():
    """The appendix's w0 has the signs of the DF_f0 and DF_f1 terms flipped and omits kappa."""
    es = error_system(True)
    mw0 = (S["m"] * es.w0[1]).subs(S["theta_p"], th + S["Dphi"])
    eps = sp.Symbol("eps")
    keys = ("Dk_c", "DF_f0", "DF_f1", "DF_f2", "Dv_1", "Da", "Dphi")
    scaled = mw0.subs({S[k]: eps * S[k] for k in keys}, simultaneous=True)
    assert sp.simplify(scaled.subs(eps, 0)) == 0
    first = sp.diff(scaled, eps).subs(eps, 0)
    L = sp.log(S["v_star"] / S["v_1"])
    paper = S["DF_f0"] + L * S["DF_f1"] + S["F_f1"] / S["v_1"] * S["Dv_1"] - sp.sin(th) * S["DF_f2"] \
        - S["F_f2"] * sp.cos(th) * S["Dphi"]
    kappa_term = S["Dk_c"] / S["k_c"] * (S["F_f0"] + S["F_f1"] * L + S["F_f2"] * sp.sin(th))
    diff = first - paper - (-2 * S["DF_f0"] - 2 * L * S["DF_f1"] + kappa_term)
    assert sp.simplify(sp.expand_log(diff, force=True)) == 0
