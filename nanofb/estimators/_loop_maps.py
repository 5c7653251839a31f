"""One-sample maps of the linearized sampled loop, and the lattice orbit they are linearized on.

Here, below ``nanofb.check``, so that ``check_design`` judges the sampled loop
(``sampled_loop_stable``, ``settled_loop_map_stable``) with the very maps that
``nanofb.analysis.sampled_loop`` analyses (the analysis builds on this module).

Per sample ``[t_k, t_{k+1})``: the true plant (mass, friction slope ``F_f1'/v``, spring ``k_c'``,
lattice curvature ``(2 pi F_f2'/a') cos(theta_p)``, thermal noise) integrated exactly under the
held command (:func:`nanofb.estimators.sample_tip`: exact ZOH and Van Loan noise on a scaled
realization); the integrate-and-dump reading ``ye = (k_c'/k_c) s/Ts + (1 - k_c'/k_c) du + nu``
(``nu`` of variance ``D_eta/(Ts k_c^2)``); the estimator's own discrete dynamics
(:meth:`~nanofb.estimators.EstimatorChoice.linear_model`: window taps, Kalman gain, low-pass);
the law's discrete trapezoidal integrator and its linearized feed-forward, with the algebraic
loop of the ``paper`` rule solved. State ``X_k = (e, w, xi, q, eh, du)`` after the update at
``t_k``; ``X_{k+1} = M X_k + N n_k`` with ``n_k = (plant noise on (e, w, s), nu)``.

The actuator (``[controller] latency``, ``dac_bits``/``dac_range``): with a latency ``d`` the
previous applied command ``uo`` holds on ``[t_k, t_k + d)`` (the standard augmented
discretization, :func:`_delayed_hold`; ``uo`` is appended to ``X_k``); the DAC's rounding enters
as additive white noise ``nq`` of variance ``LSB**2/12`` on the applied command (appended to
``n_k``). The estimator's ``u_prev`` is the applied command's mean over the interval, ``ubar``
(the controller knows its DAC and its delay): ``ye = (k_c'/k_c) s/Ts + (1 - k_c'/k_c) ubar + nu``.

The linearization point is the tip's quasi-static orbit along the lattice
(:func:`lattice_orbit`), not ``x = x*``: without the feed-forward the tip lags and leads the
reference by ``~F_f2/(k_c + k_x)`` and its velocity swings (``0.73`` to ``1.6 v*`` for the
paper's lattice at ``k_x = 1000 N/m``), which moves both the lattice curvature it sees and its
friction slope ``F_f1/v``. Linearized at ``x = x*`` instead, ``sigma_x`` of that loop came out
8 % low (4 standard errors of a simulation); on the orbit it agrees.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.linalg import LinAlgError, LinAlgWarning, matrix_balance

from .._params import Design, DesignError
from ._base import EstimatorChoice, LinearEstimator
from ._discretize import sample_tip
from ._law import FeedbackLaw

__all__ = [
    "LoopMaps",
    "closed_loop_maps",
    "lattice_orbit",
    "frozen_maps",
    "continuous_max_real",
    "dlyap_balanced",
    "spectral_radius",
    "frozen_radius",
    "settled_map",
    "actuator",
]


@dataclass(frozen=True)
class LoopMaps:
    """Closed-loop maps ``X_{k+1} = M X_k + N n_k`` for a batch; ``W = Cov(n_k)``; ``unique`` loop."""

    M: np.ndarray
    N: np.ndarray
    W: np.ndarray
    unique: np.ndarray
    n_est: int


def _plant(design: Design, Ts: float, theta_p: np.ndarray, v_ratio: np.ndarray | float = 1.0) -> Any:
    """The true tip over ``Ts`` at plant phase(s) ``theta_p``, sliding at ``v_ratio v*`` (slope F_f1'/v)."""
    tp = design.true_plant()
    K = tp.k_c + (2.0 * math.pi * tp.F_f2 / tp.a) * np.cos(theta_p)
    c = tp.F_f1 / (design.motion.v_star * np.asarray(v_ratio, dtype=float))
    return sample_tip(m=tp.m, c=c, K=K, D_xi=tp.D_xi, Ts=Ts)


def closed_loop_maps(
    design: Design,
    est: LinearEstimator,
    law_gain: Any,
    *,
    Ts: float,
    theta_p: Any,
    v_ratio: Any = 1.0,
    k_I: Any = None,
) -> LoopMaps:
    """Assemble the closed loop (see the module docstring) for a batch.

    Parameters
    ----------
    design : Design
        True plant and nominal controller.
    est : LinearEstimator
        Batched like the other arguments (or unbatched).
    law_gain : array_like
        ``g = ff (2 pi F_f2/a) cos(theta) - k_x`` per batch member [nN/nm].
    Ts : float
    theta_p : array_like
        Plant phase per batch member.
    v_ratio : array_like
        Tip velocity over ``v*`` (sets the friction slope).
    k_I : array_like, optional
        Integral gain per batch member (default the design's).

    Returns
    -------
    LoopMaps
    """
    k_c = design.plant.k_c
    kI = np.asarray(design.controller.k_I if k_I is None else k_I, dtype=float)
    shape = np.broadcast_shapes(
        np.shape(law_gain), np.shape(theta_p), np.shape(v_ratio), kI.shape, est.A.shape[:-2]
    )
    th_b, v_b = np.broadcast_to(theta_p, shape), np.broadcast_to(v_ratio, shape)
    st = _plant(design, Ts, th_b, v_b)
    kc_true = design.true_plant().k_c
    kap = kc_true / k_c
    d, lsb = actuator(design, Ts)
    Phi, Gam = st.Phi, st.Gamma * kc_true  # the held command acts as the force k_c' du
    ne = est.n_states
    nX = 5 + ne + (d > 0)  # with a latency, the applied previous command uo is a state
    nW = 4 + (lsb > 0)  # with a DAC, its rounding error nq is a noise input
    nT = nX + nW
    E = np.broadcast_to(np.eye(nT), shape + (nT, nT))  # row i: the basis vector of variable i
    e, w, xi = E[..., 0, :], E[..., 1, :], E[..., 2 : 2 + ne, :]
    q, eh, du = E[..., 2 + ne, :], E[..., 3 + ne, :], E[..., 4 + ne, :]
    n_e, n_w, n_s, nu = (E[..., nX + i, :] for i in range(4))

    def sc(v: Any) -> np.ndarray:
        return np.broadcast_to(v, shape)[..., None]

    if d == 0.0 and lsb == 0.0:  # the ideal actuator (arithmetic unchanged)
        e1 = sc(Phi[..., 0, 0]) * e + sc(Phi[..., 0, 1]) * w + sc(Gam[..., 0]) * du + n_e
        w1 = sc(Phi[..., 1, 0]) * e + sc(Phi[..., 1, 1]) * w + sc(Gam[..., 1]) * du + n_w
        s1 = sc(Phi[..., 2, 0]) * e + sc(Phi[..., 2, 1]) * w + sc(Gam[..., 2]) * du + n_s
        y = (kap / Ts) * s1 + (1.0 - kap) * du + nu
        uo1 = None
        uprev = du
    else:
        ua = du + E[..., nX + 4, :] if lsb > 0 else du  # the applied command: du plus the DAC's error
        G1, G0 = _delayed_hold(design, Ts, d, th_b, v_b, kc_true)
        uo = E[..., 5 + ne, :] if d > 0 else ua
        e1, w1, s1 = (sc(Phi[..., i, 0]) * e + sc(Phi[..., i, 1]) * w + sc(G1[..., i]) * ua
                      + sc(G0[..., i]) * uo + n for i, n in enumerate((n_e, n_w, n_s)))
        ubar = ((Ts - d) * ua + d * uo) / Ts  # the applied command's mean over the interval
        y = (kap / Ts) * s1 + (1.0 - kap) * ubar + nu  # u_prev - F_m/k_c with u_prev = ubar
        uo1 = ua if d > 0 else None
        uprev = ubar
    A, B = (np.broadcast_to(M, shape + M.shape[-2:]) for M in (est.A, est.B))
    C, D = (np.broadcast_to(M, shape + M.shape[-2:]) for M in (est.C, est.D))
    E0 = (
        np.einsum("...n,...nj->...j", C[..., 0, :], xi)
        + sc(D[..., 0, 0]) * y
        + sc(D[..., 0, 1]) * uprev
        + sc(D[..., 0, 3]) * e1
    )
    Du = np.broadcast_to(D[..., 0, 2], shape)
    kI_b = np.broadcast_to(kI, shape)
    a_law = (np.broadcast_to(law_gain, shape) - 0.5 * kI_b * Ts) / k_c
    den = 1.0 - a_law * Du
    bterm = -(kI_b / k_c)[..., None] * (q + 0.5 * Ts * eh)
    with np.errstate(divide="ignore", invalid="ignore"):
        du1 = (a_law[..., None] * E0 + bterm) / den[..., None]
    eh1 = E0 + Du[..., None] * du1
    xi1 = (
        A @ xi
        + B[..., :, 0, None] * y[..., None, :]
        + B[..., :, 1, None] * uprev[..., None, :]
        + B[..., :, 2, None] * du1[..., None, :]
        + B[..., :, 3, None] * e1[..., None, :]
    )
    q1 = q + 0.5 * Ts * (eh + eh1)
    parts = [e1[..., None, :], w1[..., None, :], xi1, q1[..., None, :], eh1[..., None, :], du1[..., None, :]]
    if uo1 is not None:
        parts.append(uo1[..., None, :])
    rows = np.concatenate(parts, axis=-2)
    W = np.zeros(shape + (nW, nW))
    W[..., :3, :3] = st.Q
    W[..., 3, 3] = design.plant.D_eta / (Ts * k_c**2)
    if lsb > 0:
        W[..., 4, 4] = lsb * lsb / 12.0  # uniform rounding error on the command (docs/analysis.md)
    return LoopMaps(M=rows[..., :nX], N=rows[..., nX:], W=W, unique=den > 0, n_est=ne)


def actuator(design: Design, Ts: float) -> tuple[float, float]:
    """``(latency, LSB)`` of the design's actuator [s, nm] (0 for none); the latency must be below ``Ts``."""
    c = design.controller
    d = c.delay
    if not d < Ts:
        raise DesignError("controller.latency", f"must be less than the sample period Ts = {Ts:g} s, "
                          f"got {d:g} s")
    return d, (c.dac_lsb or 0.0)


def _delayed_hold(design: Design, Ts: float, d: float, theta_p: np.ndarray, v_ratio: np.ndarray,
                  kc_true: float) -> tuple[np.ndarray, np.ndarray]:
    """Input vectors of the delayed hold: ``(Gamma_1, Gamma_0)`` of the new and the previous command.

    With delay ``d`` the previous command holds on ``[t_k, t_k + d)`` and the new one on
    ``[t_k + d, t_k+1)``: ``Gamma_1 = int_0^{Ts-d} e^{As} ds B`` and
    ``Gamma_0 = e^{A(Ts-d)} int_0^d e^{As} ds B`` (the ``s`` row integrates on: ``Phi[2, 2] = 1``),
    times ``k_c'`` (the command acts as the force ``k_c' u``). ``d = 0``: ``(Gamma, 0)``.
    """
    late = _plant(design, Ts - d, theta_p, v_ratio)
    G1 = late.Gamma * kc_true
    if d == 0.0:
        return G1, np.zeros_like(G1)
    early = _plant(design, d, theta_p, v_ratio)
    P1 = late.Phi.copy()
    P1[..., 2, 2] = 1.0
    return G1, np.einsum("...ij,...j->...i", P1, early.Gamma) * kc_true


def lattice_orbit(
    design: Design, feedforward: bool, theta: Any, *, k_x: Any = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The tip's quasi-static offset ``e(theta)`` from ``x*`` along the lattice and its velocity ``v/v*``.

    Force balance at ``v = v*`` with ``xhat = x`` and a constant integral term ``c0``::

        (k_c' + kappa k_x) e - kappa ff F_f2 sin(theta + 2 pi e/a) + F_f2' sin(theta + Dphi + 2 pi e/a') = c0,

    ``c0`` such that the mean of ``e`` over the phases (the last axis of ``theta``) is zero
    (integral action). With the feed-forward on and a nominal plant ``e = 0``. The solution is
    unique when the left side increases in ``e``, ``k_c' + kappa k_x > |kappa_p e^{i Dphi} - kappa ff
    kappa_L|`` (Prandtl-Tomlinson); otherwise ``e = 0`` and ``ok`` is False there. Bisection to
    rounding level; ``v/v* = 1 + (2 pi/a) de/dtheta`` by implicit differentiation.

    Parameters
    ----------
    design : Design
    feedforward : bool
    theta : array_like
        Reference phases ``2 pi x*/a``; the last axis spans the period.
    k_x : array_like, optional
        Proportional gain(s), broadcast against ``theta[..., :1]`` (default the design's).

    Returns
    -------
    offset, v_ratio, ok : ndarray
        Broadcast shape; ``ok`` without the phase axis.
    """
    tp, p = design.true_plant(), design.plant
    th = np.asarray(theta, dtype=float)
    kx = np.asarray(design.controller.k_x if k_x is None else k_x, dtype=float)
    shape = np.broadcast_shapes(th.shape, kx.shape)
    th = np.broadcast_to(th, shape)
    kap = tp.k_c / p.k_c
    dphi = design.uncertainty.Dphi if design.uncertainty is not None else 0.0
    A1 = kap * (p.F_f2 if feedforward else 0.0)
    A2 = tp.F_f2
    S = np.broadcast_to(tp.k_c + kap * kx, shape)
    curv = abs(A2 * 2 * math.pi / tp.a * complex(math.cos(dphi), math.sin(dphi)) - A1 * 2 * math.pi / p.a)
    if A1 == A2 == 0.0 or (A1 == A2 and dphi == 0.0 and tp.a == p.a):
        return np.zeros(shape), np.ones(shape), np.ones(shape[:-1], dtype=bool)
    ok = S[..., 0] > curv
    B = A1 + A2

    bq, bp = 2 * math.pi / p.a, 2 * math.pi / tp.a

    def h_and_slope(e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ph1, ph2 = th + bq * e, th + dphi + bp * e
        h = S * e - A1 * np.sin(ph1) + A2 * np.sin(ph2)
        return h, S - A1 * bq * np.cos(ph1) + A2 * bp * np.cos(ph2)

    tol = 1e-15 * B / float(np.min(S))

    def solve(c0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Safeguarded Newton for ``h(e) = c0`` (``h`` increasing; bracket ``(c0 -+ B)/S``)."""
        lo, hi = (c0[..., None] - B) / S, (c0[..., None] + B) / S
        e = 0.5 * (lo + hi)
        for _ in range(100):
            h, slope = h_and_slope(e)
            r = h - c0[..., None]
            hi, lo = np.where(r > 0, e, hi), np.where(r > 0, lo, e)
            with np.errstate(divide="ignore", invalid="ignore"):
                en = e - r / slope
            en = np.where((en > lo) & (en < hi), en, 0.5 * (lo + hi))
            done = np.max(np.abs(en - e)) <= tol
            e = en
            if done:
                break
        return e, h_and_slope(e)[1]

    c0 = np.zeros(shape[:-1])
    for _ in range(100):  # Newton on the mean: d mean(e)/d c0 = mean(1/h_e) > 0
        e, slope = solve(c0)
        m = e.mean(axis=-1)
        c0 = c0 - m / np.mean(1.0 / slope, axis=-1)
        if np.max(np.abs(m)) <= tol:
            break
    e = np.where(ok[..., None], e, 0.0)
    ph1, ph2 = th + 2 * math.pi * e / p.a, th + dphi + 2 * math.pi * e / tp.a
    h_th = -A1 * np.cos(ph1) + A2 * np.cos(ph2)
    h_e = S - A1 * (2 * math.pi / p.a) * np.cos(ph1) + A2 * (2 * math.pi / tp.a) * np.cos(ph2)
    with np.errstate(divide="ignore", invalid="ignore"):
        v = np.where(ok[..., None], 1.0 - (2 * math.pi / p.a) * h_th / h_e, 1.0)
    return e, v, ok


def frozen_maps(
    design: Design,
    choice: EstimatorChoice,
    law: FeedbackLaw,
    Ts: float,
    theta: Any,
    *,
    k_x: Any = None,
    k_I: Any = None,
    orbit: tuple | None = None,
) -> tuple[LoopMaps, np.ndarray]:
    """Maps at frozen reference phases ``theta`` (last axis), linearized on the lattice orbit.

    ``k_x``, ``k_I`` (arrays broadcast against ``theta[..., :1]``) override the design's gains;
    ``orbit`` is a precomputed :func:`lattice_orbit` of the same phases (e.g. of a whole period
    when ``theta`` is a slice of it). Returns the maps and the orbit's ``ok`` flag.
    """
    th = np.asarray(theta, dtype=float)
    offset, v_ratio, ok = orbit if orbit is not None else lattice_orbit(design, law.feedforward, th, k_x=k_x)
    lc = law.coefficients(design, Ts=Ts)
    kx = np.asarray(design.controller.k_x if k_x is None else k_x, dtype=float)
    th_c = th + 2 * math.pi * offset / design.plant.a
    dphi = design.uncertainty.Dphi if design.uncertainty is not None else 0.0
    est = choice.linear_model(design, Ts=Ts, theta=th_c)
    gain = lc.F_ff * (2.0 * math.pi / lc.a) * np.cos(th_c) - kx
    maps = closed_loop_maps(
        design,
        est,
        gain,
        Ts=Ts,
        theta_p=th + dphi + 2 * math.pi * offset / design.true_plant().a,
        v_ratio=v_ratio,
        k_I=k_I,
    )
    return maps, ok


def spectral_radius(M: np.ndarray) -> np.ndarray:
    """Largest eigenvalue modulus per matrix of a stack (``inf`` where not finite)."""
    out = np.full(M.shape[:-2], np.inf)
    ok = np.all(np.isfinite(M), axis=(-2, -1))
    if np.any(ok):
        out[ok] = np.abs(np.linalg.eigvals(M[ok])).max(axis=-1)
    return out


def dlyap_balanced(M: np.ndarray, V: np.ndarray) -> np.ndarray:
    """``P = M P M^T + V`` by ``control.dlyap`` on a power-of-two balanced realization.

    A loop marginal to working precision (an eigenvalue 1 - 1e-300 from ``k_I = 1e-300``: the solve
    is singular) has no finite stationary covariance: every entry is ``inf`` then.
    """
    import control  # heavy (1.5 s): imported lazily everywhere

    _, (d, _) = matrix_balance(M, permute=False, separate=True)
    Ms = M * (d[None, :] / d[:, None])
    Vs = V / np.outer(d, d)
    with warnings.catch_warnings():
        warnings.simplefilter("error", LinAlgWarning)
        try:
            Ps = control.dlyap(Ms, 0.5 * (Vs + Vs.T))
        except (LinAlgWarning, LinAlgError):
            return np.full(M.shape, np.inf)
    return 0.5 * (Ps + Ps.T) * np.outer(d, d)


def continuous_max_real(
    design: Design, feedforward: bool, theta: Any, *, k_x: Any = None, k_I: Any = None
) -> np.ndarray:
    """Largest real part [1/s] of the continuous loop ``(e, w, q)`` with ``xhat = x`` at phases ``theta``.

    ``m dw = (kappa g(theta) - K_p(theta + Dphi)) e - c' w - kappa k_I q``, ``kappa = k_c'/k_c``, at
    ``x = x*``; with the feed-forward on and a nominal plant it is the paper's cubic. Arrays broadcast.
    """
    tp, p, c = design.true_plant(), design.plant, design.controller
    kx = np.asarray(c.k_x if k_x is None else k_x, dtype=float)
    kI = np.asarray(c.k_I if k_I is None else k_I, dtype=float)
    th = np.asarray(theta, dtype=float)
    dphi = design.uncertainty.Dphi if design.uncertainty is not None else 0.0
    shape = np.broadcast_shapes(kx.shape, kI.shape, th.shape)
    kap = tp.k_c / p.k_c
    g = (p.F_f2 * 2 * math.pi / p.a if feedforward else 0.0) * np.cos(th) - kx
    Kp = tp.k_c + (2 * math.pi * tp.F_f2 / tp.a) * np.cos(th + dphi)
    lf = tp.F_f1 / (design.motion.v_star * tp.m)
    A = np.zeros(shape + (3, 3))  # states (e, w/lf, q lf): couplings of one order
    A[..., 0, 1] = lf
    A[..., 1, 0] = np.broadcast_to((kap * g - Kp) / (tp.m * lf), shape)
    A[..., 1, 1] = -lf
    A[..., 1, 2] = np.broadcast_to(-kap * kI / (tp.m * lf * lf), shape)
    A[..., 2, 0] = lf
    return np.linalg.eigvals(A).real.max(axis=-1)


def frozen_radius(
    design: Design, choice: EstimatorChoice, law: FeedbackLaw, Ts: float, n_phases: int
) -> tuple[np.ndarray, np.ndarray]:
    """Spectral radius of the frozen-phase maps at ``n_phases`` phases over ``[0, 2 pi)``, and those phases.

    One phase when neither the model nor the true plant has a lattice (every phase is the same
    loop). This is :attr:`nanofb.analysis.SampledLoopResult.radius` without the rest of the analysis.
    """
    if not (Ts > 0 and math.isfinite(Ts)):
        raise DesignError("controller.Ts", f"must be a positive number of seconds, got {Ts!r}")
    if design.plant.F_f2 == 0.0 and design.true_plant().F_f2 == 0.0:
        n_phases = 1
    theta = 2.0 * math.pi * np.arange(n_phases) / n_phases
    maps, _ = frozen_maps(design, choice, law, Ts, theta)
    return spectral_radius(maps.M), theta


def settled_map(design: Design, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """The sample-to-sample map ``(A, B)`` of the tracking error when the tip settles within a sample.

    Nominal gains and ``k_c`` (the controller's values): ``e_{k+1} = -(k_x/k_c) e_k + w_k`` for
    ``k_I = 0``; with the trapezoidal integral state ``r``,
    ``A = [[-(g + h Ts/2), -h], [Ts, 1]]``, ``g = k_x/k_c``, ``h = k_I/k_c``, ``B = (1, 0)``.
    """
    c, k_c = design.controller, design.plant.k_c
    g, h = c.k_x / k_c, c.k_I / k_c
    if h == 0.0:
        return np.array([[-g]]), np.array([1.0])
    return np.array([[-(g + 0.5 * h * Ts), -h], [Ts, 1.0]]), np.array([1.0, 0.0])
