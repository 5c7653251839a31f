"""Stationary covariance and the periodic steady state of the error system.

* :func:`stationary_covariance` -- frozen-time covariance of the full error
  system with the integrator, ``control.lyap`` on the graded realization with
  one extended-precision refinement step.
* :func:`periodic_response` -- with uncertainty, the drift ``w0(theta, theta_p)``
  and ``A(theta)`` are periodic in time; the linearization then has a periodic
  steady state: a mean tracking error ``E dx(t)`` whose constant part the
  integrator removes (``dq/dt = dx + dxhat`` has zero mean on a periodic orbit)
  but whose periodic part remains, and a periodic covariance ``P(t)``. Both are
  computed over one lattice period from the sub-interval propagators: ``exp``
  of the augmented matrix ``[[A h, w0 h], [0, 0]]`` for the mean, and for the
  noise ``Q = int_0^h exp(A s) G G^T exp(A^T s) ds`` by Van Loan's block
  exponential on ``h/2**k`` followed by ``k`` doublings
  ``Q(2 tau) = Q(tau) + Phi(tau) Q(tau) Phi(tau)^T`` (never exponentiating
  ``+A``, which would overflow on the fast velocity mode). The periodic state
  and covariance then follow from ``(I - M) x0 = r`` and the discrete Lyapunov
  equation ``P0 = M P0 M^T + W``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .._params import Design
from ..html import result_html
from ..plot import plot_covariance, plot_periodic
from ..symbolic import error_system, lyapunov_covariance
from ._expm import expm_batch
from ._floquet import _batch, periodic_matrix
from ._statespace import ORDER, IllConditionedLyapunov, design_values, error_realization

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = ["CovarianceResult", "stationary_covariance", "PeriodicResult", "periodic_response"]


@dataclass(frozen=True)
class CovarianceResult:
    """Stationary covariance of the linearized error system at a frozen phase.

    Attributes
    ----------
    P : ndarray
        ``(4, 4)`` covariance of the states ``(dx, dv, dxhat, q)`` (nm, nm/s, nm, nm s).
    paper : dict
        The paper's ``Stationary variances under the white noise``,
        ``{"V_x": nm**2, "V_v": nm**2/s**2}`` (ideal estimator, no integrator).
    theta : float
        Controller phase of the frozen system [rad].
    method : str
        ``"lyap"`` (``control.lyap`` on the scaled realization) or ``"closed form"``
        (the symbolic Lyapunov solution, used when the eigenvalues span more
        than double precision separates; see :class:`IllConditionedLyapunov`).
    """

    _repr_html_ = result_html  # Jupyter: a table of the fields

    P: np.ndarray
    paper: dict
    theta: float
    method: str = "lyap"

    @property
    def V_x(self) -> float:
        """Position variance [nm**2]."""
        return float(self.P[0, 0])

    @property
    def V_v(self) -> float:
        """Velocity variance [nm**2/s**2]."""
        return float(self.P[1, 1])

    @property
    def sigma_x(self) -> float:
        """Position standard deviation [nm]."""
        return math.sqrt(self.V_x)

    @property
    def sigma_v(self) -> float:
        """Velocity standard deviation [nm/s]."""
        return math.sqrt(self.V_v)

    def plot(self, ax: Axes | None = None) -> Any:
        """Bars of sigma_x, sigma_v against the paper's closed forms; returns a plot handle."""
        return plot_covariance(self, ax=ax)


