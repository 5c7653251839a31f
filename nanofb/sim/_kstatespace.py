"""A user's linear controller, a discrete python-control ``StateSpace``, compiled into the kernel.

``simulate(design, controller=sys)`` with ``sys`` a discrete ``control.StateSpace`` runs it inside
the numba kernel through one generic compiled controller fed with its matrices (no numba code
written by the user). Convention (the one :func:`nanofb.export.load_statespace` writes):

* inputs, in this order: the measured force ``F_m,k`` [nN] of the interval just ended and the
  reference ``x*_k = v* t_k`` [nm]; output: the command ``u_k`` [nm], held until ``t_{k+1}``;
* ``u_k = C z_k + D w_k``, ``z_{k+1} = A z_k + B w_k``, ``w_k = (F_m,k, x*_k)``, from ``k = 1``;
* ``z_1 = x0`` (default 0) is the state when the first measurement arrives and ``u_0 = u0``
  (default 0 nm) the command held before it (:func:`statespace_controller` sets both);
* ``sys.dt`` must equal the run's sample period ``Ts`` (relative 1e-9).

Parameters (float64): ``SS_N`` (states), ``SS_VS`` (``v*``), ``SS_U0``, then ``A`` (row major),
``B`` (``n x 2``), ``C`` (``n``), ``D`` (2), ``x0`` (``n``). State row: ``z``, then ``n``
scratch slots. The estimate ``xhat`` it reports is NaN (a user's controller has none).
"""

from __future__ import annotations

import functools
import math
import sys
from typing import Any

import numpy as np

from .._params import Design, DesignError
from ._jit import njit
from ._kcontrol import CompiledController

__all__ = ["statespace_controller", "as_compiled_statespace"]

SS_N, SS_VS, SS_U0, SS_DT = 0, 1, 2, 3
SS_A = 4


def _matrices(sys_: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """``A, B, C, D, dt`` of a discrete ``StateSpace`` with 2 inputs and 1 output (``DesignError`` if not)."""
    dt = sys_.dt
    if dt is None or dt is True or isinstance(dt, bool) or not dt or not isinstance(dt, int | float):
        raise DesignError("controller", f"the StateSpace controller must be discrete with a numeric dt equal "
                          f"to Ts (got dt = {dt!r}; continuous systems cannot run sampled)")
    A, B, C, D = (np.asarray(getattr(sys_, k), dtype=float) for k in ("A", "B", "C", "D"))
    if B.shape[1] != 2 or C.shape[0] != 1:
        raise DesignError("controller", f"the StateSpace controller needs 2 inputs (F_m [nN], x* [nm]) and "
                          f"1 output (u [nm]), got {B.shape[1]} input(s) and {C.shape[0]} output(s)")
    for name, M in (("A", A), ("B", B), ("C", C), ("D", D)):
        if not np.all(np.isfinite(M)):
            raise DesignError("controller",
                              f"the StateSpace controller's {name} matrix has non-finite entries")
    return A, B, C, D, float(dt)


def statespace_controller(sys_: Any, *, x0: Any = None, u0: float = 0.0, name: str | None = None
                          ) -> CompiledController:
    """A discrete ``control.StateSpace`` as a :class:`CompiledController` (runs inside the kernel).

    Parameters
    ----------
    sys_ : control.StateSpace
        Discrete (``dt`` = the run's ``Ts``), inputs ``(F_m [nN], x* [nm])``, output ``u [nm]``.
    x0 : array_like or None
        State when the first measurement arrives (default zeros).
    u0 : float
        Command [nm] held before the first sample (default 0).
    name : str or None
        The run's ``controller`` attribute (default ``statespace(n=...)``).

    Returns
    -------
    CompiledController
        Pass it to :func:`~nanofb.sim.simulate` (``controller=``).

    Raises
    ------
    DesignError
        ``controller``: continuous, wrong input/output count, non-finite matrices, a bad ``x0``
        or ``u0``; at setup, ``dt`` different from ``Ts``.
    """
    A, B, C, D, dt = _matrices(sys_)
    n = A.shape[0]
    z0 = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float).ravel()
    if z0.shape != (n,) or not np.all(np.isfinite(z0)):
        raise DesignError("controller", f"x0 of the StateSpace controller must be {n} finite numbers")
    if isinstance(u0, bool) or not isinstance(u0, int | float) or not math.isfinite(u0):
        raise DesignError("controller",
                          f"u0 of the StateSpace controller must be a finite number, got {u0!r}")
    body = np.concatenate([A.ravel(), B.ravel(), C.ravel(), D.ravel(), z0])
    setup = functools.partial(_setup, dt=dt, u0=float(u0), body=body, n=n)  # picklable (Dask chunks)
    return CompiledController(setup=setup, init=_ss_init, step=_ss_step, name=name or f"statespace(n={n})")


def _setup(design: Design, *, Ts: float, dt: float, u0: float, body: np.ndarray, n: int):
    """``setup`` of :func:`statespace_controller`: checks ``dt == Ts``, adds ``v*`` and the header."""
    if abs(dt - Ts) > 1e-9 * Ts:
        raise DesignError("controller", f"the StateSpace controller's dt = {dt:g} s must equal the "
                          f"sample period Ts = {Ts:g} s")
    return np.concatenate([[float(n), design.motion.v_star, u0, dt], body]), 2 * n


def as_compiled_statespace(controller: Any) -> Any:
    """``controller`` itself, or, for a python-control ``StateSpace``, :func:`statespace_controller` of it.

    The hook of :func:`nanofb.sim.simulate`'s controller resolution (python-control is not imported
    here: an object can only be a ``StateSpace`` once python-control is loaded).
    """
    ctl = sys.modules.get("control")
    if ctl is not None and isinstance(controller, ctl.StateSpace):
        return statespace_controller(controller)
    if ctl is not None and isinstance(controller, ctl.InputOutputSystem):
        raise DesignError("controller", f"a python-control {type(controller).__name__} cannot run as a "
                          f"controller; convert it to a discrete StateSpace (control.ss)")
    return controller


@njit(cache=True, error_model="numpy")
def _ss_init(x0, s, prm):
    n = int(prm[SS_N])
    z0 = SS_A + n * n + 2 * n + n + 2
    for i in range(n):
        s[i] = prm[z0 + i]
    return prm[SS_U0], math.nan


@njit(cache=True, error_model="numpy")
def _ss_step(k, t, F_m, x, u_prev, s, prm):
    n = int(prm[SS_N])
    b, c = SS_A + n * n, SS_A + n * n + 2 * n
    d = c + n
    xs = prm[SS_VS] * t
    u = prm[d] * F_m + prm[d + 1] * xs
    for j in range(n):
        u = u + prm[c + j] * s[j]
    for i in range(n):
        acc = prm[b + 2 * i] * F_m + prm[b + 2 * i + 1] * xs
        for j in range(n):
            acc = acc + prm[SS_A + i * n + j] * s[j]
        s[n + i] = acc
    for i in range(n):
        s[i] = s[n + i]
    return u, math.nan
