"""The compiled ensemble kernel: all paths over whole controller sample intervals.

:func:`interval` integrates one path over one sample interval of ``n_sub`` base
steps (the one stepping loop; every driver calls it). :func:`advance` (used with
Python controllers, the slow path) integrates every path (``numba.prange``, one
task per path, no shared accumulators, hence results independent of the thread
count) over ``n_int`` sample intervals, with the control held (zero-order hold)
or ramped, and returns per path the interval-averaged pushing force and the
sampled measurement noise of the last interval. The compiled controllers'
drivers, which run the controller between intervals inside the kernel, are in
:mod:`nanofb.sim._closed_loop`.

Brownian path and refinement
----------------------------
The Brownian path is a binary tree of increments per *root* step of length
``dt * 2**b``: the root increment is ``sqrt(h_root) N(key(j, 1), ROOT)``; a node
``hid`` of length ``h`` with increment ``dW`` splits into
``left = dW/2 + sqrt(h)/2 N(key(j, hid), BRIDGE)`` and ``right = dW - left``
(the Brownian bridge, Levy's construction). Base steps are the nodes at
depth ``b``; a base step whose criterion fails is split, depth first, at most
``L`` further levels (Gaines & Lyons 1997). The step taken on a node also
draws two residual normals ``N(key(j, hid), RESID)`` and ``RESID + 1``.
Runs with the same seed, root step and nodes therefore share every number.

Work limit
----------
A path that takes more than ``2**WORK_LEVEL`` (1024) *unresolved* steps per
base step, averaged over one sample interval, is stopped with
``FAIL_UNRESOLVED`` (``unresolved``) at that step. A step is unresolved when it
is accepted at the deepest refinement level (``max_level``) with its criterion
still failing: the refinement is exhausted, and such a path moves faster than
it can follow. Either it diverges: a diverging sampled loop throws
the tip into a nearly frictionless oscillation at 1e8-1e9 nm/s across the
lattice, where every base step splits to its deepest level (2**20 sub-steps,
~1e7 steps per sample and path); without the limit such paths ran until
``|x - v* t|`` reached ``x_max`` several samples later (46-130 s for ``ideal``
on ``paper-uncertain`` with ``D_xi = 0``; 1.7 s with it). Or the design has
dynamics far faster than the base step (a lattice well of ``2 pi F_f2/a`` =
2.5e7 N/m rings at 1e8 Hz): a finer ``dt`` raises the limit with it. Resolved
runs take 0 to 0.03 unresolved steps per base step (the presets, measured),
however deep they refine (a deterministic slip at tight tolerances splits to
~1e3 sub-steps per base step); the limit only applies when
``max_level > WORK_LEVEL``.

References
----------
J. G. Gaines, T. J. Lyons, "Variable step size control in the numerical
solution of stochastic differential equations", SIAM J. Appl. Math. 57 (1997).
"""

from __future__ import annotations

import math
import os

# The GNU OpenMP runtime behind numba's default threading layer otherwise
# stalls each parallel launch by ~8 ms on a loaded machine; waiting threads
# that sleep keep a launch at ~30 us. Set before the runtime loads (first
# parallel call); an explicit user setting wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numpy as np  # noqa: E402
from numba import prange  # noqa: E402

from ._friction import PAPER  # noqa: E402
from ._jit import njit  # noqa: E402
from ._ou2 import WORK_LEN  # noqa: E402
from ._rng import child_key, normal, seed_key  # noqa: E402
from ._steps import (  # noqa: E402
    FAIL_DIVERGED,
    FAIL_NONFINITE,
    FAIL_VNONPOS,
    FMEAN_BRIDGE,
    FMEAN_PATH,
    FMEAN_TRAPEZOID,
    FP_DT,
    FP_KC,
    FP_SIGETA,
    FP_VMAX,
    FP_VS,
    FP_XMAX,
    N_FP,
    OK,
    fp_tuple,
    slaved_velocity,
    step_inertial_euler,
    step_inertial_exp,
    step_inertial_implicit,
    step_overdamped_euler,
    step_overdamped_exp,
)