def stationary_covariance(design: Design, *, theta: float = 0.0, uncertain: bool | None = None,
                          **gains: float) -> CovarianceResult:
    """Stationary covariance of the frozen-time error system (with ``k_I``).

    Parameters
    ----------
    design : Design
    theta : float, optional
        Controller lattice phase (``theta_p = theta + Dphi``); the nominal
        covariance does not depend on it (the estimator error is noise-free).
    uncertain : bool, optional
        Use the design's signed uncertainty (default: iff it has one).
    **gains : float
        Gain overrides.

    Returns
    -------
    CovarianceResult

    Raises
    ------
    ValueError
        If the frozen system is not asymptotically stable.

    Examples
    --------
    >>> from nanofb import PRESETS
    >>> from nanofb.analysis import stationary_covariance
    >>> round(stationary_covariance(PRESETS["paper-feedback"]).sigma_x, 4)
    0.05
    """
    r = error_realization(design, theta=theta, uncertain=uncertain, **gains)
    poles = r.poles()
    if not poles.real.max() < 0:
        raise ValueError(f"frozen system not asymptotically stable (max Re pole {poles.real.max():.3g} 1/s): "
                         "no stationary covariance")
    values = design_values(design, theta=theta, **gains)
    Pp = lyapunov_covariance("paper").numeric(values)
    paper = {"V_x": float(Pp[0, 0]), "V_v": float(Pp[1, 1])}
    try:
        return CovarianceResult(r.covariance(), paper, float(theta))
    except IllConditionedLyapunov:
        unc = uncertain if uncertain is not None else design.uncertainty is not None
        full = lyapunov_covariance("full", uncertain=bool(unc)).numeric(values)
        P = np.zeros((4, 4))
        P[np.ix_([0, 1, 3], [0, 1, 3])] = full
        return CovarianceResult(P, paper, float(theta), "closed form")


@dataclass(frozen=True)
class PeriodicResult:
    """Periodic steady state of the linearization over one lattice period.

    Attributes
    ----------
    t : ndarray
        ``(N + 1,)`` times [s] from 0 to the period ``a/v*``.
    mean : ndarray
        ``(N + 1, 4)`` periodic mean of ``(dx, dv, dxhat, q)`` (``E dx`` [nm] in column 0).
    P : ndarray
        ``(N + 1, 4, 4)`` periodic covariance.
    n_sub : int
    """

    _repr_html_ = result_html  # Jupyter: a table of the fields

    t: np.ndarray
    mean: np.ndarray
    P: np.ndarray
    n_sub: int

    @property
    def period(self) -> float:
        """[s]."""
        return float(self.t[-1])

    @property
    def dc_error(self) -> float:
        """Time average of ``E dx`` over the period [nm] (zero with integral action)."""
        return float(np.trapezoid(self.mean[:, 0], self.t) / self.period)

    @property
    def rms_error(self) -> float:
        """RMS over the period of the periodic part of ``E dx`` [nm]."""
        ac = self.mean[:, 0] - self.dc_error
        return float(math.sqrt(np.trapezoid(ac**2, self.t) / self.period))

    @property
    def peak_to_peak(self) -> float:
        """Peak-to-peak of ``E dx`` over the period [nm]."""
        return float(np.ptp(self.mean[:, 0]))

    @property
    def sigma_x(self) -> np.ndarray:
        """Position standard deviation over the period [nm]."""
        return np.sqrt(self.P[:, 0, 0])

    def plot(self, ax: Axes | None = None) -> Any:
        """Mean tracking error with a +-sigma band over one period; returns a plot handle."""
        return plot_periodic(self, ax=ax)


