"""One entry per estimator: every implementation registered once, the old tables views of it, all agreeing."""

import math

import numpy as np
import pytest

import nanofb.analysis as analysis
import nanofb.estimators as estimators
import nanofb.report as report
from nanofb import PRESETS
from nanofb.estimators import ESTIMATOR_ENTRIES, LINEAR_MODEL, EstimatorEntry, PaperWindow, register_estimator
from nanofb.sim import CONTROLLERS, simulate
from nanofb.sim._controllers import PYTHON_CONTROLLERS
from nanofb.sim._kbuiltins import A_GAMMA, BUILTIN_COMPILED, W_GAIN, W_N, W_POW
from nanofb.sim._kestimators import D_BETA, ESTIMATOR_COMPILED, K_N, K_PHI
from nanofb.sim._registry import ESTIMATOR_CONTROLLERS, controller_factory

WN = PRESETS["weak-noise"]
TS = WN.controller.sample_period


def test_the_tables_are_views_of_the_entries():
    names = list(ESTIMATOR_ENTRIES)
    assert list(CONTROLLERS) == ["open-loop", *names]
    assert list({**PYTHON_CONTROLLERS, **ESTIMATOR_CONTROLLERS}) == ["open-loop", *names]
    assert list({**BUILTIN_COMPILED, **ESTIMATOR_COMPILED}) == ["open-loop", *names]
    assert list(analysis.ESTIMATOR_SYSTEMS) == [n for n, e in ESTIMATOR_ENTRIES.items() if e.system]
    assert estimators.ESTIMATORS == {n: e.choice for n, e in ESTIMATOR_ENTRIES.items()
                                     if e.choice is not None and not e.choice_options}
    assert report.ESTIMATORS == tuple(n for n, e in ESTIMATOR_ENTRIES.items() if e.in_report)
    for name, e in ESTIMATOR_ENTRIES.items():
        entry = CONTROLLERS[name]
        assert entry.compiled is not None and entry.compiled.name == name and entry.python is not None
        assert (e.choice is None) == (name == "analysis")
        if e.choice is not None:
            assert e.make_choice().realizable == e.realizable


def test_an_estimator_is_registered_once_and_checked():
    with pytest.raises(ValueError, match="already registered"):
        register_estimator(ESTIMATOR_ENTRIES["paper"])
    with pytest.raises(ValueError, match="module:attribute"):
        EstimatorEntry("x", "x", None, python="nanofb.sim._controllers", compiled="a:b")
    with pytest.raises(ValueError, match="needs a choice"):
        EstimatorEntry("x", "x", None, python="a:b", compiled="a:b", system=LINEAR_MODEL)


@pytest.mark.parametrize("name", list(ESTIMATOR_ENTRIES))
def test_python_reference_and_compiled_agree(name):
    kw = dict(controller=name, t_end=10 * TS, n_paths=2, seed=5, progress=False)
    py = simulate(WN, **kw, controller_impl="python")
    cc = simulate(WN, **kw, controller_impl="compiled")
    assert py.ds.attrs["controller_impl"] == "python" and cc.ds.attrs["controller_impl"] == "compiled"
    for var in ("x", "v", "u", "xhat"):
        np.testing.assert_array_equal(py.ds[var].values, cc.ds[var].values)


@pytest.mark.parametrize("rule", ["solve", "zoh"])
def test_window_linear_model_is_the_compiled_filter(rule):
    """``eh_k = du - gain sum_j r^j D_{k-j}``: the model's taps are the kernel's ``gain r^j``."""
    name = "paper" if rule == "solve" else "paper-zoh"
    params, _ = CONTROLLERS[name].compiled.make(WN, Ts=TS)
    N = int(params[W_N])
    gain, powers = params[W_GAIN], params[W_POW:W_POW + N]
    assert N == round(WN.controller.T / TS)
    assert gain * powers.sum() == pytest.approx(-math.expm1(-WN.controller.gamma_ft * WN.controller.T)
                                                / (WN.controller.gamma_ft * WN.controller.T), rel=1e-12)
    lm = ESTIMATOR_ENTRIES[name].make_choice().linear_model(WN, Ts=TS)
    np.testing.assert_array_equal(lm.C[0], -gain * powers[1:])
    assert lm.D[0, 0] == gain and lm.D[0, 1] == (-gain if rule == "solve" else 1.0 - gain)
    assert PaperWindow(rule=rule).coefficients(WN, Ts=TS).dc_gain == gain * powers.sum()


def test_direct_and_kalman_linear_models_are_the_compiled_matrices():
    tau = 20 * TS
    params, _ = controller_factory("direct", tau=tau).compiled_setup(WN, Ts=TS)
    lm = estimators.Direct(tau=tau).linear_model(WN, Ts=TS)
    assert params[D_BETA] == math.exp(-TS / tau) and lm.A[0, 0] == params[D_BETA]
    params, _ = CONTROLLERS["kalman"].compiled_setup(WN, Ts=TS)
    n = int(params[K_N])
    Phi = params[K_PHI:K_PHI + n * n].reshape(n, n)
    Gamma, Ramp, L = (params[K_PHI + n * n + i * n:K_PHI + n * n + (i + 1) * n] for i in range(3))
    lm = estimators.Kalman().linear_model(WN, Ts=TS, theta=0.0)
    p = WN.plant
    H = np.zeros(n)
    H[2] = 1.0 / TS
    Ap = Phi.copy()
    Ap[:, 0] += Gamma * (-p.F_f2 * 2 * math.pi / p.a)  # d f0 / d eh at theta = 0 (sin 0 = 0: no f1 term)
    IL = np.eye(n) - np.outer(L, H)
    np.testing.assert_allclose(lm.A, IL @ Ap, rtol=1e-12, atol=0)
    np.testing.assert_allclose(lm.B[:, 0], L, rtol=0, atol=0)
    np.testing.assert_allclose(lm.B[:, 1], IL @ (Gamma * p.k_c), rtol=1e-12)
    assert Ramp.shape == (n,)


def test_idealizations_python_control_models_are_the_compiled_ones():
    params, _ = CONTROLLERS["analysis"].compiled.make(WN, Ts=TS)
    sys_a = analysis.ESTIMATOR_SYSTEMS["analysis"](WN, theta=0.0, pade_order=2)
    assert np.asarray(sys_a.A)[0, 0] == -params[A_GAMMA] == -WN.controller.gamma_ft
    sys_i = analysis.ESTIMATOR_SYSTEMS["ideal"](WN, theta=0.0, pade_order=2)
    assert sys_i.nstates == 0 and np.asarray(sys_i.D)[0, 0] == 1.0
    assert list(estimators.Ideal().linear_model(WN, Ts=TS).D[0]) == [0.0, 0.0, 0.0, 1.0]