# integer parameter slots
# IP_FIRST: global index of path 0 of this call in the seed's path streams (chunked ensembles)
# IP_NLAT: base steps of the controller's latency (the previous command holds that long into a sample)
IP_SCHEME, IP_MODEL, IP_FRIC, IP_BASE, IP_LEVELS, IP_NSUB, IP_SEED, IP_FIRST, IP_NLAT = range(9)
N_IP = 9
SCHEME_EXP, SCHEME_EULER, SCHEME_IMPLICIT, SCHEME_EXP_TRAP, SCHEME_EXP_BRIDGE = 0, 1, 2, 3, 4
MODEL_INERTIAL, MODEL_OVERDAMPED = 0, 1
STREAM_ROOT, STREAM_BRIDGE, STREAM_RESID, STREAM_MEAS = 0, 1, 2, 4
# counters per path
C_STEPS, C_SPLITS, C_UNRESOLVED, C_FROZEN = range(4)
N_COUNTS = 4
#: Failure code of a path stopped by the work limit (module notes); after ``_steps.FAIL_*``.
FAIL_UNRESOLVED = 5
#: Failure code of a path whose command left the DAC's range (the stage at the end of its travel).
FAIL_SATURATED = 6
#: Actuator slots of the float parameters, after the plant's ``N_FP`` (``fp_tuple`` does not read them):
#: the DAC's step ``LSB`` (0: an ideal actuator) and its largest code ``2**bits - 1``.
FA_LSB, FA_QMAX = N_FP, N_FP + 1
N_FPA = N_FP + 2
#: Mean unresolved steps per base step over a sample interval above which a path stops: ``2**WORK_LEVEL``.
WORK_LEVEL = 10
_MAX_STACK = 72


@njit(cache=True, error_model="numpy")
def _step(scheme, model, x, v, t, h, dW, u_mid, code, fp):
    if model == MODEL_INERTIAL:
        if scheme == SCHEME_EXP:
            return step_inertial_exp(x, v, t, h, dW, u_mid, code, fp, FMEAN_PATH)
        if scheme == SCHEME_EXP_TRAP:
            return step_inertial_exp(x, v, t, h, dW, u_mid, code, fp, FMEAN_TRAPEZOID)
        if scheme == SCHEME_EXP_BRIDGE:
            return step_inertial_exp(x, v, t, h, dW, u_mid, code, fp, FMEAN_BRIDGE)
        if scheme == SCHEME_EULER:
            return step_inertial_euler(x, v, t, h, dW, u_mid, code, fp)
        return step_inertial_implicit(x, v, t, h, dW, u_mid, code, fp)
    if scheme == SCHEME_EULER:
        return step_overdamped_euler(x, v, t, h, dW, u_mid, code, fp)
    return step_overdamped_exp(x, v, t, h, dW, u_mid, code, fp)


@njit(cache=True, error_model="numpy")
def _base_increment(sk, p, n, b, dt):
    """Brownian increment of base step ``n`` (depth ``b`` in its root) and its node id."""
    j = n >> b
    hid, dw = _base_increment_root(child_key(child_key(sk, p), j), n, j, b, dt)
    return j, hid, dw


@njit(cache=True, error_model="numpy")
def _base_increment_root(rk, n, j, b, dt):
    """:func:`_base_increment` under the root-step key ``rk = child_key(child_key(sk, p), j)``."""
    ib = n - (j << b)
    hc = dt * (1 << b)
    dw = math.sqrt(hc) * normal(child_key(rk, 1), STREAM_ROOT)
    hid = 1
    for lev in range(b):
        bit = (ib >> (b - 1 - lev)) & 1
        left = 0.5 * dw + 0.5 * math.sqrt(hc) * normal(child_key(rk, hid), STREAM_BRIDGE)
        dw = left if bit == 0 else dw - left
        hid = 2 * hid + bit
        hc *= 0.5
    return hid, dw


@njit(cache=True, error_model="numpy")
def dac(u, lsb, qmax):
    """The applied command: ``u`` on the DAC grid ``j lsb``, ``0 <= j <= qmax``, and whether it saturated.

    ``lsb = 0``: an ideal actuator (``u`` unchanged). Round half up: ``j = floor(u/lsb + 1/2)``.
    """
    if lsb == 0.0:
        return u, False
    j = np.floor(u / lsb + 0.5)
    if j < 0.0:
        return 0.0, True
    if j > qmax:
        return qmax * lsb, True
    return j * lsb, False


