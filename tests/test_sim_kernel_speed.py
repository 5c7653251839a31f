"""The kernel's speed work (issue 10 C) changes arithmetic only at rounding level.

Reciprocals multiply where the kernel divided (``1/m``, ``2 pi/a``, ``sigma/m`` in the kernel's
parameter tuple; one reciprocal per divisor in ``fric_vr``), and the lattice mean over a long step
reuses ``cos`` from the ``sincos`` at the step start. Checked here against independent closed forms
(``asinh`` friction and its derivatives, the plain-array lattice force) to a few ulp; the 2x2
exponential coefficients are checked against a high-precision reference in
``tests/test_sim_numerics.py``, the schemes' convergence in ``tests/test_sim_convergence.py``.
"""

import math

import numpy as np

from nanofb.sim._friction import PAPER, SMOOTH, fric_vr, smooth_vr
from nanofb.sim._steps import FP_A, FP_INVM, FP_KA, FP_M, FP_SIG, FP_SM, N_FP, _lattice, _lattice_kc, fp_tuple


def _fp():
    # k_c, m, F_f0, F_f1, F_f2, v_1, a, Dphi, sigma, v* of the paper's feedback preset, a phase offset
    fp = np.zeros(N_FP)
    fp[:10] = [1.0, 5e-11, 10.0, 1.0, 15.0, 1.0, 0.25, 0.3, 0.1, 3.0]
    return fp


def test_derived_constants_of_the_kernel_tuple():
    fp = _fp()
    t = fp_tuple(fp)
    assert t[FP_INVM] == 1.0 / fp[FP_M] and t[FP_KA] == 2 * math.pi / fp[FP_A]
    assert t[FP_SM] == fp[FP_SIG] / fp[FP_M]
    assert t[:N_FP] == tuple(fp)


def test_lattice_force_of_the_tuple_equals_the_array_form():
    fp = _fp()
    t = fp_tuple(fp)
    for x in np.concatenate([np.linspace(-3, 3, 101), [60.0, 1234.5678, -987.1]]):
        L, lk = _lattice(x, fp)
        Lt, lkt, c = _lattice_kc(x, t)
        th = 2 * math.pi * x / fp[FP_A] + fp[7]
        scale = 2 * math.pi / fp[FP_A] * fp[4]
        # the phase x (2 pi/a) differs from 2 pi x/a by an ulp of the phase: |th| eps absolute
        tol = 4e-16 * (1 + abs(th))
        assert abs(Lt - L) <= fp[4] * tol and abs(lkt - lk) <= scale * tol
        assert abs(c - math.cos(th)) <= tol


def test_friction_with_reciprocals_matches_closed_forms():
    F0, F1, v1, vs = 10.0, 1.0, 1.0, 3.0
    vr = smooth_vr(F0, F1, v1)
    for v in (-5e6, -3.0, -1e-3, 2e-4, 0.5, 3.0, 7e2, 5e6, 3e9):
        F, d1, d2 = fric_vr(SMOOTH, v, F0, F1, v1, vs, vr)
        z = v / vr
        # F1 asinh(v/v_r), F1/sqrt(v^2 + v_r^2), -F1 v/(v^2 + v_r^2)^(3/2)
        assert math.isclose(F, F1 * math.asinh(z), rel_tol=1e-14)
        assert math.isclose(d1, F1 / math.hypot(v, vr), rel_tol=1e-14)
        assert math.isclose(d2, -F1 * v / math.hypot(v, vr) ** 3, rel_tol=1e-14)
        if v > 0:
            F, d1, d2 = fric_vr(PAPER, v, F0, F1, v1, vs, 0.0)
            assert math.isclose(F, F0 + F1 * math.log(v / v1), rel_tol=1e-15, abs_tol=1e-14)
            assert math.isclose(d1, F1 / v, rel_tol=2e-16) and math.isclose(d2, -F1 / v**2, rel_tol=4e-16)

