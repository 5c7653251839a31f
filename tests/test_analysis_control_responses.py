"""python-control's time and frequency responses of every returned system against independent references.

Issue 21: ``control.step_response(cl["x", "d_u"])`` of the raw realization returned NaN (the plant
mixes 1 and 1e10). Every system is now balanced by default; here each one's ``step_response``,
``forced_response``, ``frequency_response`` and ``margin`` are compared with references computed
from the *physical* realization (``balanced=False``) by other means: a Radau integration (stiff,
implicit, with the exact Jacobian) for continuous time, the plain recurrence for discrete time,
and ``C (sI - A)^-1 B + D`` by a linear solve at ``s = j w`` or ``z = e^{j w Ts}``.
"""

from __future__ import annotations

import math

import control
import mpmath
import numpy as np
import pytest

from nanofb import PRESETS
from nanofb.analysis import (
    SIGNAL_UNITS,
    closed_loop_system,
    controller_system,
    estimator_system,
    loop_transfer,
    plant_system,
    sampled_plant_system,
)

FEEDBACK = PRESETS["paper-feedback"]
THETA = 0.7
BUILDERS = {
    "plant": lambda **kw: plant_system(FEEDBACK, theta=THETA, **kw),
    "sampled_plant": lambda **kw: sampled_plant_system(FEEDBACK, theta=THETA, **kw),
    **{f"estimator-{e}": (lambda e=e, **kw: estimator_system(FEEDBACK, e, theta=THETA, **kw))
       for e in ("paper", "analysis", "direct", "kalman")},
    **{f"controller-{e}": (lambda e=e, **kw: controller_system(FEEDBACK, e, theta=THETA, **kw))
       for e in ("paper", "analysis", "ideal", "direct", "kalman")},
    **{f"closed_loop-{e}": (lambda e=e, **kw: closed_loop_system(FEEDBACK, e, theta=THETA, **kw))
       for e in ("paper", "analysis", "ideal", "direct", "kalman")},
    **{f"loop-{e}": (lambda e=e, **kw: loop_transfer(FEEDBACK, e, theta=THETA, **kw))
       for e in ("paper", "analysis", "ideal", "direct", "kalman")},
}


@pytest.fixture(scope="module")
def systems():
    return {name: (build(), build(balanced=False)) for name, build in BUILDERS.items()}


def _mats(sys):
    return tuple(np.asarray(M, dtype=float) for M in (sys.A, sys.B, sys.C, sys.D))


def _freq_reference(raw, omega):
    A, B, C, D = _mats(raw)
    n = A.shape[0]
    out = np.empty((C.shape[0], B.shape[1], omega.size), dtype=complex)
    for k, w in enumerate(omega):
        s = np.exp(1j * w * raw.dt) if raw.isdtime(strict=True) else 1j * w
        out[:, :, k] = D + (C @ np.linalg.solve(s * np.eye(n) - A, B) if n else 0.0)
    return out


def _time_reference(raw, t, j, ramp=False):
    """Response at ``t`` to a unit step (or the ramp ``u = t``) on input ``j`` of the physical system.

    Continuous: the matrix exponential of the augmented raw matrix at each ``t_k`` on its own, in
    40-digit arithmetic (mpmath): double precision loses up to 1e-6 here (the plant's 1e10 rate
    over seconds), which is why python-control's responses of the raw realization overflowed.
    Discrete: the recurrence.
    """
    A, B, C, D = _mats(raw)
    n = A.shape[0]
    b, d = B[:, j], D[:, j]
    if raw.isdtime(strict=True):
        x = np.zeros(n)
        y = np.empty((C.shape[0], t.size))
        for k in range(t.size):
            u = t[k] if ramp else 1.0
            y[:, k] = C @ x + d * u
            x = A @ x + b * u
        return y
    if n == 0:
        return np.outer(d, t if ramp else np.ones_like(t))
    with mpmath.workdps(40):
        M = mpmath.zeros(n + 2, n + 2)  # state, then u, then du/dt (ramp: u = t)
        for r in range(n):
            for c in range(n):
                M[r, c] = A[r, c]
            M[r, n] = b[r]
        M[n, n + 1] = 1
        z0 = mpmath.matrix([0] * n + ([0, 1] if ramp else [1, 0]))
        out = np.empty((C.shape[0], t.size))
        for k, tk in enumerate(t):
            z = mpmath.expm(M * mpmath.mpf(float(tk))) * z0
            x = np.array([float(z[i]) for i in range(n)])
            out[:, k] = C @ x + d * float(z[n])
    return out


def _close(a, b, rtol):
    scale = max(float(np.max(np.abs(b))), 1e-300)
    np.testing.assert_allclose(a, b, rtol=0, atol=rtol * scale)


def test_balancing_is_an_exact_similarity_with_documented_scale_and_units(systems):
    for name, (bal, raw) in systems.items():
        assert bal.input_labels == raw.input_labels and bal.output_labels == raw.output_labels, name
        assert bal.state_labels == raw.state_labels and bal.dt == raw.dt, name
        T = np.diag(bal.state_scale)  # physical state = state_scale * balanced state
        Ab, Bb, Cb, Db = _mats(bal)
        Ar, Br, Cr, Dr = _mats(raw)
        np.testing.assert_allclose(T @ Ab, Ar @ T, rtol=1e-13, atol=1e-13 * np.abs(Ar @ T).max(initial=0))
        np.testing.assert_allclose(T @ Bb, Br, rtol=1e-15, atol=0)
        np.testing.assert_allclose(Cb, Cr @ T, rtol=1e-15, atol=0)
        assert np.array_equal(Db, Dr)
        assert np.all(np.log2(bal.state_scale) == np.round(np.log2(bal.state_scale)))  # powers of two
        for signal in bal.input_labels + bal.output_labels:
            assert bal.units[signal] == SIGNAL_UNITS[signal], (name, signal)


