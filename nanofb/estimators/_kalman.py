"""``kalman``: a steady-state discrete Kalman filter of the sampled tip.

Model (what the filter knows; nominal parameters). States, in deviations from the sliding
reference: ``e = x - x*``, ``w = v - v*``, ``s = int e dt`` over the current interval (the
integrate-and-dump measurement reads ``y_k = u_{k-1} - F_m,k/k_c = x*_k - v* Ts/2 + s_k/Ts +
noise``, modelled exactly), and optionally an unknown constant force ``d`` (random walk of
intensity ``disturbance`` [nN^2/s]; off by default). Between samples::

    m dw = [k_c (u_{k-1} - x*(t) - e) - F_mean - c w - F_lat(t) + d] dt + sqrt(D_xi) dW,
    F_lat(t) = F_f2 sin(phi) + (2 pi F_f2/a) cos(phi) v* (t - t_{k-1}),   phi = 2 pi xhat_{k-1}/a,

``c = F_f1/v*`` (friction linearized at ``v*``). The prediction is the exact sampled solution
(:func:`~nanofb.estimators.zoh_ramp_noise`) of the spring-only tip driven by the held force and
the known ramps (the held command against the moving ``x*``, the lattice force along the
reference motion), i.e. the lattice enters as a *known nonlinear force* at the estimate, as in
a constant-gain extended Kalman filter. Measurement noise ``D_eta/(Ts k_c^2)`` in ``y``.

Gain. The lattice curvature ``(2 pi F_f2/a) cos(2 pi x/a)`` changes the tip's stiffness with
the phase; for the paper's plant from ``+378`` to ``-376 N/m``: at ``cos = -1`` the tip is
locally unstable (rate ``(2 pi F_f2/a - k_c) v*/F_f1 = 1128 /s``). The estimation error obeys
the true local dynamics whatever the control (separation), so a gain designed without the
curvature (tiny for weak thermal noise) lets the error grow at the unstable phases. The gain is
therefore designed (``control.dlqe``) on the exact ZOH discretization, with Van Loan process
noise, of the tip with stiffness ``k_c + (2 pi F_f2/a) cos(design_phase)``; the default
``design_phase = pi`` (the least stable frozen phase) gives a filter whose error is stable at
every frozen phase, at the price of the noise an unstable mode forces on any estimator
(Kalman-Bucy: ``Var >= 2 lambda D_eta/k_c^2`` for a mode growing at ``lambda``).
``design_phase = None`` designs on the spring alone. The integrator ``q`` of the law is not a
filter state: it is the controller's own memory, known exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, ClassVar

import numpy as np

from .._params import Design, DesignError
from ._base import EstimatorChoice, LinearEstimator, check_number, position_reading, steady_force
from ._discretize import tip_matrices, zoh_ramp_noise

__all__ = ["Kalman", "KalmanCoefficients", "sampled_model"]


def _pow2(x: float) -> float:
    return float(2.0 ** np.round(np.log2(x)))


def sampled_model(
    design: Design, *, Ts: float, K: float, D_xi: float, disturbance: float | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Exact sampled filter model with stiffness ``K``: ``Phi, Gamma, Ramp, Q`` and the state scales.

    States ``(e, w, s)`` or ``(e, w, s, d)``; ``Phi``'s ``s`` column is zero (``s`` restarts).
    """
    p = design.plant
    c = p.F_f1 / design.motion.v_star
    A3, b3 = tip_matrices(m=p.m, c=c, K=K)
    Kabs = abs(K) or p.k_c
    wscale = _pow2(math.sqrt(Kabs / p.m))
    scales = [1.0, wscale, _pow2(Ts)]
    n = 3 if disturbance is None else 4
    A = np.zeros((n, n))
    A[:3, :3] = A3
    GG = np.zeros((n, n))
    GG[1, 1] = D_xi / p.m**2
    if disturbance is not None:
        A[:3, 3] = b3  # the unknown force acts like the input force
        GG[3, 3] = disturbance
        scales.append(_pow2(Kabs))
    b = np.zeros(n)
    b[:3] = b3
    s = np.asarray(scales)
    Phi, Gam, Ramp, Q = zoh_ramp_noise(A, b, GG, float(Ts), s)
    Phi[:, 2] = 0.0
    return Phi, Gam, Ramp, Q, s


