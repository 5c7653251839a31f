"""The built-in controllers, compiled: ``open-loop``, ``paper``, ``paper-zoh``, ``analysis``, ``ideal``.

Each reproduces its Python reference in :mod:`nanofb.sim._controllers` operation for
operation (``tests/test_sim_kernel_controllers.py`` compares them bit for bit). State rows
start with the law's slots (``LS_*``), parameters with the law's (``LP_*``, :func:`law_params`).

Window filter (``paper``, ``paper-zoh``), after the law's slots:

* parameters ``W_N`` (taps ``N = T/Ts``), ``W_R`` (``r = e^{-gamma Ts}``), ``W_RN`` (``r^N``),
  ``W_GAIN`` (``Ts c/T``), ``W_PSUM`` (``sum r^j``), the loop constants ``W_H, W_PERIOD``
  (root count) and ``W_B, W_Y1, W_LMIN`` (root search), then the ``N`` powers ``r^j``;
* state ``S_XHAT`` (last estimate), ``S_S`` (window sum), ``S_RMAX``, ``S_NU``, ``S_NS`` (most
  roots seen, samples with more than one root, samples), then the ring buffer of the last
  ``N`` measurements.

The sum is updated in O(1), ``S_k = r S_{k-1} + F_k - r^N F_{k-N}``, and re-summed exactly
every ``N`` samples in a fixed order (``j = 0 .. N-1``), per path: its rounding does not depend
on the number of paths (the Python reference used a BLAS matrix-vector product, whose rounding
did, issue 14).
"""

from __future__ import annotations

import math

import numpy as np

from .._params import Design
from ..estimators import PaperWindow, implementations
from ._controllers import loop_unique
from ._jit import njit
from ._kcontrol import (
    LP_A,
    LP_DXHAT0,
    LP_F2,
    LP_K,
    LP_KC,
    N_LAW_P,
    N_LAW_S,
    CompiledController,
    law_control,
    law_params,
    law_rhs,
    law_start,
)
from ._loop import count_constants, nearest_root, root_constants, root_count

__all__ = ["BUILTIN_COMPILED", "OPEN_LOOP", "PAPER", "PAPER_ZOH", "ANALYSIS", "IDEAL"]

W_N, W_R, W_RN, W_GAIN, W_PSUM, W_H, W_PERIOD, W_B, W_Y1, W_LMIN = range(N_LAW_P, N_LAW_P + 10)
W_POW = N_LAW_P + 10
S_XHAT, S_S, S_RMAX, S_NU, S_NS = range(N_LAW_S, N_LAW_S + 5)
S_BUF = N_LAW_S + 5
A_GAMMA = N_LAW_P  # analysis: gamma_ft


# ----------------------------------------------------------------- open loop
def _open_setup(design: Design, *, Ts: float):
    return np.zeros(0), 0


@njit(cache=True, error_model="numpy")
def _open_init(x0, s, prm):
    return 0.0, math.nan


# ------------------------------------------------------ idealized estimators
def _law_setup(design: Design, *, Ts: float, feedforward: bool = True):
    return law_params(design, Ts=Ts, feedforward=feedforward), N_LAW_S


def _analysis_setup(design: Design, *, Ts: float, feedforward: bool = True):
    return np.append(law_params(design, Ts=Ts, feedforward=feedforward), design.controller.gamma_ft), N_LAW_S


@njit(cache=True, error_model="numpy")
def _law_init(x0, s, prm):
    xhat0 = x0 + prm[LP_DXHAT0]
    return law_start(xhat0, s, prm), xhat0


@njit(cache=True, error_model="numpy")
def _ideal_step(k, t, F_m, x, u_prev, s, prm):
    return law_control(t, x, s, prm), x


@njit(cache=True, error_model="numpy")
def _analysis_step(k, t, F_m, x, u_prev, s, prm):
    xhat = x + prm[LP_DXHAT0] * math.exp(-prm[A_GAMMA] * t)
    return law_control(t, xhat, s, prm), xhat


# ------------------------------------------------------------- window filter
def _window_setup(design: Design, *, Ts: float, feedforward: bool = True):
    """Parameters of the window filter: :meth:`nanofb.estimators.PaperWindow.coefficients`, the numbers
    :class:`~nanofb.sim.PaperEstimator` uses too."""
    w = PaperWindow().coefficients(design, Ts=Ts)
    law = law_params(design, Ts=Ts, feedforward=feedforward)
    H, period = count_constants(law[LP_K], law[LP_F2], law[LP_A])
    b, y1, lmin = root_constants(law[LP_K], law[LP_F2], law[LP_A])
    head = [w.N, w.r, w.rN, w.gain, float(w.powers.sum()), H, period, b, y1, lmin]
    return np.concatenate([law, head, w.powers]), S_BUF + w.N


