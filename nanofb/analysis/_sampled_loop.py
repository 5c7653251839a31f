"""The linearized closed loop as the sampled controller really runs it: stability and covariance.

The one-sample maps (exact ZOH plant, integrate-and-dump reading, the estimator's own discrete
dynamics, the trapezoidal integrator, the feed-forward) are assembled in :mod:`nanofb.estimators._loop_maps`,
linearized on the tip's quasi-static lattice orbit.

The lattice. With the feed-forward the law compensates the lattice curvature only at the
samples, with the held ``cos(2 pi xhat_k/a)``, while the plant's curvature acts continuously:
sampling does not cancel it (condition ``sampled_lattice_feedforward``). Two questions are
answered, because both matter:

* **frozen phases** (:attr:`SampledLoopResult.radius`): ``theta`` held fixed, ``n_phases``
  phases over a period; the verdict ``stable`` is ``max_theta rho(M(theta)) < 1``. The phase
  advances by ``2 pi v* Ts/a`` per sample (0.075 rad at 1 ms), so the loop spends hundreds of
  samples near each phase: a frozen-phase radius above 1 means growth by ``rho^n`` over those
  samples, which the nonlinear loop does not survive even when the periodic product decays.
* **the periodic loop** (:attr:`SampledLoopResult.periodic_radius`): the product of the
  per-sample maps along the reference (plant phase at mid-sample, controller phases at the
  samples) over the period ``K`` samples, ``K v* Ts/a`` an integer; ``rho(prod)^(1/K)`` per sample
  (Floquet). When ``v* Ts/a`` is not a ratio with denominator ``<= max_period`` (or ``Da != 0``),
  ``K`` is the nearest whole number of samples per lattice period and ``period_exact`` is False.

Covariances: ``control.dlyap`` on a balanced realization, per frozen phase; over the period, the
periodic Lyapunov solution (``P_0`` from the monodromy, then propagated) averaged over the
samples, which is what an ensemble's time-averaged variance measures; the inter-sample variance
averages ``Var e(t_k + tau)`` over the interval (8-point Gauss-Legendre in ``tau``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

import numpy as np

from .._params import Design, DesignError, resolve_Ts
from ..estimators import (
    EstimatorChoice,
    FeedbackLaw,
    LoopMaps,
    actuator,
    closed_loop_maps,
    continuous_max_real,
    dlyap_balanced,
    estimator_choice,
    frozen_maps,
    lattice_orbit,
    sample_tip,
    spectral_radius,
)
from ..html import result_html
from ..plot import plot_sampled_loop

__all__ = ["SampledLoopResult", "sampled_loop"]

_CHUNK_BYTES = 200e6


def _period(design: Design, Ts: float, max_period: int) -> tuple[int, bool]:
    ratio = design.motion.v_star * Ts / design.plant.a
    fr = Fraction(ratio).limit_denominator(max_period)
    exact = abs(float(fr) - ratio) <= 1e-12 * ratio and (
        design.uncertainty is None or design.uncertainty.Da == 0
    )
    if exact:
        return fr.denominator, True
    return max(1, int(round(1.0 / ratio))), False


@dataclass(frozen=True)
class SampledLoopResult:
    """Sampled-data analysis of one design (see :func:`sampled_loop`).

    Attributes
    ----------
    design : Design
    estimator : str
        Label of the estimator choice.
    feedforward : bool
    Ts : float
        Sample period [s].
    phases, radius : ndarray
        Frozen controller phases [rad] and the spectral radius of the one-sample map at each.
    eigenvalues : ndarray
        Of the map at the worst phase.
    loop_unique : ndarray
        Per phase: the linearized algebraic loop of an estimator that reads ``u_k`` has a
        positive slope (always True for explicit estimators).
    periodic_radius : float or None
        Per-sample growth of the periodic loop; ``None`` when not computed.
    period_samples : int or None
    period_exact : bool
    sigma_x_frozen : ndarray or None
        Sample-instant ``sigma_x`` [nm] per frozen phase (``nan`` where unstable).
    sigma_x_periodic : float or None
        Sample-instant ``sigma_x`` [nm] of the periodic loop, averaged over the period.
    sigma_x_inter : float or None
        ``sigma_x`` [nm] averaged over time within the samples (periodic if computed, else frozen mean).
    sigma_v : float or None
        Sample-instant instantaneous-velocity spread [nm/s] (compare with ``v*``: linear friction).
    sigma_estimate : float or None
        Spread of the estimation error ``xhat - x`` at the samples [nm].
    hold_ratio : float
        ``(2 pi F_f2'/a' + k_c') v* Ts / F_f1'``: the force the held command misses within one sample
        as the tip advances ``v* Ts`` (lattice and spring), over the friction slope times ``v*``. It is
        the tip's deterministic velocity excursion within a sample over ``v*`` (condition
        ``sampled_lattice_feedforward``); the linearization needs it, and ``sigma_v/v*``, well below 1.
    continuous_max_real : float
        Largest real part [1/s] over the phases of the continuous-time loop with ``xhat = x``
        and the same feed-forward choice (the paper's analysis when the feed-forward is on).
    """

    _repr_html_ = result_html  # Jupyter: a table of the fields

    design: Design
    estimator: str
    feedforward: bool
    Ts: float
    phases: np.ndarray
    radius: np.ndarray
    eigenvalues: np.ndarray
    loop_unique: np.ndarray
    periodic_radius: float | None
    period_samples: int | None
    period_exact: bool
    sigma_x_frozen: np.ndarray | None
    sigma_x_periodic: float | None
    sigma_x_inter: float | None
    sigma_v: float | None
    sigma_estimate: float | None
    continuous_max_real: float
    hold_ratio: float
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def spectral_radius(self) -> float:
        """Largest frozen-phase spectral radius (the ``ratio`` against 1)."""
        return float(np.max(self.radius))

    @property
    def worst_phase(self) -> float:
        """Controller lattice phase [rad] of :attr:`spectral_radius`."""
        return float(self.phases[int(np.argmax(self.radius))])

    @property
    def stable(self) -> bool:
        """Every frozen phase has ``rho < 1``."""
        return bool(self.spectral_radius < 1.0)

    @property
    def periodic_stable(self) -> bool | None:
        """``periodic_radius < 1`` (``None`` when not computed)."""
        return None if self.periodic_radius is None else bool(self.periodic_radius < 1.0)

    @property
    def continuous_stable(self) -> bool:
        """The continuous-time counterpart is stable at every phase."""
        return bool(self.continuous_max_real < 0.0)

    @property
    def sigma_x(self) -> float | None:
        """Predicted sample-instant ``sigma_x`` [nm]: periodic when computed, else the frozen-phase mean."""
        if self.sigma_x_periodic is not None:
            return self.sigma_x_periodic
        if self.sigma_x_frozen is None or not np.all(np.isfinite(self.sigma_x_frozen)):
            return None
        return float(np.sqrt(np.mean(self.sigma_x_frozen**2)))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (SI units beside the internal ones)."""
        return {
            "design": self.design.name,
            "estimator": self.estimator,
            "feedforward": self.feedforward,
            "Ts_s": self.Ts,
            "spectral_radius": self.spectral_radius,
            "worst_phase_rad": self.worst_phase,
            "stable": self.stable,
            "periodic_radius": self.periodic_radius,
            "period_samples": self.period_samples,
            "period_exact": self.period_exact,
            "loop_unique": bool(np.all(self.loop_unique)),
            "sigma_x_nm": self.sigma_x,
            "sigma_x_inter_nm": self.sigma_x_inter,
            "sigma_v_nm_per_s": self.sigma_v,
            "sigma_estimate_nm": self.sigma_estimate,
            "continuous_max_real_per_s": self.continuous_max_real,
            "continuous_stable": self.continuous_stable,
            "hold_ratio": self.hold_ratio,
            "notes": list(self.notes),
        }

    def plot(self, ax: Any = None) -> Any:
        """Eigenvalues at the worst phase and the radius over the phases; returns the plot handle."""
        return plot_sampled_loop(self, ax=ax)


def _covariances(
    design: Design, Ts: float, maps: list, radius: np.ndarray, theta: np.ndarray, offset: np.ndarray,
    v_ratio: np.ndarray, periodic_run: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
) -> tuple[np.ndarray, float | None, float | None, float | None]:
    """Stationary spreads: per frozen phase, and of the velocity, the estimate and between samples.

    ``periodic_run`` holds the periodic loop's covariances with their phases and ``v/v*`` (None
    without them: the frozen phases' stand in when every phase is stable). Returns ``(sigma_x per
    phase, sigma_x between samples, sigma_v, sigma of the estimate's error)``, None where unknown.
    """
    n_phases, n = len(maps), maps[0].M.shape[-1]
    sig_inter = sig_v = sig_est = None
    sig_f = np.full(n_phases, np.nan)
    Ps = []
    for i, m in enumerate(maps):
        if radius[i] < 1.0:
            P = dlyap_balanced(m.M, m.N @ m.W @ m.N.T)
            if not np.all(np.isfinite(P)):  # marginal to working precision: no stationary spread
                continue
            Ps.append(P)
            sig_f[i] = math.sqrt(max(P[0, 0], 0.0))
    dphi = design.uncertainty.Dphi if design.uncertainty is not None else 0.0
    if periodic_run is not None:
        P_all, th_all, v_all = periodic_run
    elif len(Ps) == n_phases:
        P_all, th_all, v_all = (
            np.asarray(Ps),
            theta + dphi + 2 * math.pi * offset / design.true_plant().a,
            v_ratio,
        )
    else:
        P_all = None
    if P_all is not None:
        ne = maps[0].n_est
        P_ref = P_all.mean(axis=0)
        sig_v = float(np.sqrt(max(P_ref[1, 1], 0.0)))
        d = np.zeros(n)
        d[0], d[3 + ne] = -1.0, 1.0
        sig_est = float(np.sqrt(max(d @ P_ref @ d, 0.0)))
        sub = np.unique(np.linspace(0, len(P_all) - 1, min(len(P_all), 256)).round().astype(int))
        sig_inter = _inter_sample(
            design, Ts, P_all[sub], np.asarray(th_all)[sub], np.asarray(v_all)[sub], ne
        )
    return sig_f, sig_inter, sig_v, sig_est


def sampled_loop(
    design: Design,
    *,
    estimator: str | EstimatorChoice = "paper",
    feedforward: bool = True,
    Ts: float | None = None,
    n_phases: int = 16,
    periodic: bool | None = None,
    covariance: bool = True,
    max_period: int = 20000,
    **estimator_params: Any,
) -> SampledLoopResult:
    """Linearized sampled-data loop of ``design`` with an estimator choice and the feed-forward switch.

    Parameters
    ----------
    design : Design
        The true plant (nominal + signed uncertainty) is sampled; the controller is nominal.
    estimator : str or EstimatorChoice
        ``"paper"``, ``"direct"``, ``"kalman"``, ``"ideal"`` (``"analysis"`` = ``ideal``) or an instance.
    feedforward : bool
        The law's lattice feed-forward on (the paper) or off.
    Ts : float or None
        Sample period [s]; default ``design.controller.sample_period``.
    n_phases : int
        Frozen controller phases over ``[0, 2 pi)`` (1: phase 0 only).
    periodic : bool or None
        Compute the periodic loop (default: when the period costs at most ~1e9 flops).
    covariance : bool
        Compute the stationary covariances (``dlyap``).
    max_period : int
        Largest period in samples searched for ``v* Ts/a``.
    **estimator_params
        Parameters of the named estimator (e.g. ``tau=0.01`` for ``direct``).

    Returns
    -------
    SampledLoopResult

    Examples
    --------
    >>> from nanofb import PRESETS
    >>> from nanofb.analysis import sampled_loop
    >>> r = sampled_loop(PRESETS["weak-noise-fast"], estimator="ideal", n_phases=4, covariance=False)
    >>> bool(r.stable), bool(r.continuous_stable)
    (True, True)
    """
    choice = estimator_choice(estimator, **estimator_params)
    law = FeedbackLaw(feedforward=feedforward)
    Ts = resolve_Ts(design, Ts)
    if not (Ts > 0 and math.isfinite(Ts)):
        raise DesignError("controller.Ts", f"must be a positive number of seconds, got {Ts!r}")
    if isinstance(n_phases, bool) or not isinstance(n_phases, int) or n_phases < 1:
        raise ValueError(f"n_phases must be a positive integer, got {n_phases!r}")
    notes: list[str] = []
    if design.plant.F_f2 == 0.0 and design.true_plant().F_f2 == 0.0:
        n_phases = 1  # no lattice: every phase is the same loop (and the period is one sample)
    theta = 2.0 * math.pi * np.arange(n_phases) / n_phases
    maps, orbit_ok = _frozen_chunked(design, choice, law, Ts, theta)
    offset, v_ratio, _ = lattice_orbit(design, feedforward, theta)
    if not orbit_ok:
        notes.append(
            "no unique quasi-static lattice orbit (the loop is not stiff at every phase): "
            "linearized at x = x*"
        )
    radius = np.array([spectral_radius(m.M[None])[0] for m in maps])
    unique = np.array([bool(m.unique) for m in maps])
    if not np.all(unique):
        notes.append(
            "the algebraic loop xhat = u(xhat) - Fhat/k_c has a non-positive slope at some phases: "
            "its root is not unique there and the simulated root tracking may jump"
        )
    iw = int(np.argmax(radius))
    eig = np.linalg.eigvals(maps[iw].M) if np.all(np.isfinite(maps[iw].M)) else np.array([np.inf])
    n = maps[0].M.shape[-1]
    K, exact = _period(design, Ts, max_period) if n_phases > 1 else (1, True)
    if periodic is None:
        periodic = K * n**3 <= 1e9
    pr = cov_p = None
    periodic_run = None
    if periodic:
        pr, P_per, th_per, v_per = _periodic(design, choice, law, Ts, K, covariance)
        cov_p = None if P_per is None else float(np.sqrt(max(P_per[:, 0, 0].mean(), 0.0)))
        periodic_run = None if P_per is None else (P_per, th_per, v_per)
    sig_f = sig_inter = sig_v = sig_est = None
    if covariance:
        sig_f, sig_inter, sig_v, sig_est = _covariances(design, Ts, maps, radius, theta, offset, v_ratio,
                                                        periodic_run)
    cmr = float(np.max(continuous_max_real(design, feedforward, theta)))
    hold, range_notes = _range_notes(design, Ts, sig_v, n_phases)
    return SampledLoopResult(
        design=design, estimator=choice.label(), feedforward=bool(feedforward), Ts=Ts, phases=theta,
        radius=radius, eigenvalues=eig, loop_unique=unique, periodic_radius=pr,
        period_samples=K if periodic else None, period_exact=exact, sigma_x_frozen=sig_f,
        sigma_x_periodic=cov_p, sigma_x_inter=sig_inter, sigma_v=sig_v, sigma_estimate=sig_est,
        continuous_max_real=cmr, hold_ratio=hold, notes=tuple(notes + range_notes),
    )


def _range_notes(design: Design, Ts: float, sig_v: float | None, n_phases: int) -> tuple[float, list[str]]:
    """The held command's force error over a sample against ``F_f1`` (the hold ratio), and the notes
    on where the loop leaves the range of this analysis (friction linear about v*, one phase only)."""
    notes = []
    tp = design.true_plant()
    hold = (2.0 * math.pi * tp.F_f2 / tp.a + tp.k_c) * design.motion.v_star * Ts / tp.F_f1
    checks = (("the held command's force error within a sample", hold),
              ("sigma_v/v*", (sig_v or 0.0) / design.motion.v_star))
    for what, ratio in checks:
        if ratio > 0.1:
            notes.append(f"{what} is {ratio:.3g} of the friction's linear range: the tip leaves the range "
                         "where friction is linear about v*; the simulated loop may not follow this analysis")
    if n_phases == 1 and (design.plant.F_f2 > 0 or design.true_plant().F_f2 > 0):
        notes.append("one frozen phase only: the lattice makes the loop phase dependent")
    return hold, notes


def _frozen_chunked(
    design: Design, choice: EstimatorChoice, law: FeedbackLaw, Ts: float, theta: np.ndarray
) -> tuple[list[LoopMaps], bool]:
    """One :class:`LoopMaps` per phase (assembled in batches that fit in memory); orbit ok."""
    out: list[LoopMaps] = []
    n_est = choice.linear_model(design, Ts=Ts, theta=0.0).n_states
    per = max(1, int(_CHUNK_BYTES // (8.0 * (n_est + 9) ** 2 * 3)))
    offset, v_ratio, ok = lattice_orbit(design, law.feedforward, theta)
    for start in range(0, theta.size, per):
        sl = slice(start, start + per)
        m, _ = frozen_maps(design, choice, law, Ts, theta[sl], orbit=(offset[sl], v_ratio[sl], ok))
        out += [
            LoopMaps(M=m.M[i], N=m.N[i], W=m.W[i], unique=m.unique[i], n_est=m.n_est)
            for i in range(theta[sl].size)
        ]
    return out, bool(ok)


def _periodic(
    design: Design, choice: EstimatorChoice, law: FeedbackLaw, Ts: float, K: int, covariance: bool
) -> tuple[float, np.ndarray | None, np.ndarray, np.ndarray]:
    """Per-sample growth of the product of the maps over ``K`` samples; the periodic ``P_k`` (or None)."""
    vs, p, tp = design.motion.v_star, design.plant, design.true_plant()
    dphi = design.uncertainty.Dphi if design.uncertainty is not None else 0.0
    k = np.arange(K)
    ff = law.feedforward
    ref = 2.0 * math.pi * vs * Ts / p.a
    off_k, _, _ = lattice_orbit(design, ff, ref * k)
    off_next, _, _ = lattice_orbit(design, ff, ref * (k + 1))
    off_mid, v_mid, _ = lattice_orbit(design, ff, ref * (k + 0.5))
    th_ctrl = ref * k + 2.0 * math.pi * off_k / p.a  # estimate's phase at t_k
    th_next = ref * (k + 1) + 2.0 * math.pi * off_next / p.a  # ... at t_{k+1} (the update's law)
    th_plant = 2.0 * math.pi * (vs * Ts * (k + 0.5) + off_mid) / tp.a + dphi
    lc = law.coefficients(design, Ts=Ts)
    est = choice.linear_model(design, Ts=Ts, theta=th_ctrl)  # kalman predicts with the lattice at xhat_k
    maps = closed_loop_maps(design, est, lc.gain(th_next), Ts=Ts, theta_p=th_plant, v_ratio=v_mid)
    n = maps.M.shape[-1]
    Pn = np.eye(n)
    logs = 0.0
    for i in range(K):
        Pn = maps.M[i] @ Pn
        s = float(np.abs(Pn).max())
        if not math.isfinite(s) or s == 0.0:
            return (math.inf if not math.isfinite(s) else 0.0), None, th_plant, v_mid
        logs += math.log(s)
        Pn /= s
    rho_n = float(np.abs(np.linalg.eigvals(Pn)).max())
    growth = math.exp((math.log(rho_n) + logs) / K) if rho_n > 0 else 0.0
    if not (covariance and growth < 1.0):
        return growth, None, th_plant, v_mid
    V = maps.N @ maps.W @ np.swapaxes(maps.N, -1, -2)
    S = np.zeros((n, n))
    Phi = np.eye(n)
    for i in range(K):
        S = maps.M[i] @ S @ maps.M[i].T + V[i]
        Phi = maps.M[i] @ Phi
    P = dlyap_balanced(Phi, S)
    if not np.all(np.isfinite(P)):
        return growth, None, th_plant, v_mid
    Ps = np.empty((K, n, n))
    for i in range(K):
        Ps[i] = P
        P = maps.M[i] @ P @ maps.M[i].T + V[i]
    return growth, Ps, th_plant, v_mid


def _inter_sample(
    design: Design, Ts: float, Ps: np.ndarray, theta_p: np.ndarray, v_ratio: np.ndarray, ne: int
) -> float:
    """``sigma_x`` averaged over the samples' states ``Ps`` and over ``tau`` within each interval.

    ``e(t_k + tau) = Phi(tau) (e, w)_k + Gamma(tau) k_c' du_k + n(tau)`` with the plant at phase
    ``theta_p`` (one per state); 8-point Gauss-Legendre in ``tau``.
    """
    tp = design.true_plant()
    nodes, weights = np.polynomial.legendre.leggauss(8)
    K = tp.k_c + (2.0 * math.pi * tp.F_f2 / tp.a) * np.cos(np.asarray(theta_p, dtype=float))
    d, lsb = actuator(design, Ts)

    def tip(h: float) -> Any:
        return sample_tip(m=tp.m, c=tp.F_f1 / (design.motion.v_star * v_ratio), K=K, D_xi=tp.D_xi, Ts=h)

    if d == 0.0 and lsb == 0.0:  # the ideal actuator (arithmetic unchanged)
        total = 0.0
        for node, wgt in zip(nodes, weights, strict=True):
            st = tip(float(0.5 * Ts * (node + 1.0)))
            row = np.zeros(Ps.shape[:-1])
            row[..., 0], row[..., 1], row[..., 4 + ne] = (
                st.Phi[..., 0, 0],
                st.Phi[..., 0, 1],
                st.Gamma[..., 0] * tp.k_c,
            )
            var = np.einsum("...i,...ij,...j->...", row, Ps, row) + st.Q[..., 0, 0]
            total += 0.5 * wgt * float(np.mean(var))
        return float(math.sqrt(max(total, 0.0)))
    # the delayed hold: the previous applied command (state 5 + ne) on [0, d), the new one after;
    # each piece by its own Gauss-Legendre rule (the input switches at d)
    total = 0.0
    early_end = tip(d).Gamma * tp.k_c if d > 0 else None
    for lo, hi in ((0.0, d), (d, Ts)):
        if hi <= lo:
            continue
        for node, wgt in zip(nodes, weights, strict=True):
            tau = float(lo + 0.5 * (hi - lo) * (node + 1.0))
            st = tip(tau)
            row = np.zeros(Ps.shape[:-1])
            row[..., 0], row[..., 1] = st.Phi[..., 0, 0], st.Phi[..., 0, 1]
            extra = st.Q[..., 0, 0]
            if tau < d:
                row[..., 5 + ne] = st.Gamma[..., 0] * tp.k_c
            else:
                late = tip(tau - d) if tau > d else None
                g_new = late.Gamma[..., 0] * tp.k_c if late is not None else 0.0
                row[..., 4 + ne] = g_new
                if d > 0:
                    ph = late.Phi.copy() if late is not None else np.eye(3)
                    ph[..., 2, 2] = 1.0
                    row[..., 5 + ne] = np.einsum("...j,...j->...", ph[..., 0, :], early_end)
                extra = extra + g_new * g_new * lsb * lsb / 12.0  # the new command's rounding error
            var = np.einsum("...i,...ij,...j->...", row, Ps, row) + extra
            total += 0.5 * wgt * (hi - lo) / Ts * float(np.mean(var))
    return float(math.sqrt(max(total, 0.0)))