def _affine_phase(fun: Any, shape: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    th = np.array([0.0, 0.5 * math.pi, math.pi, 1.5 * math.pi])
    f = np.broadcast_to(fun(th), (4,) + shape)
    if np.any(np.abs(f[0] + f[2] - f[1] - f[3]) > 1e-9 * (np.abs(f).max(axis=0) + 1e-300)):
        raise ArithmeticError("w0 is not affine in cos/sin(theta) for a locked plant phase")
    return 0.25 * f.sum(axis=0), 0.5 * (f[0] - f[2]), 0.5 * (f[1] - f[3])


def _noise_propagators(A: np.ndarray, GG: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """``Phi = exp(A h)`` and ``Q = int_0^h exp(A s) GG exp(A^T s) ds`` for a stack ``A (N, n, n)``."""
    n = A.shape[-1]
    norm = np.abs(A).sum(axis=-2).max() * h
    k = max(0, int(math.ceil(math.log2(max(norm, 1e-300) / 0.5))))
    tau = h / 2.0**k
    blk = np.zeros(A.shape[:-2] + (2 * n, 2 * n))
    blk[..., :n, :n] = -A * tau
    blk[..., :n, n:] = GG * tau
    blk[..., n:, n:] = np.swapaxes(A, -1, -2) * tau
    C = expm_batch(blk)
    Phi = np.swapaxes(C[..., n:, n:], -1, -2)
    Q = Phi @ C[..., :n, n:]
    for _ in range(k):
        Q = Q + Phi @ Q @ np.swapaxes(Phi, -1, -2)
        Phi = Phi @ Phi
    return Phi, 0.5 * (Q + np.swapaxes(Q, -1, -2))


def periodic_response(design: Design, *, n_sub: int = 256, **gains: float) -> PeriodicResult:
    """Periodic mean tracking error and covariance of the realization over one period.

    Parameters
    ----------
    design : Design
        The signed uncertainty is the realization; ``theta = 2 pi v* t/a``,
        ``theta_p = theta + Dphi`` (short-travel linearization).
    n_sub : int, optional
        Sub-intervals (piecewise-constant midpoint values, order 2).
    **gains : float
        Gain overrides.

    Returns
    -------
    PeriodicResult

    Raises
    ------
    ValueError
        If the periodic system is not asymptotically stable (no periodic steady state).
    """
    import scipy.linalg as sl  # ~0.3 s to import: kept out of `nanofb --help` (cli imports analysis)

    es = error_system(design.uncertainty is not None)
    A_fun, period, s = periodic_matrix(design, **gains)
    _, g = _batch(gains)
    idx = list(ORDER)
    w_c = _affine_phase(lambda th: es.w0_numeric(design_values(design, theta=th, **g)), (4,))
    G = np.broadcast_to(es.G_numeric(design_values(design, theta=0.0, **g)), (4,))
    Gs = (G / s)[idx]
    h = period / n_sub
    tm = (np.arange(n_sub) + 0.5) * h
    A = A_fun(tm)  # (N, 4, 4) scaled
    wt = 2 * math.pi * tm / period
    w = (w_c[0] + np.cos(wt)[:, None] * w_c[1] + np.sin(wt)[:, None] * w_c[2]) / s
    w = w[:, idx]
    aug = np.zeros((n_sub, 5, 5))
    aug[:, :4, :4] = A * h
    aug[:, :4, 4] = w * h
    E = expm_batch(aug)
    Phi, Gam = E[:, :4, :4], E[:, :4, 4]
    _, Q = _noise_propagators(A, np.outer(Gs, Gs), h)
    M, r, W = np.eye(4), np.zeros(4), np.zeros((4, 4))
    for k in range(n_sub):
        M, r, W = Phi[k] @ M, Phi[k] @ r + Gam[k], Phi[k] @ W @ Phi[k].T + Q[k]
    mu = np.linalg.eigvals(M)
    if not np.abs(mu).max() < 1.0:
        raise ValueError(f"no periodic steady state: Floquet spectral radius {np.abs(mu).max():.4g} >= 1")
    x = np.empty((n_sub + 1, 4))
    P = np.empty((n_sub + 1, 4, 4))
    x[0] = np.linalg.solve(np.eye(4) - M, r)
    P[0] = sl.solve_discrete_lyapunov(M, W)
    for k in range(n_sub):
        x[k + 1] = Phi[k] @ x[k] + Gam[k]
        P[k + 1] = Phi[k] @ P[k] @ Phi[k].T + Q[k]
    inv = np.argsort(ORDER)
    mean = x[:, inv] * s
    Pp = P[:, inv][:, :, inv] * s[:, None] * s[None, :]
    return PeriodicResult(np.arange(n_sub + 1) * h, mean, 0.5 * (Pp + np.swapaxes(Pp, -1, -2)), int(n_sub))