def _window_info(design: Design, *, Ts: float, feedforward: bool = True) -> dict:
    return {"filter_dc_gain": PaperWindow().coefficients(design, Ts=Ts).dc_gain,
            "loop_unique_for_all_inputs": loop_unique(design, feedforward=feedforward)}


def _window_report(state: np.ndarray, params: np.ndarray) -> dict:
    return {"loop_roots_max": state[:, S_RMAX].astype(np.int64),
            "loop_nonunique_fraction": state[:, S_NU] / np.maximum(state[:, S_NS], 1.0)}


@njit(cache=True, error_model="numpy")
def _window_init(x0, s, prm):
    xhat0 = x0 + prm[LP_DXHAT0]
    u0 = law_start(xhat0, s, prm)
    f0 = prm[LP_KC] * (u0 - xhat0)
    N = int(prm[W_N])
    for i in range(N):
        s[S_BUF + i] = f0
    s[S_S] = f0 * prm[W_PSUM]
    s[S_XHAT] = xhat0
    s[S_RMAX] = 1.0
    return u0, xhat0


@njit(cache=True, error_model="numpy")
def window_filter(k, F_m, s, prm):
    """Feed ``F_m`` of sample ``k`` to the window filter and return ``Fhat_k``."""
    N = int(prm[W_N])
    i = k % N
    old = s[S_BUF + i]
    s[S_BUF + i] = F_m
    if i == 0:  # exact re-summation, newest first
        S = 0.0
        for j in range(N):
            m = i - j if i >= j else i - j + N
            S = S + prm[W_POW + j] * s[S_BUF + m]
    else:
        S = prm[W_R] * s[S_S] + F_m - prm[W_RN] * old
    s[S_S] = S
    return prm[W_GAIN] * S


@njit(cache=True, error_model="numpy")
def _count_roots(rhs, s, prm):
    n = root_count(rhs, prm[W_H], prm[W_PERIOD])
    s[S_RMAX] = max(s[S_RMAX], n)
    if n > 1.0:
        s[S_NU] += 1.0
    s[S_NS] += 1.0


@njit(cache=True, error_model="numpy")
def _paper_step(k, t, F_m, x, u_prev, s, prm):
    Fhat = window_filter(k, F_m, s, prm)
    rhs = law_rhs(t, Fhat, s, prm)
    _count_roots(rhs, s, prm)
    xhat = nearest_root(rhs, s[S_XHAT], prm[LP_K], prm[LP_F2], prm[LP_A], prm[W_B], prm[W_Y1], prm[W_LMIN])
    s[S_XHAT] = xhat
    return law_control(t, xhat, s, prm), xhat


@njit(cache=True, error_model="numpy")
def _paper_zoh_step(k, t, F_m, x, u_prev, s, prm):
    Fhat = window_filter(k, F_m, s, prm)
    xhat = u_prev - Fhat / prm[LP_KC]
    _count_roots(law_rhs(t, Fhat, s, prm), s, prm)
    s[S_XHAT] = xhat
    return law_control(t, xhat, s, prm), xhat


OPEN_LOOP = CompiledController(setup=_open_setup, init=_open_init, name="open-loop")
PAPER = CompiledController(setup=_window_setup, init=_window_init, step=_paper_step, report=_window_report,
                           info=_window_info, name="paper")
PAPER_ZOH = CompiledController(setup=_window_setup, init=_window_init, step=_paper_zoh_step,
                               report=_window_report, info=_window_info, name="paper-zoh")
ANALYSIS = CompiledController(setup=_analysis_setup, init=_law_init, step=_analysis_step, name="analysis")
IDEAL = CompiledController(setup=_law_setup, init=_law_init, step=_ideal_step, name="ideal")

#: The compiled built-ins by controller key: the open loop, and the estimators of
#: :data:`nanofb.estimators.ESTIMATOR_ENTRIES` whose compiled version is in this module (a view).
BUILTIN_COMPILED: dict[str, CompiledController] = {
    "open-loop": OPEN_LOOP, **{name: cc for name, (cc, _) in implementations("compiled", __name__).items()}}
