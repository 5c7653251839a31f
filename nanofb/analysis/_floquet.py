"""Floquet multipliers of the time-periodic linearization (monodromy by matrix exponentials).

With uncertainty the error-system matrix depends on the lattice phases, which
advance in time: ``theta = 2 pi v* t/a``. In the short-travel linearization
``theta_p = theta + Dphi`` (the paper's; with ``Da != 0`` the true system is
quasi-periodic with the two periods ``a/v*`` and ``(a + Da)/v*``), ``A(t)`` has
period ``P = a/v*``. The monodromy ``M = Phi(P, 0)`` is the ordered product of
step propagators over ``n_sub`` sub-intervals:

``"midpoint"``
    ``exp(h A(t_k + h/2))`` (exponential midpoint rule, order 2).
``"cf4"``
    the commutator-free fourth-order Magnus method of Blanes and Moan,
    ``exp(h (a2 A1 + a1 A2)) exp(h (a1 A1 + a2 A2))`` with ``A1, A2`` at the
    Gauss points and ``a1,2 = 1/4 +- sqrt(3)/6``.

Each factor is the exact exponential of a constant matrix, so the fast
velocity mode (``exp(-F_f1 h/(m v*))``, i.e. ``exp(-1e7)`` per step) is damped,
never amplified: the product is stable at any step. The multipliers are the
eigenvalues of ``M``; ``log|det M| = int_0^P tr A dt`` (Liouville) is checked
when ``det M`` is representable (it is not for the stiff physical system, where
``int tr A = -F_f1 P/(m v*)``, about ``-5.6e8``).

References
----------
.. [1] S. Blanes and P. C. Moan, "Fourth- and sixth-order commutator-free Magnus
   integrators for linear and non-linear dynamical systems", Appl. Numer. Math.
   56 (2006) 1519-1537.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .._config import progress_bar
from .._params import Design
from ..html import result_html
from ..plot import plot_multipliers
from ..symbolic import error_system
from ._expm import expm_batch
from ._statespace import design_values, graded_scales, scale_matrix

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = [
    "FloquetMethod",
    "FLOQUET_METHODS",
    "monodromy",
    "FloquetResult",
    "floquet_from_matrix",
    "floquet",
    "periodic_matrix",
    "frozen_hurwitz_min",
]

_SQ3 = math.sqrt(3.0)


def _midpoint(A_fun: Callable, t0: np.ndarray, h: float) -> np.ndarray:
    return expm_batch(h * A_fun(t0 + 0.5 * h))


def _cf4(A_fun: Callable, t0: np.ndarray, h: float) -> np.ndarray:
    c = _SQ3 / 6.0
    a1, a2 = 0.25 + c, 0.25 - c
    A1, A2 = A_fun(t0 + (0.5 - c) * h), A_fun(t0 + (0.5 + c) * h)
    return expm_batch(h * (a2 * A1 + a1 * A2)) @ expm_batch(h * (a1 * A1 + a2 * A2))



@dataclass(frozen=True)
class FloquetMethod:
    """A propagator over one sub-interval: ``step(A_fun, t0, h) -> exp`` factors, of ``order``."""

    name: str
    order: int
    step: Callable[[Callable, np.ndarray, float], np.ndarray]


#: The propagators ``method=`` selects from (a callable like their ``step`` is accepted too).
FLOQUET_METHODS: dict[str, FloquetMethod] = {
    "midpoint": FloquetMethod("midpoint", 2, _midpoint),
    "cf4": FloquetMethod("cf4", 4, _cf4),
}


def _ordered_product(E: np.ndarray) -> np.ndarray:
    """``E[..., N-1] @ ... @ E[..., 0]`` by pairwise reduction over axis -3."""
    while E.shape[-3] > 1:
        n = E.shape[-3]
        pairs = E[..., 1 : n - n % 2 : 2, :, :] @ E[..., 0 : n - n % 2 : 2, :, :]
        E = np.concatenate([pairs, E[..., n - 1 :, :, :]], axis=-3) if n % 2 else pairs
    return E[..., 0, :, :]


def _scaled_product(E: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Like :func:`_ordered_product` but renormalized: returns ``(M, log_s)`` with product ``exp(log_s) M``.

    Each partial product is divided by its largest entry, so a strongly
    unstable monodromy (multipliers beyond the float range) stays finite.
    """
    log_s = np.zeros(E.shape[:-3])
    while E.shape[-3] > 1:
        n = E.shape[-3]
        pairs = E[..., 1 : n - n % 2 : 2, :, :] @ E[..., 0 : n - n % 2 : 2, :, :]
        E = np.concatenate([pairs, E[..., n - 1 :, :, :]], axis=-3) if n % 2 else pairs
        norm = np.abs(E).max(axis=(-2, -1))
        norm = np.where(norm > 0, norm, 1.0)
        E = E / norm[..., None, None]
        log_s = log_s + np.log(norm).sum(axis=-1)
    return E[..., 0, :, :], log_s


