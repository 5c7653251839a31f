"""Why the paper's estimator leaves a mean tracking error: the lowest-root lock of its loop.

The ``paper`` controller solves, at each sample, the estimator/law loop
``g(y) = K y - F_f2 sin(2 pi y/a) = R`` (``K = k_c + k_x + k_I Ts/2``,
``R = K x* + F_mean - k_I (q + Ts e/2) - Fhat``) and keeps the root nearest the
last estimate (:mod:`nanofb.sim._loop`). With ``2 pi F_f2/a > K`` there are many
roots, and ``R`` grows on average at ``K v*``. A root followed along an
increasing branch of ``g`` climbs to the branch's fold (a local maximum of
``g``) and vanishes; the nearest remaining root is near the top of the next
branch, one lattice constant higher. All roots lie in ``[(R - F_f2)/K, (R + F_f2)/K]``
and one near the top of an increasing branch (``sin ~ -1``) is the lowest. So,
after a short lock-in, ``xhat`` is the *lowest* root for good, at a lattice
phase near 3/4: the feed-forward ``F_f2 sin(2 pi xhat/a)`` becomes a constant
``F_ff ~ -F_f2 + K a/2`` instead of cancelling the lattice, and the plant slides
against the full lattice. The window (``T`` against ``a/v*``) plays no part.

Derivation (docs/paper-estimator.md has it in full)
---------------------------------------------------
1. Lock. On the root ``F_f2 sin(2 pi y/a) = K y - R``. Between jumps ``R`` sweeps
   ``K a`` while ``y`` runs from the landing point ``y_L`` (``g(y_L) = g(y_f) - K a``)
   to the fold ``y_f`` (``cos(2 pi y_f/a) = K a/(2 pi F_f2)``); for a uniform sweep
   ``F_ff = (K int y dR - int R dR)/(K a)``, a closed form (0 for a unique root).
2. Averaged loop: exactly ``K e + k_I q = F_mean + F_f2 sin(2 pi xhat/a) - Fhat``
   (``e = xhat - x*``, ``q' = e``); with ``Fhat = G F_slide`` (``G`` the filter's DC
   gain) ``q`` relaxes at the rate ``k_I/K`` to ``D/k_I``, ``D = F_mean + F_ff - G F_slide``.
3. Estimator bias: ``<xhat - x> = F_slide (1/k_c,true - G/k_c)``, hence the steady
   error ``-F_slide (1/k_c,true - G/k_c)``; the DC-gain estimate ``(1 - G) F_mean/k_c``
   uses ``F_mean`` where the plant needs ``F_slide`` (:mod:`._lattice_orbit`).
4. Start: the tip is pinned (``x = x0``) until ``F_p`` reaches ``F_creep``; that phase is
   computed exactly by running the controller's own sampled map against the pinned
   tip (:func:`release`), which gives the release time ``t_s`` and ``q(t_s)``. After it
   ``e(t) = -(k_I/K)(q(t_s) - D/k_I) exp(-k_I (t - t_s)/K)`` (``D/K`` for ``k_I = 0``).

Not modelled: episodes of big slips (a pinned tip breaking loose at ``F_creep`` runs
``(F_creep - F_slide)/k_c`` before it is caught), during which the window's mean force
is up to ``F_creep - F_slide`` below ``F_slide``. :attr:`PaperLoopPrediction.tolerance_nm`
bounds their effect on a window mean.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from scipy.optimize import brentq

from .._params import Design, resolve_Ts
from ..analysis import slide_force
from ..html import result_html
from ..plot import PlotHandle
from ..sim import Measurement, PaperEstimator, PaperLaw, SampledController, loop_root_count, nearest_roots

__all__ = [
    "PaperLoopPrediction",
    "PaperLoopMeasurement",
    "paper_estimator_bias",
    "measure_paper_loop",
    "lock_feedforward",
    "release",
]

_TWO_PI = 2.0 * math.pi
#: Floor of :attr:`PaperLoopPrediction.tolerance_nm` [nm] (lattice ripple, sample quantization).
TOLERANCE_FLOOR_NM = 0.02


def _loop_K(design: Design, Ts: float) -> float:
    c = design.controller
    return design.plant.k_c + c.k_x + 0.5 * c.k_I * Ts


def lock_feedforward(K: float, A: float, a: float) -> tuple[float, float, float]:
    """Mean lattice feed-forward on the lowest-root lock, and the lock's landing and fold phases.

    Parameters
    ----------
    K : float
        Loop stiffness ``k_c + k_x + k_I Ts/2`` [nN/nm].
    A, a : float
        The controller's lattice amplitude ``F_f2`` [nN] and lattice constant [nm].

    Returns
    -------
    (float, float, float)
        ``F_ff`` [nN], the mean of ``A sin(2 pi xhat/a)`` over one sweep of ``R`` by
        ``K a``, and the lattice phases (in ``[0, 1)``) of the landing point and of the
        fold; ``(0, nan, nan)`` for a unique root (``2 pi A/a <= K``).
    """
    b = _TWO_PI / a
    if A * b <= K:
        return 0.0, math.nan, math.nan
    rho = K / (A * b)
    y_m = math.acos(rho) / b  # local minimum of g: start of the increasing branch
    y_f = (_TWO_PI - math.acos(rho)) / b  # local maximum of g: the fold

    def g(y: float) -> float:
        return K * y - A * math.sin(b * y)

    def G(y: float) -> float:  # antiderivative of g
        return 0.5 * K * y * y + (A / b) * math.cos(b * y)

    R_f = g(y_f)
    R_L = R_f - K * a  # g(y - a) = g(y) - K a: the previous fold's value
    y_L = brentq(lambda y: g(y) - R_L, y_m, y_f, xtol=1e-15 * a, rtol=1e-14)
    int_y_dR = y_f * R_f - y_L * R_L - (G(y_f) - G(y_L))
    int_R_dR = 0.5 * (R_f - R_L) * (R_f + R_L)
    return (K * int_y_dR - int_R_dR) / (K * a), y_L / a, y_f / a


def release(design: Design, F_release: float, *, Ts: float, t_max: float = 60.0) -> tuple[float, float]:
    """Run the ``paper`` controller's sampled map against a pinned tip until ``F_p >= F_release``.

    The tip stays at ``x0`` (its creep is negligible below ``F_creep``), so the
    measurement of each interval is exactly ``k_c,true (u_{k-1} - x0)``: this is the
    controller alone, not the simulator.

    Returns
    -------
    (float, float)
        Release time ``t_s`` [s] and the integral state ``q(t_s)`` [nm s]; ``(inf, nan)``
        when ``F_p`` stays below ``F_release`` up to ``t_max``.
    """
    kc = design.true_plant().k_c
    ctrl = SampledController(design, PaperEstimator(design, Ts=Ts, n_paths=1, rule="solve"),
                             PaperLaw(design, Ts=Ts, n_paths=1))
    x0 = np.array([design.initial.x0])
    u = np.asarray(ctrl.start(x0.copy()), dtype=float)
    for k in range(int(math.ceil(t_max / Ts))):
        F = kc * (u - x0)
        if F[0] >= F_release:
            return k * Ts, float(ctrl.law.q[0])
        u = np.asarray(ctrl.sample(Measurement(k + 1, (k + 1) * Ts, F, x0.copy())), dtype=float)
    return math.inf, math.nan


@dataclass(frozen=True)
class PaperLoopPrediction:
    """Mean tracking error of the ``paper`` controller predicted from the lowest-root lock.

    Attributes
    ----------
    design_name : str
    K, Ts : float
        Loop stiffness ``k_c + k_x + k_I Ts/2`` [nN/nm] and sample period [s].
    roots_max : int
        Largest number of loop roots (closed form of :func:`nanofb.sim.loop_root_count`).
    locks : bool
        Several roots (``2 pi F_f2/a > K``): the lock happens.
    landing_phase, fold_phase : float
        Lattice phases of ``xhat`` after a jump and at the fold (nan without lock).
    F_mean, F_ff : float
        The law's mean feed-forward ``F_f0 + F_f1 ln(v*/v_1)`` and the mean lattice
        feed-forward on the lock [nN].
    F_slide, F_creep : float
        Mean push that slides the true plant at ``v*`` over the full lattice, and the push
        a pinned tip needs [nN] (:class:`~nanofb.analysis._lattice_orbit.SlideForce`).
    sliding_branch : bool
        Whether steady sliding at ``F_slide`` exists (else the prediction does not apply).
    dc_gain, deficit, rate : float
        ``G``, ``D = F_mean + F_ff - G F_slide`` [nN] and the decay rate ``k_I/K`` [1/s].
    bias_nm, bias_dc_only_nm : float
        Steady error ``-F_slide (1/k_c,true - G/k_c)`` and the DC-gain-only value
        ``-(1 - G) F_mean/k_c`` [nm].
    x0, v_star : float
        Initial position [nm] and velocity of the reference [nm/s].
    release_time, q_release : float
        End of the pinned start ``t_s`` [s] and ``q(t_s)`` [nm s].
    slip_period, slip_big_nm, v_peak : float
        ``a/v*`` [s] (one slip of one lattice constant per period in steady sliding), the
        slip of a pinned tip breaking loose ``(F_creep - F_slide)/k_c,true`` [nm], and the
        peak velocity of the sliding orbit [nm/s].
    tolerance_nm : float
        Bound on the error of a window mean from big-slip episodes,
        ``0.02 nm + (G/K + 1/k_c,true - G/k_c)(F_creep - F_slide)``.
    """

    _repr_html_ = result_html  # Jupyter: a table of the fields

    design_name: str
    K: float
    Ts: float
    roots_max: int
    locks: bool
    landing_phase: float
    fold_phase: float
    F_mean: float
    F_ff: float
    F_slide: float
    F_creep: float
    sliding_branch: bool
    dc_gain: float
    deficit: float
    rate: float
    bias_nm: float
    bias_dc_only_nm: float
    x0: float
    v_star: float
    release_time: float
    q_release: float
    slip_period: float
    slip_big_nm: float
    v_peak: float
    tolerance_nm: float

    def __post_init__(self) -> None:
        for name in ("K", "Ts", "dc_gain", "rate", "v_star", "slip_period", "tolerance_nm"):
            val = getattr(self, name)
            if not (math.isfinite(val) and val >= 0):
                raise ValueError(f"PaperLoopPrediction.{name} must be finite and >= 0, got {val!r}")

    @property
    def transient_nm(self) -> float:
        """Amplitude of ``e = xhat - x*`` just after the release [nm]."""
        if self.rate == 0.0:
            return self.deficit / self.K
        return -self.rate * (self.q_release - self.deficit / (self.rate * self.K))

    def error(self, t: Any) -> np.ndarray:
        """Predicted ``x - x*`` [nm] at times ``t`` [s]: pinned, then relaxing to :attr:`bias_nm`."""
        t = np.asarray(t, dtype=float)
        pinned = self.x0 - self.v_star * t
        if not math.isfinite(self.release_time):
            return pinned
        after = self.bias_nm + self.transient_nm * np.exp(-self.rate * np.maximum(t - self.release_time, 0.0))
        return np.where(t < self.release_time, pinned, after)

    def mean_error(self, t0: float, t1: float) -> float:
        """Time average of :meth:`error` over ``[t0, t1]`` [nm] (exact integral)."""
        if not t1 > t0 >= 0:
            raise ValueError(f"need 0 <= t0 < t1, got [{t0}, {t1}]")
        ts = self.release_time
        a, b = t0, min(t1, ts)
        total = 0.0
        if b > a:  # pinned part
            total += self.x0 * (b - a) - 0.5 * self.v_star * (b * b - a * a)
        a = max(t0, ts)
        if t1 > a:
            lam, amp = self.rate, self.transient_nm
            if lam == 0.0:
                total += (self.bias_nm + amp) * (t1 - a)
            else:
                total += self.bias_nm * (t1 - a) + amp * (
                    math.exp(-lam * (a - ts)) - math.exp(-lam * (t1 - ts))) / lam
        return total / (t1 - t0)

    def to_dict(self) -> dict[str, Any]:
        """The fields (and :attr:`transient_nm`) as a JSON-ready dict (non-finite -> None)."""
        out = asdict(self)
        out["transient_nm"] = self.transient_nm
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in out.items()}

    def plot(self, ax: Any = None, *, t_end: float = 20.0, results: Any = None) -> Any:
        """Predicted ``x - x*`` against time, over the simulated paths of ``results`` if given.

        Parameters
        ----------
        ax : matplotlib Axes, optional
        t_end : float
            End of the time axis [s] (the first result's end when ``results`` is given).
        results : SimResult or sequence of SimResult, optional

        Returns
        -------
        PlotHandle
            Layers ``"measured"``, ``"prediction"``, ``"band"``, ``"dc_only"``.
        """
        import matplotlib.pyplot as plt  # heavy: only when drawing

        if ax is None:
            fig, ax = plt.subplots(figsize=(7.0, 3.8))
        else:
            fig = ax.figure
        h = PlotHandle(fig, ax)
        if results is not None:
            results = [results] if hasattr(results, "ds") else list(results)
            for r in results:
                t = r.ds["time"].values
                for row in r.ds["x"].values - r.ds["x_star"].values[None, :]:
                    label = None if "measured" in h.lines else "simulated x - x*"
                    h.add("measured", ax.plot(t, row, lw=0.6, color="0.55", label=label))
            if results:
                t_end = float(results[0].ds["time"].values[-1])
        t = np.linspace(0.0, t_end, 600)
        y = self.error(t)
        h.add("prediction", ax.plot(t, y, color="C3", lw=2, label="lowest-root lock (averaged)"))
        h.add("band", ax.fill_between(t, y - self.tolerance_nm, y + self.tolerance_nm, color="C3", alpha=0.15,
                                      label=f"+- {self.tolerance_nm:.2g} nm (big-slip bound)"))
        h.add("dc_only", ax.axhline(self.bias_dc_only_nm, color="C0", ls=":", lw=1.5,
                                    label=f"filter DC gain alone: {self.bias_dc_only_nm:.3g} nm"))
        ax.set_xlabel("t [s]")
        ax.set_ylabel("x - x* [nm]")
        ax.set_title(f"{self.design_name}: tracking error of the paper estimator")
        ax.legend(fontsize=8, loc="lower right")
        return h


def paper_estimator_bias(design: Design, *, Ts: float | None = None) -> PaperLoopPrediction:
    """Predict the ``paper`` controller's tracking error from the lowest-root lock of its loop.

    Deterministic and cheap: a closed form for the lock, one scalar root of a
    lattice-period orbit for the plant, and the controller's own sampled map against a
    pinned tip for the start; the simulator is not run. The module docstring outlines
    the derivation; docs/paper-estimator.md compares it with simulations.

    Parameters
    ----------
    design : Design
        The controller uses nominal values, the plant side the true plant.
    Ts : float or None
        Sample period [s]; default ``design.controller.sample_period``.

    Returns
    -------
    PaperLoopPrediction
    """
    if not isinstance(design, Design):
        raise TypeError(f"design must be a Design, got {type(design).__name__}")
    c, p, tp = design.controller, design.plant, design.true_plant()
    Ts = resolve_Ts(design, Ts)
    if not (math.isfinite(Ts) and Ts > 0):
        raise ValueError(f"Ts must be > 0, got {Ts!r}")
    vs = design.motion.v_star
    K = _loop_K(design, Ts)
    F_ff, landing, fold = lock_feedforward(K, p.F_f2, p.a)
    rhs = np.linspace(0.0, K * p.a, 257)
    roots_max = int(loop_root_count(rhs, K=K, A=p.F_f2, a=p.a).max()) if p.F_f2 > 0 else 1
    F_mean = p.F_f0 + p.F_f1 * math.log(vs / p.v_1)
    sf = slide_force(design)
    gT = c.gamma_ft * c.T
    G = -math.expm1(-gT) / gT if gT > 0 else 1.0
    D = F_mean + F_ff - G * sf.F_slide
    t_s, q_s = release(design, sf.F_creep, Ts=Ts)
    gap = max(sf.F_creep - sf.F_slide, 0.0)
    return PaperLoopPrediction(
        design_name=design.name, K=K, Ts=Ts, roots_max=roots_max,
        locks=bool(p.F_f2 * _TWO_PI / p.a > K), landing_phase=landing, fold_phase=fold,
        F_mean=F_mean, F_ff=F_ff, F_slide=sf.F_slide, F_creep=sf.F_creep, sliding_branch=sf.branch,
        dc_gain=G, deficit=D, rate=c.k_I / K,
        bias_nm=-sf.F_slide * (1.0 / tp.k_c - G / p.k_c), bias_dc_only_nm=-(1.0 - G) * F_mean / p.k_c,
        x0=design.initial.x0, v_star=vs, release_time=t_s, q_release=q_s,
        slip_period=tp.a / vs, slip_big_nm=gap / tp.k_c, v_peak=sf.v_peak,
        tolerance_nm=TOLERANCE_FLOOR_NM + (G / K + abs(1.0 / tp.k_c - G / p.k_c)) * gap,
    )


@dataclass(frozen=True)
class PaperLoopMeasurement:
    """The lock's ingredients measured on a simulated ``paper`` run over a time window.

    Attributes
    ----------
    window : (float, float)
        Time window [s].
    n_paths : int
        Paths that reached ``t_end``.
    mean_error_nm, mean_error_se_nm : float
        Mean of ``x - x*`` over paths and window, and its standard error from the spread
        of per-path means (nan for one path).
    estimator_error_nm : float
        Mean of ``xhat - x``.
    push_force, feedforward : float
        Means of ``F_p`` and of ``F_f2 sin(2 pi xhat/a)`` (controller's values) [nN].
    lowest_root_fraction : float
        Fraction of saved samples in the window at which ``xhat`` is the lowest loop root.
    """

    window: tuple[float, float]
    n_paths: int
    mean_error_nm: float
    mean_error_se_nm: float
    estimator_error_nm: float
    push_force: float
    feedforward: float
    lowest_root_fraction: float

    def to_dict(self) -> dict[str, Any]:
        """The fields as a JSON-ready dict (nan -> None)."""
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in asdict(self).items()}


def measure_paper_loop(result: Any, design: Design, *, window: tuple[float, float] | None = None
                       ) -> PaperLoopMeasurement:
    """Measure the lock's ingredients on a :class:`~nanofb.sim.SimResult` of the ``paper`` controller.

    Every saved ``xhat`` is an exact loop root, so its right-hand side is
    ``R = K xhat - F_f2 sin(2 pi xhat/a)``; the lowest root of ``g = R`` is the root
    nearest the lower bound ``(R - F_f2)/K`` of all roots.

    Parameters
    ----------
    result : SimResult
    design : Design
        The simulated design (its nominal values define the controller's loop).
    window : (float, float) or None
        Time window [s]; default the second half of the run.
    """
    ds = result.ds
    t = ds["time"].values
    t0, t1 = (0.5 * t[-1], t[-1]) if window is None else (float(window[0]), float(window[1]))
    sel = (t >= t0 - 1e-12) & (t <= t1 + 1e-12)
    ok = result.ok
    if not ok.any() or not sel.any():
        raise ValueError(f"no surviving path or no saved sample in the window [{t0}, {t1}]")
    x = ds["x"].values[ok][:, sel]
    xhat = ds["xhat"].values[ok][:, sel]
    per_path = (x - ds["x_star"].values[sel][None, :]).mean(axis=1)
    n = int(ok.sum())
    p = design.plant
    K = _loop_K(design, float(ds.attrs["Ts"]))
    flat = np.ascontiguousarray(xhat.ravel())
    if p.F_f2 > 0:
        R = K * flat - p.F_f2 * np.sin(_TWO_PI * flat / p.a)
        low = nearest_roots(np.ascontiguousarray(R), np.ascontiguousarray((R - p.F_f2) / K), K, p.F_f2, p.a)
        frac = float(np.mean(np.abs(low - flat) <= 1e-9 * p.a + 1e-12 * np.abs(flat)))
    else:
        frac = 1.0
    return PaperLoopMeasurement(
        window=(t0, t1),
        n_paths=n,
        mean_error_nm=float(per_path.mean()),
        mean_error_se_nm=float(per_path.std(ddof=1) / math.sqrt(n)) if n > 1 else math.nan,
        estimator_error_nm=float((xhat - x).mean()),
        push_force=float(ds["F_p"].values[ok][:, sel].mean()),
        feedforward=float((p.F_f2 * np.sin(_TWO_PI * xhat / p.a)).mean()),
        lowest_root_fraction=frac,
    )
