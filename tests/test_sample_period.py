"""One rule for "Ts if given, else the design's sample period" and one noise-free copy of a plant.

``nanofb._params.resolve_Ts`` is the rule; in :mod:`nanofb.analysis` ``Ts=None`` means the design's
period in every ``sampled_*`` system and continuous time is a separate function (``law_system``).
"""

from dataclasses import replace

import pytest

from nanofb import PRESETS
from nanofb._params import resolve_Ts
from nanofb.analysis import law_system, sampled_law_system, sampled_plant_system

FEEDBACK = PRESETS["paper-feedback"]  # T = 0.1 s, Ts unset: T/100
FAST = PRESETS["weak-noise-fast"]  # Ts = 5e-5 s


def test_resolve_Ts_is_the_argument_else_the_designs_period():
    assert resolve_Ts(FEEDBACK) == 0.1 / 100 and FEEDBACK.controller.Ts is None
    assert resolve_Ts(FAST) == 5e-5 == resolve_Ts(FAST, None)
    assert resolve_Ts(FAST, 1e-3) == 1e-3 and type(resolve_Ts(FAST, 1)) is float


def test_noise_free_copy_keeps_everything_but_the_noise():
    p = FEEDBACK.plant
    q = p.noise_free()
    assert (q.D_xi, q.D_eta) == (0.0, 0.0) and (p.D_xi, p.D_eta) == (0.01, 1e-4)
    assert replace(q, D_xi=p.D_xi, D_eta=p.D_eta) == p


def test_law_is_continuous_and_the_sampled_law_uses_the_designs_period():
    c, k_c = FAST.controller, FAST.plant.k_c
    slope = -c.k_x / k_c  # theta = pi/2: the lattice term 2 pi F_f2 cos(theta)/a vanishes
    theta = 1.5707963267948966
    law = law_system(FAST, theta=theta)
    assert law.isctime(strict=True) and float(law.C[0, 0]) == -c.k_I / k_c
    assert float(law.D[0, 0]) == pytest.approx(slope, rel=1e-12, abs=1e-12)
    sampled = sampled_law_system(FAST, theta=theta)
    assert sampled.dt == 5e-5 and float(sampled.B[0, 0]) == 5e-5
    assert float(sampled.D[0, 0]) == pytest.approx(slope - 0.5 * 5e-5 * c.k_I / k_c, rel=1e-12, abs=1e-12)
    assert sampled_law_system(FAST, theta=theta, Ts=1e-3).dt == 1e-3
    assert sampled_plant_system(FEEDBACK).dt == 1e-3 == sampled_law_system(FEEDBACK).dt
    with pytest.raises(TypeError):
        law_system(FAST, Ts=1e-3)  # continuous time has no sample period