def test_state_names_never_collide_with_signal_names(systems):
    signals = set(SIGNAL_UNITS)
    for e in ("direct", "kalman"):
        est = systems[f"estimator-{e}"][0]
        assert est.state_labels == [f"z[{i}]" for i in range(est.nstates)]
        assert not {s.split("[")[0] for s in est.state_labels} & (signals | set(est.input_labels))
        cl = systems[f"closed_loop-{e}"][0]
        assert all(s.startswith(("plant_", "controller_")) for s in cl.state_labels)
        own = [s for s in cl.state_labels if s.startswith("controller_z[")]
        assert len(own) == est.nstates


@pytest.mark.parametrize("name", sorted(BUILDERS))
def test_frequency_response_matches_the_resolvent(systems, name):
    bal, raw = systems[name]
    top = math.pi / bal.dt if bal.isdtime(strict=True) else 1e10
    omega = np.logspace(-3, math.log10(top) - 1e-9, 60)
    ref = _freq_reference(raw, omega)
    resp = control.frequency_response(bal, omega, squeeze=False)
    got = resp.magnitude * np.exp(1j * resp.phase)
    for i in range(ref.shape[0]):
        for j in range(ref.shape[1]):
            _close(got[i, j], ref[i, j], 1e-6)


@pytest.mark.parametrize("name", sorted(BUILDERS))
def test_step_and_forced_responses_match_the_reference(systems, name):
    bal, raw = systems[name]
    if bal.isdtime(strict=True):
        t, idx = np.arange(400) * bal.dt, slice(None)
    else:
        t, idx = np.linspace(0.0, 2.0, 401), [1, 2, 5, 20, 100, 250, 400]
    step = control.step_response(bal, T=t, squeeze=False)
    assert np.all(np.isfinite(step.outputs)), name
    for j in range(bal.ninputs):
        # python-control's hold recurrence over 400 samples against the exact exponential: 2e-6
        _close(step.outputs[:, j, idx], _time_reference(raw, t[idx], j), 2e-6)
        u = np.zeros((bal.ninputs, t.size))
        u[j] = t
        forced = control.forced_response(bal, T=t, U=u)
        _close(np.atleast_2d(forced.outputs)[:, idx], _time_reference(raw, t[idx], j, ramp=True), 2e-6)


def test_readme_step_response_is_finite_and_equals_the_reference():
    """The README's ``control.step_response(cl["x", "d_u"])`` (paper estimator, default time grid)."""
    cl = closed_loop_system(FEEDBACK, "paper")
    sys = cl["x", "d_u"]
    r = control.step_response(sys)
    assert np.all(np.isfinite(r.outputs)) and r.outputs.size > 100
    raw = closed_loop_system(FEEDBACK, "paper", balanced=False)["x", "d_u"]
    idx = np.unique(np.linspace(0, r.time.size - 1, 8).round().astype(int))
    ref = _time_reference(raw, r.time[idx], 0)[0]
    _close(r.outputs[idx], ref, 2e-6)
    assert r.outputs[-1] == pytest.approx(ref[-1], rel=2e-6)
    assert 0.05 < r.outputs[-1] < 0.06  # the 0.055 (t = 34.6 s): settling, not overflowing


# (direct: its sampled loop crosses only at DC, where the integrator's pole z = 1 sits)
@pytest.mark.parametrize("estimator", ["ideal", "analysis", "kalman"])
def test_margins_sit_where_the_reference_loop_crosses(systems, estimator):
    bal, raw = systems[f"loop-{estimator}"]
    gm, pm, wcg, wcp = control.margin(bal)
    checked = 0
    if math.isfinite(wcp) and wcp > 0:
        L = _freq_reference(raw, np.array([wcp]))[0, 0, 0]
        assert abs(L) == pytest.approx(1.0, rel=1e-6)
        wrapped = ((np.degrees(np.angle(L)) + 180.0 - pm + 180.0) % 360.0) - 180.0
        assert wrapped == pytest.approx(0.0, abs=1e-5)
        checked += 1
    if math.isfinite(wcg) and wcg > 0 and math.isfinite(gm):
        L = _freq_reference(raw, np.array([wcg]))[0, 0, 0]
        assert abs(L.imag) <= 1e-3 * abs(L) and L.real < 0  # margin() interpolates its crossings
        assert 1.0 / abs(L) == pytest.approx(gm, rel=1e-3)
        checked += 1
    assert checked, (gm, pm, wcg, wcp)


@pytest.mark.parametrize("estimator", ["direct", "kalman"])
def test_sampled_loop_transfer_agrees_with_the_closed_loop(systems, estimator):
    """``1 + L`` vanishes exactly at the closed loop's poles: det(I - A_L) ... via the return difference."""
    L = systems[f"loop-{estimator}"][1]
    cl = systems[f"closed_loop-{estimator}"][1]
    assert L.isdtime(strict=True) and L.dt == FEEDBACK.controller.sample_period
    poles = np.linalg.eigvals(np.asarray(control.feedback(L, 1, sign=-1).A))
    np.testing.assert_allclose(np.sort_complex(poles), np.sort_complex(np.linalg.eigvals(np.asarray(cl.A))),
                               rtol=1e-7, atol=1e-9)
    h = control.nyquist_response(systems[f"loop-{estimator}"][0])
    assert np.all(np.isfinite(h.response))
