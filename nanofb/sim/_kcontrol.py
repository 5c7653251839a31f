"""Controllers compiled into the kernel (the fast path): the interface and the paper's law.

A :class:`CompiledController` is three small pieces:

``setup(design, *, Ts, **options) -> (params, n_state)``
    Python, once per run: a float64 parameter array shared by all paths (read only in the
    kernel) and the width of the per-path state row. ``options`` are the controller's keyword
    options (:func:`nanofb.sim.controller_factory`), e.g. ``feedforward`` for the law.
``init(x0, state, params) -> (u0, xhat0)``
    ``numba.njit``, once per path: fill the path's state row (float64, ``n_state`` long,
    zero on entry) and return the initial control and estimate.
``step(k, t, F_m, x, u_prev, state, params) -> (u, xhat)``
    ``numba.njit``, at every sample ``t_k = k Ts`` (``k >= 1``): the measurement
    ``F_m = (1/Ts) int k_c,true (u - x) dt + eta_k`` of the interval just ended, the true
    position ``x(t_k)`` (for idealized estimators only), and the control ``u_prev`` held over
    that interval; return the control held until ``t_{k+1}`` and the estimate (NaN if none).

The kernel (:mod:`nanofb.sim._closed_loop`) receives ``init`` and ``step`` as first-class
function values of the fixed signatures :data:`INIT_SIG` and :data:`STEP_SIG`, so one cached
compilation of the kernel serves every controller, built in or yours: a new controller costs
only the compilation of its own two functions (numba caches them too if they are defined with
``cache=True`` in a file). ``report(state, params)`` (Python, optional) turns the final state
rows into per-path diagnostics; ``info(design, *, Ts, **options)`` (optional) adds run attributes.

The paper's law (``Real-time feedback control`` with nominal parameters and the trapezoidal
integral) is provided as njit helpers over the first :data:`N_LAW_P` parameters
(:func:`law_params`) and the first :data:`N_LAW_S` state slots, so an estimator combined with it
is one step function (see ``docs/simulator.md``, "Compiled controllers").
"""

from __future__ import annotations

import inspect
import math
import re
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numba import types
from numba.core.registry import CPUDispatcher

from .._params import Design, DesignError
from ._jit import njit

__all__ = [
    "CompiledController",
    "STEP_SIG",
    "INIT_SIG",
    "law_params",
    "law_start",
    "law_control",
    "law_rhs",
    "N_LAW_P",
    "N_LAW_S",
]

_f8, _i8, _row = types.float64, types.int64, types.float64[::1]
#: ``step(k, t, F_m, x, u_prev, state, params) -> (u, xhat)``
STEP_SIG = types.UniTuple(_f8, 2)(_i8, _f8, _f8, _f8, _f8, _row, _row)
#: ``init(x0, state, params) -> (u0, xhat0)``
INIT_SIG = types.UniTuple(_f8, 2)(_f8, _row, _row)
STEP_TYPE = types.FunctionType(STEP_SIG)
INIT_TYPE = types.FunctionType(INIT_SIG)

# paper law: parameter slots (law_params) and state slots
LP_KC, LP_KX, LP_KI, LP_F2, LP_A, LP_VS, LP_FMEAN, LP_TS, LP_DXHAT0, LP_K = range(10)
N_LAW_P = 10
LS_Q, LS_EPREV = 0, 1
N_LAW_S = 2

_ANSI = re.compile(r"\x1b\[[0-9;]*m")


def law_params(design: Design, *, Ts: float, feedforward: bool = True) -> np.ndarray:
    """Parameters of the paper's law (slots ``LP_*``, nominal plant), as in :class:`~nanofb.sim.PaperLaw`.

    ``LP_K = k_c + k_x + k_I Ts/2`` is the slope of the estimator/law loop equation
    (:func:`law_rhs`); ``LP_DXHAT0`` the initial estimation error; ``LP_F2`` the amplitude of
    the lattice feed-forward, ``F_f2``, or 0 with ``feedforward=False``.
    """
    if not isinstance(feedforward, bool):
        raise DesignError("controller.feedforward", f"must be true or false, got {feedforward!r}")
    p, c = design.plant, design.controller
    out = np.zeros(N_LAW_P)
    out[LP_KC], out[LP_KX], out[LP_KI], out[LP_A] = p.k_c, c.k_x, c.k_I, p.a
    out[LP_F2] = p.F_f2 if feedforward else 0.0
    out[LP_VS], out[LP_TS], out[LP_DXHAT0] = design.motion.v_star, Ts, design.initial.dxhat0
    out[LP_FMEAN] = p.F_f0 + p.F_f1 * math.log(design.motion.v_star / p.v_1)
    out[LP_K] = p.k_c + c.k_x + 0.5 * Ts * c.k_I
    return out


@njit(cache=True, error_model="numpy")
def _law_u(t, xhat, e, q, prm):
    lattice = prm[LP_F2] * math.sin(2.0 * math.pi * xhat / prm[LP_A])
    return prm[LP_VS] * t + (prm[LP_FMEAN] + lattice - prm[LP_KX] * e - prm[LP_KI] * q) / prm[LP_KC]