def monodromy(A_fun: Callable[[np.ndarray], np.ndarray], period: float, *, n_sub: int = 64,
              method: str | Callable = "cf4") -> np.ndarray:
    """Monodromy matrix ``Phi(period, 0)`` of ``dX/dt = A(t) X``.

    Parameters
    ----------
    A_fun : callable
        ``A_fun(t)`` for a 1-D array ``t`` of shape ``(N,)`` returns ``(..., N, n, n)``
        (a leading batch of systems is allowed).
    period : float
    n_sub : int, optional
        Number of sub-intervals.
    method : {"midpoint", "cf4"} or callable, optional
        A :data:`FLOQUET_METHODS` key or a function like their ``step``.

    Returns
    -------
    ndarray
        ``(..., n, n)``.
    """
    if isinstance(method, str):
        if method not in FLOQUET_METHODS:
            raise ValueError(f"unknown method {method!r}; known: {', '.join(FLOQUET_METHODS)}")
        step = FLOQUET_METHODS[method].step
    else:
        step = method
    if int(n_sub) < 1:
        raise ValueError(f"n_sub must be >= 1, got {n_sub}")
    h = period / int(n_sub)
    t0 = np.arange(int(n_sub)) * h
    return _ordered_product(step(A_fun, t0, h))


@dataclass(frozen=True)
class FloquetResult:
    """Floquet multipliers of one periodic system.

    Attributes
    ----------
    multipliers : ndarray
        Complex, sorted by decreasing modulus.
    period : float
        [s].
    n_sub : int
    method : str
    trace_integral : float
        ``int_0^P tr A dt`` (Gauss-Legendre, 8 points per sub-interval).
    det_error : float
        ``|log|det M| - int tr A|`` or ``nan`` when ``det M`` is not representable.
    error_estimate : float
        Largest change of a multiplier between ``n_sub/2`` and ``n_sub`` sub-intervals.
    frozen_stable : bool or None
        Whether every frozen-time system over the period is stable (``None`` if not computed).
    message : str
    """

    _repr_html_ = result_html  # Jupyter: a table of the fields

    multipliers: np.ndarray
    period: float
    n_sub: int
    method: str
    trace_integral: float
    det_error: float
    error_estimate: float
    frozen_stable: bool | None = None
    message: str = ""

    @property
    def spectral_radius(self) -> float:
        """Largest multiplier modulus."""
        return float(np.abs(self.multipliers).max())

    @property
    def stable(self) -> bool:
        """All multipliers strictly inside the unit circle."""
        return self.spectral_radius < 1.0

    @property
    def exponents(self) -> np.ndarray:
        """Floquet exponents ``log(mu)/P`` [1/s] (``-inf`` for an underflowed multiplier)."""
        with np.errstate(divide="ignore"):
            return np.log(self.multipliers.astype(complex)) / self.period

    def plot(self, ax: Axes | None = None) -> Any:
        """Multipliers in the complex plane with the unit circle; returns a plot handle."""
        return plot_multipliers(self, ax=ax)


def _sorted(mu: np.ndarray) -> np.ndarray:
    return mu[np.argsort(-np.abs(mu), kind="stable")]


def _trace_integral(A_fun: Callable, period: float, n_sub: int) -> float:
    x, w = np.polynomial.legendre.leggauss(8)
    h = period / n_sub
    t = (np.arange(n_sub)[:, None] + 0.5 * (x[None, :] + 1.0)) * h
    tr = np.trace(A_fun(t.reshape(-1)), axis1=-2, axis2=-1).reshape(n_sub, 8)
    return float(0.5 * h * np.sum(tr * w[None, :]))