@njit(cache=True, error_model="numpy")
def interval(pk, xp, vp, u0, u_rate, t0, n_first, ip, fpt, counts, p, st_dw, st_hid, st_lev, u_old, n_lat):
    """Integrate one path over one sample interval: ``nsub`` base steps from base step ``n_first``.

    The control is ``u = u0 + u_rate (t - t0)`` (``u_rate = 0``: zero-order hold), except over the
    first ``n_lat`` base steps, where the previous command ``u_old`` still holds (the controller's
    latency; ``n_lat = 0``: none). ``pk`` is the
    path's key prefix, ``fpt`` the parameters as :func:`fp_tuple` returns them, ``counts[p]`` the
    path's counters, ``st_*`` its refinement stack. Every driver (open loop, the Python
    controllers' :func:`advance`, the compiled closed loop) integrates through this function.

    Returns
    -------
    (x, v, fsum, fail, t_fail)
        The state at the end of the interval (at the start of the failing step when
        ``fail != OK``), ``int k_c,true (u - x) dt`` over the interval, the failure code and the
        start time of the failing step.
    """
    scheme, model, code = ip[IP_SCHEME], ip[IP_MODEL], ip[IP_FRIC]
    b, nlev, nsub = ip[IP_BASE], ip[IP_LEVELS], ip[IP_NSUB]
    dt, kc = fpt[FP_DT], fpt[FP_KC]
    vmax, xmax, vstar = fpt[FP_VMAX], fpt[FP_XMAX], fpt[FP_VS]
    budget = nsub << WORK_LEVEL if nlev > WORK_LEVEL else -1  # unresolved steps per interval; -1: no limit
    work = 0
    fsum = 0.0
    # the path's counters in registers, written back on return (not one store per step)
    n_steps, n_splits, n_unres, n_frozen = 0, 0, 0, 0
    for i in range(nsub):
        n = n_first + i
        j = n >> b
        rk = child_key(pk, j)  # key prefix of the root step
        hid, dw = _base_increment_root(rk, n, j, b, dt)
        top = 0
        st_dw[0], st_hid[0], st_lev[0] = dw, hid, 0
        off = 0.0  # offset inside the base step, in units of dt (dyadic, exact)
        while top >= 0:
            dwn, hidn, lev = st_dw[top], st_hid[top], st_lev[top]
            top -= 1
            frac = math.ldexp(1.0, -int(lev))
            h = dt * frac
            t = (n + off) * dt
            u_mid = (u_old if i < n_lat else u0) + u_rate * (t + 0.5 * h - t0)
            dx, dv, rxx, rxv, rvv, refine, fail, frozen = _step(
                scheme, model, xp, vp, t, h, dwn, u_mid, code, fpt
            )
            key = child_key(rk, hidn)  # node_key(seed key, p, j, hidn)
            if fail == OK and refine and lev < nlev and top + 2 < _MAX_STACK:
                left = 0.5 * dwn + 0.5 * math.sqrt(h) * normal(key, STREAM_BRIDGE)
                top += 1
                st_dw[top], st_hid[top], st_lev[top] = dwn - left, 2 * hidn + 1, lev + 1
                top += 1
                st_dw[top], st_hid[top], st_lev[top] = left, 2 * hidn, lev + 1
                n_splits += 1
                continue
            if fail == OK:
                a0 = normal(key, STREAM_RESID) if rxx != 0.0 else 0.0
                a1 = normal(key, STREAM_RESID + 1) if (rxv != 0.0 or rvv != 0.0) else 0.0
                xn = xp + dx + rxx * a0 + rxv * a1
                vn = vp + dv + rvv * a1
                if not (math.isfinite(xn) and math.isfinite(vn)):
                    fail = FAIL_NONFINITE
                elif abs(vn) > vmax or abs(xn - vstar * (t + h)) > xmax:
                    fail = FAIL_DIVERGED
                elif model == 0 and code == PAPER and vn <= 0.0:
                    fail = FAIL_VNONPOS
                elif refine:  # accepted at the deepest level with its criterion still failing
                    work += 1
                    if work == budget:
                        fail = FAIL_UNRESOLVED
            if fail != OK:
                _add_counts(counts, p, n_steps, n_splits, n_unres, n_frozen)
                return xp, vp, fsum, fail, t
            fsum += kc * (u_mid - 0.5 * (xp + xn)) * h
            xp, vp = xn, vn
            off += frac
            n_steps += 1
            if refine:
                n_unres += 1
            if frozen:
                n_frozen += 1
    _add_counts(counts, p, n_steps, n_splits, n_unres, n_frozen)
    return xp, vp, fsum, OK, 0.0


@njit(cache=True, error_model="numpy")
def _add_counts(counts, p, n_steps, n_splits, n_unres, n_frozen):
    counts[p, C_STEPS] += n_steps
    counts[p, C_SPLITS] += n_splits
    counts[p, C_UNRESOLVED] += n_unres
    counts[p, C_FROZEN] += n_frozen


