"""The causal estimators ``direct`` and ``kalman``, compiled, with the paper's law.

Each reproduces its Python reference (:mod:`nanofb.sim._estimators_py`, whose arithmetic is
:meth:`nanofb.estimators.DirectCoefficients.update` and
:meth:`nanofb.estimators.KalmanCoefficients.update`) operation for operation, from the same
coefficient arrays; ``tests/test_sim_kernel_controllers.py`` compares them bit for bit. Both
read only the held control ``u_{k-1}`` and the measurement ``F_m,k``, never the true position.
Parameters start with the law's (``LP_*``, :func:`~nanofb.sim._kcontrol.law_params`, which takes
the ``feedforward`` option), state rows with the law's slots (``LS_*``).

``direct`` (option ``tau`` [s]): parameters ``D_BETA`` (``e^{-Ts/tau}``, 0 without low-pass),
``D_KC``, ``D_VS``; state ``D_D``, the filter state ``d = xhat - x*``.

``kalman`` (options of :class:`~nanofb.estimators.Kalman`): parameters ``K_N`` (states ``n``, 3
or 4), ``K_KC``, ``K_FMEAN``, ``K_F2``, ``K_A``, ``K_VS``, ``K_TS``, then ``Phi`` (``n x n``, row
major), ``Gamma``, ``Ramp``, ``L`` (``n`` each); state: the filter state ``z = (e, w, s[, d])``,
then ``n`` scratch slots for the prediction.
"""

from __future__ import annotations

import math

import numpy as np

from .._params import Design
from ..estimators import Direct, Kalman, implementations
from ._jit import njit
from ._kcontrol import LP_DXHAT0, N_LAW_P, N_LAW_S, CompiledController, law_control, law_params, law_start

__all__ = ["ESTIMATOR_COMPILED", "DIRECT", "KALMAN", "direct_params", "kalman_params"]

D_BETA, D_KC, D_VS = range(N_LAW_P, N_LAW_P + 3)
D_D = N_LAW_S
K_N, K_KC, K_FMEAN, K_F2, K_A, K_VS, K_TS = range(N_LAW_P, N_LAW_P + 7)
K_PHI = N_LAW_P + 7
K_Z = N_LAW_S


# ------------------------------------------------------------------ direct
def direct_params(design: Design, *, Ts: float, tau: float | None = None, feedforward: bool = True):
    """``setup`` of the compiled ``direct``: the numbers of :class:`~nanofb.estimators.Direct`."""
    coef = Direct(tau=tau).coefficients(design, Ts=Ts)
    mine = [coef.beta, coef.k_c, coef.v_star]
    return np.concatenate([law_params(design, Ts=Ts, feedforward=feedforward), mine]), N_LAW_S + 1


@njit(cache=True, error_model="numpy")
def _direct_init(x0, s, prm):
    xhat0 = x0 + prm[LP_DXHAT0]
    s[D_D] = xhat0  # x*(0) = 0
    return law_start(xhat0, s, prm), xhat0


@njit(cache=True, error_model="numpy")
def _direct_step(k, t, F_m, x, u_prev, s, prm):
    y = u_prev - F_m / prm[D_KC]
    xs = prm[D_VS] * t
    beta = prm[D_BETA]
    if beta == 0.0:
        s[D_D] = y - xs
        xhat = y
    else:
        d = beta * s[D_D] + (1.0 - beta) * (y - xs)
        s[D_D] = d
        xhat = xs + d
    return law_control(t, xhat, s, prm), xhat


# ------------------------------------------------------------------ kalman
def kalman_params(design: Design, *, Ts: float, feedforward: bool = True, **kalman):
    """``setup`` of the compiled ``kalman``: the numbers of :class:`~nanofb.estimators.Kalman` (options)."""
    coef = Kalman(**kalman).coefficients(design, Ts=Ts)
    n = coef.n_states
    head = [float(n), coef.k_c, coef.F_mean, coef.F_f2, coef.a, coef.v_star, coef.Ts]
    arrays = [np.ascontiguousarray(coef.Phi, dtype=float).ravel(), coef.Gamma, coef.Ramp, coef.L]
    law = law_params(design, Ts=Ts, feedforward=feedforward)
    return np.concatenate([law, head, *arrays]), N_LAW_S + 2 * n


@njit(cache=True, error_model="numpy")
def _kalman_init(x0, s, prm):
    xhat0 = x0 + prm[LP_DXHAT0]
    s[K_Z] = xhat0  # (xhat0, 0, 0[, 0])
    return law_start(xhat0, s, prm), xhat0


@njit(cache=True, error_model="numpy")
def _kalman_step(k, t, F_m, x, u_prev, s, prm):
    n = int(prm[K_N])
    kc, Fmean, F2, a, vs, Ts = prm[K_KC], prm[K_FMEAN], prm[K_F2], prm[K_A], prm[K_VS], prm[K_TS]
    gam, ramp, gain = K_PHI + n * n, K_PHI + n * n + n, K_PHI + n * n + 2 * n
    zp = K_Z + n  # scratch: the prediction
    y = u_prev - F_m / kc
    vT = vs * Ts
    xs = vs * t
    xs_prev = xs - vT
    ph = (2.0 * math.pi / a) * (xs_prev + s[K_Z])
    sn, cs = math.sin(ph), math.cos(ph)
    f0 = kc * (u_prev - xs_prev) - Fmean - F2 * sn
    f1 = -(kc + (2.0 * math.pi / a) * F2 * cs) * vs
    for i in range(n):
        pz = prm[K_PHI + i * n] * s[K_Z]
        for j in range(1, n):
            pz = pz + prm[K_PHI + i * n + j] * s[K_Z + j]
        s[zp + i] = pz + prm[gam + i] * f0 + prm[ramp + i] * f1
    innov = (y - xs + 0.5 * vT) - s[zp + 2] / Ts
    for i in range(n):
        s[K_Z + i] = s[zp + i] + prm[gain + i] * innov
    xhat = xs + s[K_Z]
    return law_control(t, xhat, s, prm), xhat


DIRECT = CompiledController(setup=direct_params, init=_direct_init, step=_direct_step, name="direct")
KALMAN = CompiledController(setup=kalman_params, init=_kalman_init, step=_kalman_step, name="kalman")

#: The compiled estimator controllers by key: the entries of
#: :data:`nanofb.estimators.ESTIMATOR_ENTRIES` whose compiled version is in this module (a view).
ESTIMATOR_COMPILED: dict[str, CompiledController] = {
    name: cc for name, (cc, _) in implementations("compiled", __name__).items()}