def floquet_from_matrix(A_fun: Callable[[np.ndarray], np.ndarray], period: float, *, n_sub: int = 64,
                        method: str = "cf4", estimate_error: bool = True) -> FloquetResult:
    """Floquet multipliers of ``dX/dt = A(t) X`` with ``A`` of period ``period``.

    Parameters
    ----------
    A_fun : callable
        ``A_fun(t)``, ``t`` of shape ``(N,)`` -> ``(N, n, n)``.
    period : float
    n_sub : int, optional
    method : {"midpoint", "cf4"}, optional
    estimate_error : bool, optional
        Recompute with ``n_sub // 2`` sub-intervals for :attr:`FloquetResult.error_estimate`.

    Returns
    -------
    FloquetResult
    """
    M = monodromy(A_fun, period, n_sub=n_sub, method=method)
    mu = _sorted(np.linalg.eigvals(M))
    err = math.nan
    if estimate_error and n_sub >= 2:
        mu2 = _sorted(np.linalg.eigvals(monodromy(A_fun, period, n_sub=n_sub // 2, method=method)))
        err = float(np.max(np.abs(mu - mu2)))
    tr = _trace_integral(A_fun, period, n_sub)
    n = M.shape[-1]
    sign, logdet = np.linalg.slogdet(M)
    rho = float(np.abs(mu).max())
    representable = sign != 0 and rho > 0 and tr - n * math.log(rho) > math.log(1e-10)
    det_error = abs(float(logdet) - tr) if representable else math.nan
    msg = "" if representable else (
        f"det M not representable (int tr A dt = {tr:.3g}): the fastest multiplier underflows; "
        "Liouville's identity is not checked")
    return FloquetResult(mu, float(period), int(n_sub), str(method), tr, det_error, err, None, msg)


# --------------------------------------------------------------------- the design
def _batch(gains: dict[str, Any]) -> tuple[tuple[int, ...], dict[str, np.ndarray]]:
    arrays = {k: np.asarray(v, dtype=float) for k, v in gains.items()}
    batch = np.broadcast_shapes(*(a.shape for a in arrays.values())) if arrays else ()
    return batch, {k: np.broadcast_to(a, batch) for k, a in arrays.items()}


def periodic_matrix(design: Design, *, scaled: bool = True,
                    **gains: Any) -> tuple[Callable, float, np.ndarray]:
    """``A(t)`` of the uncertain error system with ``theta = 2 pi t/P``, ``theta_p = theta + Dphi``.

    The derived ``A`` is affine in ``cos(theta), sin(theta)`` for a locked plant
    phase (checked), so ``A(t) = C0 + Cc cos(2 pi t/P) + Cs sin(2 pi t/P)`` with
    the three matrices from :meth:`ErrorSystem.A_numeric`.

    Parameters
    ----------
    design : Design
        Its signed uncertainty is the realization (nominal if it has none).
    scaled : bool, optional
        Return the graded, reordered realization (see :mod:`._statespace`).
    **gains : array_like
        Gain overrides; arrays broadcast to a batch ``B``.

    Returns
    -------
    A_fun : callable
        ``t (N,)`` -> ``B + (N, 4, 4)``.
    period : float
        ``a/v*`` [s].
    scales : ndarray
        ``B + (4,)`` state scales.
    """
    es = error_system(design.uncertainty is not None)
    th = np.array([0.0, 0.5 * math.pi, math.pi, 1.5 * math.pi])
    batch, gains = _batch(gains)
    A4 = es.A_numeric(design_values(design, theta=th, **{k: v[..., None] for k, v in gains.items()}))
    A4 = np.broadcast_to(A4, batch + (4, 4, 4))
    nominal = error_system(False).A_numeric(design_values(design, theta=0.0, **gains))
    s = graded_scales(np.broadcast_to(nominal, batch + (4, 4)))
    if scaled:
        A4 = scale_matrix(A4, s[..., None, :])
    C0 = 0.25 * A4.sum(axis=-3)
    Cc, Cs = 0.5 * (A4[..., 0, :, :] - A4[..., 2, :, :]), 0.5 * (A4[..., 1, :, :] - A4[..., 3, :, :])
    resid = np.abs(A4[..., 0, :, :] + A4[..., 2, :, :] - A4[..., 1, :, :] - A4[..., 3, :, :])
    if np.any(resid > 1e-9 * (np.abs(A4).max(axis=-3) + 1e-300)):
        raise ArithmeticError("A(theta) is not affine in cos/sin(theta) for a locked plant phase")
    period = design.plant.a / design.motion.v_star
    w = 2 * math.pi / period

    def A_fun(t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        c, sn = np.cos(w * t)[:, None, None], np.sin(w * t)[:, None, None]
        return C0[..., None, :, :] + c * Cc[..., None, :, :] + sn * Cs[..., None, :, :]

    return A_fun, period, s


def frozen_hurwitz_min(design: Design, **gains: Any) -> np.ndarray:
    """Exact minimum over ``theta`` of the Hurwitz conditions of the realization (``theta_p = theta + Dphi``).

    Each condition is ``c0 + c1 cos(theta) + s1 sin(theta)`` (checked); its
    minimum is ``c0 - hypot(c1, s1)``. Returns ``B + (3,)``.
    """
    es = error_system(design.uncertainty is not None)
    th = np.array([0.0, 0.5 * math.pi, math.pi, 1.5 * math.pi])
    batch, gains = _batch(gains)
    h = es.hurwitz_numeric(design_values(design, theta=th, **{k: v[..., None] for k, v in gains.items()}))
    h = np.broadcast_to(h, batch + (4, 3))
    h0, h1, h2, h3 = (h[..., i, :] for i in range(4))
    if np.any(np.abs(h0 + h2 - h1 - h3) > 1e-9 * (np.abs(h).max(axis=-2) + 1e-300)):
        raise ArithmeticError("Hurwitz conditions are not affine in cos/sin(theta)")
    c0 = 0.25 * (h0 + h1 + h2 + h3)
    return c0 - np.hypot(0.5 * (h0 - h2), 0.5 * (h1 - h3))


def floquet(design: Design, *, n_sub: int = 64, method: str = "cf4", estimate_error: bool = True,
            **gains: float) -> FloquetResult:
    """Floquet multipliers of the design's realization over one lattice period.

    Parameters
    ----------
    design : Design
        The signed uncertainty is the plant realization; ``theta_p = theta + Dphi``.
    n_sub : int, optional
        Sub-intervals per period (default 64).
    method : {"cf4", "midpoint"}, optional
    estimate_error : bool, optional
    **gains : float
        Gain overrides.

    Returns
    -------
    FloquetResult
        With :attr:`~FloquetResult.frozen_stable` from :func:`frozen_hurwitz_min`.

    Examples
    --------
    >>> from nanofb import PRESETS
    >>> from nanofb.analysis import floquet
    >>> r = floquet(PRESETS["paper-uncertain"])
    >>> r.stable, r.frozen_stable
    (True, False)
    """
    A_fun, period, _ = periodic_matrix(design, **gains)
    res = floquet_from_matrix(A_fun, period, n_sub=n_sub, method=method, estimate_error=estimate_error)
    gamma = float(gains.get("gamma_ft", design.controller.gamma_ft))
    frozen = bool(np.all(frozen_hurwitz_min(design, **gains) > 0) and gamma > 0)
    return FloquetResult(res.multipliers, res.period, res.n_sub, res.method, res.trace_integral,
                         res.det_error, res.error_estimate, frozen, res.message)


def floquet_spectral_radius(design: Design, *, n_sub: int = 32, method: str = "cf4", chunk: int = 256,
                            progress: bool | None = None, **gains: Any) -> np.ndarray:
    """Largest Floquet multiplier modulus for a batch of gains (e.g. a region grid).

    Parameters
    ----------
    design : Design
    n_sub : int, optional
        Sub-intervals per period (default 32).
    method : {"cf4", "midpoint"}, optional
    chunk : int, optional
        Systems per vectorized batch.
    progress : bool, optional
        tqdm bar (default: on unless ``NANOFB_NO_PROGRESS`` is set).
    **gains : array_like
        Broadcast to the batch shape ``B``.

    Returns
    -------
    ndarray
        ``B``.
    """
    batch, arrays = _batch(gains)
    flat = {k: v.reshape(-1) for k, v in arrays.items()}
    n = int(np.prod(batch, dtype=int))
    out = np.empty(n)
    with progress_bar(total=n, desc="Floquet", enabled=progress) as bar:
        for start in range(0, n, chunk):
            sl = slice(start, min(n, start + chunk))
            A_fun, period, _ = periodic_matrix(design, **{k: v[sl] for k, v in flat.items()})
            step = FLOQUET_METHODS[method].step if isinstance(method, str) else method
            h = period / int(n_sub)
            M, log_s = _scaled_product(step(A_fun, np.arange(int(n_sub)) * h, h))
            # radius = exp(log_s) * radius(M): beyond the float range it is +inf (unstable), never NaN
            with np.errstate(over="ignore"):
                out[sl] = np.exp(log_s + np.log(np.abs(np.linalg.eigvals(M)).max(axis=-1)))
            bar.update(sl.stop - sl.start)
    return out.reshape(batch)