@dataclass(frozen=True)
class KalmanCoefficients:
    """Numbers of the filter (internal units); states ``(e, w, s[, d])``.

    ``Phi, Gamma, Ramp`` predict with the spring-only model; ``L`` is the filtered-form gain
    (``z_k = z_k^- + L (ye_k - s_k^-/Ts)``); ``P_prior``, ``P_post`` the design's steady-state
    error covariances at the design phase.
    """

    Phi: np.ndarray
    Gamma: np.ndarray
    Ramp: np.ndarray
    L: np.ndarray
    P_prior: np.ndarray
    P_post: np.ndarray
    k_c: float
    F_mean: float
    F_f2: float
    a: float
    v_star: float
    Ts: float

    def arrays(self) -> dict[str, np.ndarray]:
        """The coefficients as float64 arrays (scalars as shape ``(1,)``)."""
        return {k: np.atleast_1d(np.asarray(v, dtype=float)).copy() for k, v in self.__dict__.items()}

    @property
    def n_states(self) -> int:
        """3, or 4 with the disturbance state."""
        return int(self.Phi.shape[0])

    def initial_state(self, xhat0: np.ndarray) -> np.ndarray:
        """Filter state ``(n, P)`` at ``t = 0`` for the initial estimate (``w = s = d = 0``)."""
        z = np.zeros((self.n_states, np.size(xhat0)))
        z[0] = xhat0
        return z

    def update(
        self, z: np.ndarray, F_m: np.ndarray, u_prev: np.ndarray, t: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """One sample at ``t = t_k``: ``(z_k, xhat_k)`` from ``z_{k-1}`` (``(n, P)``), F_m,k and u_{k-1}."""
        y = position_reading(F_m, u_prev, self.k_c)
        vT = self.v_star * self.Ts
        xs = self.v_star * t
        xs_prev = xs - vT
        ph = (2.0 * math.pi / self.a) * (xs_prev + z[0])
        with np.errstate(over="ignore", invalid="ignore"):  # a diverged path (flagged by the kernel) is inf
            sin, cos = np.sin(ph), np.cos(ph)
        f0 = self.k_c * (u_prev - xs_prev) - self.F_mean - self.F_f2 * sin
        f1 = -(self.k_c + (2.0 * math.pi / self.a) * self.F_f2 * cos) * self.v_star
        # Phi z summed over j = 0 .. n-1 in order, elementwise: not a BLAS product, whose rounding
        # (FMA, blocking) depends on the library and on the number of paths; the compiled kernel
        # (nanofb.sim._kestimators) performs these same operations
        col = (slice(None),) + (None,) * (np.ndim(z) - 1)
        pz = self.Phi[:, 0][col] * z[0]
        for j in range(1, self.n_states):
            pz = pz + self.Phi[:, j][col] * z[j]
        zp = pz + self.Gamma[col] * f0 + self.Ramp[col] * f1
        innov = (y - xs + 0.5 * vT) - zp[2] / self.Ts
        zn = zp + self.L[col] * innov
        return zn, xs + zn[0]


@lru_cache(maxsize=256)
def _designed(choice: Kalman, design: Design, Ts: float) -> KalmanCoefficients:
    return choice._design(design, Ts)


@dataclass(frozen=True)
class Kalman(EstimatorChoice):
    """Steady-state Kalman filter of the sampled tip (see the module docstring).

    Parameters
    ----------
    design_phase : float or None
        Lattice phase [rad] whose curvature the gain is designed for; ``None``: the spring alone.
    disturbance : float or None
        Random-walk intensity [nN^2/s] of an estimated unknown constant force; ``None``: no such state.
    D_xi, D_eta : float or None
        Noise strengths [nN^2 s] for the design; default the plant's.
    """

    design_phase: float | None = math.pi
    disturbance: float | None = None
    D_xi: float | None = None
    D_eta: float | None = None
    name: ClassVar[str] = "kalman"

    def __post_init__(self) -> None:
        check_number("kalman", "kalman_design_phase", self.design_phase, rule="any", allow_none=True)
        check_number("kalman", "kalman_disturbance", self.disturbance, rule="positive", allow_none=True)
        check_number("kalman", "kalman_D_xi", self.D_xi, rule="nonnegative", allow_none=True)
        check_number("kalman", "kalman_D_eta", self.D_eta, rule="positive", allow_none=True)

    def coefficients(self, design: Design, *, Ts: float) -> KalmanCoefficients:
        """Design the gain at ``Ts`` (``control.dlqe`` on the scaled model; cached, read-only arrays)."""
        return _designed(self, design, float(Ts))

    def _design(self, design: Design, Ts: float) -> KalmanCoefficients:
        import control  # heavy (1.5 s): kept out of ``import nanofb.sim``

        p = design.plant
        D_xi = p.D_xi if self.D_xi is None else self.D_xi
        D_eta = p.D_eta if self.D_eta is None else self.D_eta
        if not D_eta > 0:
            raise DesignError(
                "plant.D_eta", "the kalman estimator needs measurement noise D_eta > 0 to design on"
            )
        curv = 2.0 * math.pi * p.F_f2 / p.a
        K_design = p.k_c + (0.0 if self.design_phase is None else curv * math.cos(self.design_phase))
        Phi, Gam, Ramp, _, _ = sampled_model(design, Ts=Ts, K=p.k_c, D_xi=D_xi, disturbance=self.disturbance)
        Phd, _, _, Qd, s = sampled_model(design, Ts=Ts, K=K_design, D_xi=D_xi, disturbance=self.disturbance)
        n = Phi.shape[0]
        H = np.zeros((1, n))
        H[0, 2] = 1.0 / Ts
        R = np.array([[D_eta / (Ts * p.k_c**2)]])
        Ps_ = control.dlqe(
            Phd * (s[None, :] / s[:, None]), np.eye(n), H * s[None, :], Qd / np.outer(s, s), R
        )[1]
        P = 0.5 * (Ps_ + Ps_.T) * np.outer(s, s)
        L = (P @ H.T / (H @ P @ H.T + R)).ravel()
        P_post = (np.eye(n) - np.outer(L, H)) @ P
        arrays = [Phi, Gam, Ramp, L, P, 0.5 * (P_post + P_post.T)]
        for arr in arrays:
            arr.setflags(write=False)
        return KalmanCoefficients(
            *arrays,
            k_c=p.k_c,
            F_mean=steady_force(design),
            F_f2=p.F_f2,
            a=p.a,
            v_star=design.motion.v_star,
            Ts=float(Ts),
        )

    def linear_model(
        self, design: Design, *, Ts: float, theta: Any = 0.0, coefficients: KalmanCoefficients | None = None
    ) -> LinearEstimator:
        """Linearization of :meth:`KalmanCoefficients.update` at the phase(s) ``theta``."""
        k = coefficients if coefficients is not None else self.coefficients(design, Ts=Ts)
        th = np.asarray(theta, dtype=float)
        n = k.n_states
        bq = 2.0 * math.pi / k.a
        df0 = -k.F_f2 * bq * np.cos(th)  # d f0 / d eh_{k-1}
        df1 = k.F_f2 * bq * bq * np.sin(th) * k.v_star  # d f1 / d eh_{k-1}
        Ap = np.broadcast_to(k.Phi, th.shape + (n, n)).copy()
        Ap[..., :, 0] += k.Gamma * df0[..., None] + k.Ramp * df1[..., None]
        H = np.zeros(n)
        H[2] = 1.0 / k.Ts
        IL = np.eye(n) - np.outer(k.L, H)
        A = IL @ Ap
        B = np.zeros(th.shape + (n, 4))
        B[..., :, 0] = k.L
        B[..., :, 1] = IL @ (k.Gamma * k.k_c)
        return LinearEstimator(
            A=A, B=B, C=A[..., :1, :].copy(), D=B[..., :1, :].copy(), Ts=float(Ts), name=self.label()
        )