@njit(cache=True, error_model="numpy")
def path_key(ip, p):
    """Key prefix of path ``p`` of this call (global index ``ip[IP_FIRST] + p``)."""
    return child_key(seed_key(ip[IP_SEED]), ip[IP_FIRST] + p)


@njit(cache=True, error_model="numpy")
def measurement_noise(pk, k, sig_eta):
    """``eta_k`` of sample ``k`` of the path with key prefix ``pk`` (``sig_eta = sqrt(D_eta/Ts)``)."""
    return sig_eta * normal(child_key(child_key(pk, k), 0), STREAM_MEAS)


@njit(cache=True, error_model="numpy")
def _run_path(p, x, v, status, tfail, counts, u0, u_old, u_rate, n0, k0, n_int, fp, ip, fint, eta, ws, wi):
    model, code, nsub = ip[IP_MODEL], ip[IP_FRIC], ip[IP_NSUB]
    pk = path_key(ip, p)
    dt = fp[FP_DT]
    fpt = fp_tuple(fp)
    st_dw, st_hid, st_lev = ws[p, 2], wi[p, 0], wi[p, 1]
    xp, vp = x[p], v[p]
    t0 = n0 * dt
    Ts = nsub * dt
    for k in range(n_int):
        xp, vp, fsum, fail, tf = interval(pk, xp, vp, u0, u_rate, t0, n0 + k * nsub, ip, fpt, counts, p,
                                          st_dw, st_hid, st_lev, u_old, ip[IP_NLAT] if k == 0 else 0)
        if fail != OK:
            status[p] = fail
            tfail[p] = tf
            x[p], v[p] = xp, vp
            fint[p] = 0.0
            eta[p] = 0.0
            return
        fint[p] = fsum / Ts
        eta[p] = measurement_noise(pk, k0 + k + 1, fp[FP_SIGETA])
    if model == MODEL_OVERDAMPED:
        vp = slaved_velocity(xp, u0 + u_rate * n_int * Ts, code, fpt)
    x[p], v[p] = xp, vp


@njit(parallel=True, cache=True, error_model="numpy")
def advance(x, v, status, tfail, counts, u0, u_old, u_rate, n0, k0, n_int, fp, ip, fint, eta, ws, wi):
    """Advance all live paths by ``n_int`` sample intervals (in place).

    Parameters
    ----------
    x, v : float64[P]
        State; for the overdamped model ``v`` returns the slaved velocity.
    status : int64[P]
        0 for live paths; a failure code once a path is stopped.
    tfail : float64[P]
        Start time of the failing step.
    counts : int64[P, N_COUNTS]
        Accepted steps, splits, steps accepted unresolved at the deepest level,
        steps with the lattice force frozen.
    u0 : float64[P]
        Control at the start; ``u = u0 + u_rate (t - t_start)``.
    u_old : float64[P]
        The previous command, held over the first ``ip[IP_NLAT]`` base steps of the first interval.
    u_rate : float
        Ramp rate (``v*`` for the open loop, 0 for a zero-order hold).
    n0, k0 : int
        Global index of the first base step and of the first sample interval.
    n_int : int
        Number of sample intervals.
    fp, ip : float64[N_FP], int64[N_IP]
        Parameters (see ``_steps.FP_*`` and ``IP_*``).
    fint, eta : float64[P]
        Output: mean pushing force over the last interval and the measurement
        noise sample at its end.
    ws, wi : float64[P, 3, WORK], int64[P, 2, WORK]
        Scratch space (see :func:`workspace`).
    """
    for p in prange(x.shape[0]):
        if status[p] != 0:
            continue
        _run_path(p, x, v, status, tfail, counts, u0[p], u_old[p], u_rate, n0, k0, n_int, fp, ip, fint, eta,
                  ws, wi)


@njit(cache=True, error_model="numpy")
def advance_serial(x, v, status, tfail, counts, u0, u_old, u_rate, n0, k0, n_int, fp, ip, fint, eta, ws, wi):
    """:func:`advance` on one thread (for calls too short to pay for a parallel launch)."""
    for p in range(x.shape[0]):
        if status[p] != 0:
            continue
        _run_path(p, x, v, status, tfail, counts, u0[p], u_old[p], u_rate, n0, k0, n_int, fp, ip, fint, eta,
                  ws, wi)


def workspace(n_paths: int) -> tuple[np.ndarray, np.ndarray]:
    """Scratch arrays for :func:`advance` (allocated once per simulation, not per call)."""
    n = max(_MAX_STACK, WORK_LEN)
    return np.zeros((n_paths, 3, n)), np.zeros((n_paths, 2, n), dtype=np.int64)