@njit(cache=True, error_model="numpy")
def law_start(xhat0, s, prm):
    """Initial control for the estimate ``xhat0`` (integral state 0); sets the law's state slots."""
    s[LS_Q] = 0.0
    s[LS_EPREV] = xhat0
    return _law_u(0.0, xhat0, xhat0, 0.0, prm)


@njit(cache=True, error_model="numpy")
def law_control(t, xhat, s, prm):
    """Control ``u_k`` for the estimate ``xhat_k`` at ``t_k``; advances the trapezoidal integral."""
    e = xhat - prm[LP_VS] * t
    q = s[LS_Q] + 0.5 * prm[LP_TS] * (s[LS_EPREV] + e)
    s[LS_Q] = q
    s[LS_EPREV] = e
    return _law_u(t, xhat, e, q, prm)


@njit(cache=True, error_model="numpy")
def law_rhs(t, Fhat, s, prm):
    """Right side of the loop equation ``K xhat - F_ff sin(2 pi xhat/a) = rhs`` (before the law's update)."""
    K, kI = prm[LP_K], prm[LP_KI]
    return K * prm[LP_VS] * t + prm[LP_FMEAN] - kI * (s[LS_Q] + 0.5 * prm[LP_TS] * s[LS_EPREV]) - Fhat


def _numba_message(err: Exception) -> str:
    lines = [ln.strip() for ln in _ANSI.sub("", str(err)).splitlines() if ln.strip()]
    lines = [ln for ln in lines if not ln.startswith("Failed in nopython mode")]
    return lines[0] if lines else type(err).__name__


def _check_function(name: str, what: str, fn, sig, args: str) -> None:
    if not isinstance(fn, CPUDispatcher):
        raise TypeError(f"compiled controller {name!r}: {what} must be a numba.njit function {what}({args}), "
                        f"got {type(fn).__name__}")
    n = len(inspect.signature(fn.py_func).parameters)
    if n != len(sig.args):
        raise TypeError(f"compiled controller {name!r}: {what} takes {n} arguments, needs {len(sig.args)}: "
                        f"{what}({args})")


@dataclass(frozen=True)
class CompiledController:
    """A sampled-data controller that runs inside the numba kernel.

    Parameters
    ----------
    setup : callable
        ``setup(design, *, Ts, **options) -> (params, n_state)``: float64 parameter array and
        state width; keyword options as the controller takes them (unknown ones: ``TypeError``).
    init : numba.njit function
        ``init(x0, state, params) -> (u0, xhat0)``, once per path.
    step : numba.njit function or None
        ``step(k, t, F_m, x, u_prev, state, params) -> (u, xhat)``, every sample. ``None`` is
        the open loop: ``u`` is the exact ramp ``v* t``, no sampling.
    report : callable or None
        ``report(state, params) -> {name: array (n_paths,)}``: per-path diagnostics.
    info : callable or None
        ``info(design, *, Ts, **options) -> dict``: run attributes.
    name : str
        Shown in the progress bar and stored as the ``controller`` attribute when the
        controller is passed to :func:`simulate` directly (a registered one uses its key).
    """

    setup: Callable[..., tuple[np.ndarray, int]]
    init: CPUDispatcher
    step: CPUDispatcher | None = None
    report: Callable[[np.ndarray, np.ndarray], dict] | None = None
    info: Callable[..., dict] | None = None
    name: str = "compiled"

    def __post_init__(self):
        if not callable(self.setup):
            raise TypeError(f"compiled controller {self.name!r}: setup must be callable setup(design, *, Ts)")
        _check_function(self.name, "init", self.init, INIT_SIG, "x0, state, params")
        if self.step is not None:
            _check_function(self.name, "step", self.step, STEP_SIG, "k, t, F_m, x, u_prev, state, params")
        for key in ("report", "info"):
            if getattr(self, key) is not None and not callable(getattr(self, key)):
                raise TypeError(f"compiled controller {self.name!r}: {key} must be callable or None")

    def compile(self) -> None:
        """Compile ``init`` and ``step`` for their signatures (TypeError if they do not fit)."""
        for what, fn, sig, ret in (("init", self.init, INIT_SIG, "(u0, xhat0)"),
                                   ("step", self.step, STEP_SIG, "(u, xhat)")):
            if fn is None or sig.args in fn.overloads:
                continue
            try:
                fn.compile(sig)
            except Exception as err:  # numba's TypingError and signature errors: one line for the user
                raise TypeError(f"compiled controller {self.name!r}: {what} does not compile for "
                                f"{sig.args} -> {ret} (float64 pair): {_numba_message(err)}") from None

    def make(self, design: Design, *, Ts: float, **options) -> tuple[np.ndarray, int]:
        """Call ``setup`` (with the controller's ``options``) and check what it returns."""
        out = self.setup(design, Ts=Ts, **options)
        if not (isinstance(out, tuple) and len(out) == 2):
            raise TypeError(f"compiled controller {self.name!r}: setup must return (params, n_state)")
        params, n_state = out
        params = np.ascontiguousarray(params, dtype=np.float64)
        if params.ndim != 1:
            raise TypeError(f"compiled controller {self.name!r}: params must be one-dimensional")
        if isinstance(n_state, bool) or not isinstance(n_state, int | np.integer) or n_state < 0:
            raise TypeError(f"compiled controller {self.name!r}: n_state must be a non-negative integer, "
                            f"got {n_state!r}")
        return params, int(n_state)
