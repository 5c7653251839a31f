"""The compiled drivers: whole runs of the plant and a :class:`CompiledController`, outputs included.

Two drivers share the interval integration :func:`nanofb.sim._kernel.interval`:

* :func:`drive_sampled`: per path (``prange``), for each sample ``k``: integrate the interval
  with the control held, form ``F_m = fint + eta_k``, call the controller's ``step``, and
  store ``x, v, v_avg, u, xhat, F_p`` at the save stride;
* :func:`drive_ramp`: the open loop, ``u = u_s + v* (t - t_s)`` from the last output time
  ``t_s`` (``u_s = v* t_s``), which is the ramp ``v* t`` to rounding (and the same arithmetic
  as the Python open loop).

Everything a path needs between calls lives in per-path arrays (state, control, estimate,
state row of the controller), so a run split into blocks of samples (for the progress bar)
is bit for bit the run done in one call, whatever the block size, and paths never share an
accumulator: results do not depend on the thread count, the path count or chunking.

The controller's ``init`` and ``step`` arrive as first-class function values
(``numba.types.FunctionType`` of :data:`INIT_SIG` and :data:`STEP_SIG`): the drivers are
compiled once for that signature and cached on disk, and any controller of that signature,
including a user's, runs without recompiling them.
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange, types

from ._jit import njit
from ._kcontrol import INIT_TYPE, STEP_TYPE, CompiledController
from ._kernel import (
    FA_LSB,
    FA_QMAX,
    FAIL_SATURATED,
    IP_FRIC,
    IP_MODEL,
    IP_NLAT,
    IP_NSUB,
    MODEL_OVERDAMPED,
    dac,
    interval,
    measurement_noise,
    path_key,
)
from ._steps import FP_DT, FP_KC, FP_SIGETA, FP_VS, OK, fp_tuple, slaved_velocity

__all__ = ["run_compiled", "apply_dac", "drive_sampled", "drive_ramp", "init_paths", "load_drivers",
           "DRIVERS", "N_OUT", "OUT_NAMES"]

OUT_NAMES = ("x", "v", "v_avg", "u", "xhat", "F_p")
O_X, O_V, O_VAVG, O_U, O_XHAT, O_FP = range(6)
N_OUT = 6

_f8, _i8 = types.float64, types.int64
_a1, _a2, _a3 = types.float64[::1], types.float64[:, ::1], types.float64[:, :, ::1]
_i1, _i2, _i3 = types.int64[::1], types.int64[:, ::1], types.int64[:, :, ::1]


@njit(cache=True, error_model="numpy")
def _store(out, p, i, x, v, vavg, u, xhat, kc):
    out[O_X, p, i], out[O_V, p, i], out[O_VAVG, p, i] = x, v, vavg
    out[O_U, p, i], out[O_XHAT, p, i], out[O_FP, p, i] = u, xhat, kc * (u - x)


@njit(cache=True, error_model="numpy")
def _blank(out, p, i0):
    for q in range(N_OUT):
        for i in range(i0, out.shape[2]):
            out[q, p, i] = math.nan


@njit(cache=True, error_model="numpy")
def _sampled_path(p, step, x, v, status, tfail, counts, u, xhat, xprev, state, params,
                  k0, n_blk, stride, Ts, fp, ip, out, ws, wi, ua, uo):
    model, code, nsub, nlat = ip[IP_MODEL], ip[IP_FRIC], ip[IP_NSUB], ip[IP_NLAT]
    pk = path_key(ip, p)
    fpt = fp_tuple(fp)
    dt, kc, sig_eta = fp[FP_DT], fp[FP_KC], fp[FP_SIGETA]
    lsb, qmax = fp[FA_LSB], fp[FA_QMAX]
    ideal = nlat == 0 and lsb == 0.0
    Tsk = nsub * dt
    st_dw, st_hid, st_lev = ws[p, 2], wi[p, 0], wi[p, 1]
    row = state[p]
    xp, vp, up, xh, xs = x[p], v[p], u[p], xhat[p], xprev[p]
    ap, ao = ua[p], uo[p]  # the applied command (on the DAC grid) and the one before it
    for k in range(k0, k0 + n_blk):
        n0 = k * nsub
        xp, vp, fsum, fail, tf = interval(pk, xp, vp, ap, 0.0, n0 * dt, n0, ip, fpt, counts, p,
                                          st_dw, st_hid, st_lev, ao, nlat)
        if fail != OK:
            status[p], tfail[p] = fail, tf
            _blank(out, p, (k + stride) // stride)
            break
        if model == MODEL_OVERDAMPED:  # same arithmetic as advance's u0 + u_rate n_int Ts (u_rate = 0)
            vp = slaved_velocity(xp, ap + 0.0 * 1 * Tsk, code, fpt)
        F_m = fsum / Tsk + measurement_noise(pk, k + 1, sig_eta)
        u_read = up if ideal else (nlat * ao + (nsub - nlat) * ap) / nsub  # the applied mean
        up, xh = step(k + 1, (k + 1) * Ts, F_m, xp, u_read, row, params)
        ao = ap
        ap, sat = dac(up, lsb, qmax)
        if (k + 1) % stride == 0:
            _store(out, p, (k + 1) // stride, xp, vp, (xp - xs) / (stride * Ts), ap, xh, kc)
            xs = xp
        if sat:
            status[p], tfail[p] = FAIL_SATURATED, (k + 1) * Ts
            _blank(out, p, (k + 1) // stride + 1)
            break
    x[p], v[p], u[p], xhat[p], xprev[p] = xp, vp, up, xh, xs
    ua[p], uo[p] = ap, ao


_SAMPLED_SIG = types.void(STEP_TYPE, _a1, _a1, _i1, _a1, _i2, _a1, _a1, _a1, _a2, _a1, _i8, _i8, _i8, _f8,
                          _a1, _i1, _a3, _a3, _i3, _a1, _a1)
_RAMP_SIG = types.void(_a1, _a1, _i1, _a1, _i2, _a1, _a1, _i8, _i8, _i8, _f8, _a1, _i1, _a3, _a3, _i3)
_INIT_SIG = types.void(INIT_TYPE, _a1, _a2, _a1, _a1, _a1)


@njit(parallel=True, cache=True, error_model="numpy")
def drive_sampled(step, x, v, status, tfail, counts, u, xhat, xprev, state, params,
                  k0, n_blk, stride, Ts, fp, ip, out, ws, wi, ua, uo):
    """Run samples ``k0 .. k0 + n_blk - 1`` of every live path under the controller ``step`` (in place).

    ``u, xhat, xprev`` are the controller's last command, the last estimate and the position at
    the last output; ``ua, uo`` the applied command (the DAC's value of ``u``) and the one before
    it, which holds for the latency's ``ip[IP_NLAT]`` base steps into a sample; ``state`` the
    controller's rows; ``out[N_OUT, P, n_save]`` the outputs, stored at samples that are multiples
    of ``stride`` (NaN after a failure; ``u`` is the applied command). With an actuator the
    controller's ``u_prev`` is the applied command's mean over the interval; a command outside the
    DAC's range stops the path (``FAIL_SATURATED``). Other arguments as
    :func:`nanofb.sim._kernel.advance`.
    """
    for p in prange(x.shape[0]):
        if status[p] != 0:
            continue
        _sampled_path(p, step, x, v, status, tfail, counts, u, xhat, xprev, state, params,
                      k0, n_blk, stride, Ts, fp, ip, out, ws, wi, ua, uo)


@njit(cache=True, error_model="numpy")
def _ramp_path(p, x, v, status, tfail, counts, u, xprev, i0, n_out, stride, Ts, fp, ip, out, ws, wi):
    model, code, nsub = ip[IP_MODEL], ip[IP_FRIC], ip[IP_NSUB]
    pk = path_key(ip, p)
    fpt = fp_tuple(fp)
    dt, kc, vs = fp[FP_DT], fp[FP_KC], fp[FP_VS]
    Tsk = nsub * dt
    st_dw, st_hid, st_lev = ws[p, 2], wi[p, 0], wi[p, 1]
    xp, vp, up, xs = x[p], v[p], u[p], xprev[p]
    for i in range(i0, i0 + n_out):
        k = (i - 1) * stride
        n0 = k * nsub
        t0 = n0 * dt
        fail = OK
        for kk in range(stride):
            xp, vp, _, fail, tf = interval(pk, xp, vp, up, vs, t0, n0 + kk * nsub, ip, fpt, counts, p,
                                           st_dw, st_hid, st_lev, up, 0)
            if fail != OK:
                break
        if fail != OK:
            status[p], tfail[p] = fail, tf
            _blank(out, p, i)
            break
        if model == MODEL_OVERDAMPED:
            vp = slaved_velocity(xp, up + vs * stride * Tsk, code, fpt)
        up = vs * ((k + stride) * Ts)
        _store(out, p, i, xp, vp, (xp - xs) / (stride * Ts), up, math.nan, kc)
        xs = xp
    x[p], v[p], u[p], xprev[p] = xp, vp, up, xs


@njit(parallel=True, cache=True, error_model="numpy")
def drive_ramp(x, v, status, tfail, counts, u, xprev, i0, n_out, stride, Ts, fp, ip, out, ws, wi):
    """Run the open loop over outputs ``i0 .. i0 + n_out - 1`` (``stride`` samples each), all live paths."""
    for p in prange(x.shape[0]):
        if status[p] != 0:
            continue
        _ramp_path(p, x, v, status, tfail, counts, u, xprev, i0, n_out, stride, Ts, fp, ip, out, ws, wi)


@njit(cache=True, error_model="numpy")
def init_paths(init, x, state, params, u, xhat):
    """``u[p], xhat[p] = init(x[p], state[p], params)`` for every path."""
    for p in range(x.shape[0]):
        u[p], xhat[p] = init(x[p], state[p], params)


def apply_dac(u: np.ndarray, fp: np.ndarray, status: np.ndarray, tfail: np.ndarray, t: float = 0.0
              ) -> np.ndarray:
    """The applied commands of the paths (the kernel's :func:`~nanofb.sim._kernel.dac`, same arithmetic).

    A live path whose command saturates is stopped (``status = FAIL_SATURATED``, ``tfail = t``).
    """
    lsb, qmax = fp[FA_LSB], fp[FA_QMAX]
    if lsb == 0.0:
        return np.array(u, dtype=float)
    j = np.floor(np.asarray(u, dtype=float) / lsb + 0.5)
    sat = ((j < 0.0) | (j > qmax)) & (status == 0)
    status[sat], tfail[sat] = FAIL_SATURATED, t
    return np.clip(j, 0.0, qmax) * lsb


_LOADED: list[bool] = []  # set once the drivers are compiled or loaded in this process


def load_drivers() -> None:
    """Compile the drivers for their fixed signatures or load them from numba's disk cache (once a process).

    Compilation is then disabled, so a controller's function converts to the
    ``FunctionType`` argument instead of triggering a new specialization per function
    (which numba could not cache: its type would be the function object itself).
    """
    if _LOADED:
        return
    for disp, sig in ((init_paths, _INIT_SIG), (drive_ramp, _RAMP_SIG), (drive_sampled, _SAMPLED_SIG)):
        disp.compile(sig)
        disp.disable_compile()
    _LOADED.append(True)


#: The compiled drivers (whose on-disk cache :func:`nanofb.sim._first_run.compile_note` looks for).
DRIVERS = (init_paths, drive_ramp, drive_sampled)


def run_compiled(cc: CompiledController, params: np.ndarray, n_state: int, *, x, v, status, tfail, counts,
                 fp, ip, Ts: float, stride: int, n_samples: int, out: np.ndarray, ws, wi,
                 block: int, v_init=None, bar=None, guard=None) -> np.ndarray:
    """Run a whole ensemble under ``cc`` in blocks of ``block`` samples (a multiple of ``stride``).

    ``x``, ``v`` hold the initial state; ``v_init(u0)`` (optional) returns the initial velocity
    from the initial control (the overdamped model's slaved velocity). Returns the final
    controller state rows ``(P, n_state)``.
    """
    load_drivers()
    cc.compile()
    P = x.shape[0]
    state = np.zeros((P, n_state))
    u, xhat = np.empty(P), np.empty(P)
    init_paths(cc.init, x, state, params, u, xhat)
    ua = u.copy() if cc.step is None else apply_dac(u, fp, status, tfail)
    uo = ua.copy()
    if v_init is not None:
        v[:] = v_init(ua)
    for q, arr in enumerate((x, v, v, ua, xhat, fp[FP_KC] * (ua - x))):
        out[q, :, 0] = arr
    xprev = x.copy()
    for k0 in range(0, n_samples, block):
        n_blk = min(block, n_samples - k0)
        if cc.step is None:
            drive_ramp(x, v, status, tfail, counts, u, xprev, k0 // stride + 1, n_blk // stride, stride, Ts,
                       fp, ip, out, ws, wi)
        else:
            drive_sampled(cc.step, x, v, status, tfail, counts, u, xhat, xprev, state, params, k0, n_blk,
                          stride, Ts, fp, ip, out, ws, wi, ua, uo)
        if bar is not None:
            bar.update(n_blk)
        if guard is not None:
            guard.tick(k0 + n_blk)
    return state
