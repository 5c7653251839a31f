"""The analysis screen of a design search: candidates, their predicted spec metrics, the search box.

Each candidate (estimator, feed-forward, ``Ts``, ``k_x``, ``k_I``) is analysed without simulation:

* the linearized sampled loop (:func:`nanofb.analysis.sampled_loop`, frozen lattice phases): the
  spectral radius ``rho`` (stable when ``< 1``) and the stationary covariance by ``dlyap``;
* the covariance is linear in the noise strengths for a fixed controller, so it is computed twice,
  once per noise source (the Kalman gain stays designed for the plant's own ``D_xi``, ``D_eta``):
  ``sigma_x^2 = D_xi p_xi + D_eta p_eta`` (and the same for ``sigma_v``). The noise a spec item
  needs is then solved for in closed form (:mod:`._limits`);
* the quasi-static lattice orbit (:func:`nanofb.analysis.lattice_orbit`): the predicted stick-slip
  index ``max_theta [1 + (e(theta + pi/2) - e(theta)) / (a/4)]``, the windowed velocity of the
  validation's criterion over a quarter lattice period, and whether the orbit exists
  (Prandtl-Tomlinson);
* two validity ratios of the linearization, which must stay below 1 for the simulated loop to
  follow it: ``3 sigma_v / v*`` (the velocity noise keeps the tip moving forward: the friction law
  is linear about ``v*``; at ``sigma_v ~ v*/3`` noise stops the tip: noise-driven stick-slip) and
  ``hold_ratio / 0.1`` (the held command's force error within one sample, ``sampled_lattice_feedforward``).
  The velocity item judges what the simulation will judge: it applies only where the friction law is
  nonlinear over the velocities the noise visits (``[plant] friction = "smooth"`` or ``"paper"``).
  Under ``"linear"`` the friction is linear at every velocity, the linearization is exact in ``v``,
  and the candidate goes to simulation whatever ``sigma_v``.

The score of a candidate is its worst ratio over the spec items (``sigma_x / sigma_x_max``,
``index / threshold``, the validity ratios, and ``required / worst`` of each sampled-loop margin the
spec sets: ``gain_margin``, ``phase_margin``, ``disk_margin``, by
:func:`nanofb.check.sampled_margins`, the function ``nanofb check`` judges them by); ``inf`` when
unstable or without an orbit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import lru_cache
from typing import Any

import numpy as np

from .._params import MARGIN_NAMES, Design, DesignError, Spec
from .._schema import FILE_UNITS
from ..analysis import lattice_orbit, sampled_loop
from ..check import sampled_margins
from ..estimators import EstimatorChoice, estimator_choice

__all__ = ["SearchBox", "Candidate", "Prediction", "predict", "candidates", "search_box", "SCREEN_ESTIMATORS"]

#: Estimators the screen varies (not ``paper``: its window filter of ``T/Ts`` taps is 100x costlier
#: to analyse per candidate and cannot track the lattice, docs/design.md).
SCREEN_ESTIMATORS = ("direct", "kalman")
#: Default search box where the spec sets no bound.
DEFAULT_BOX = {"k_x": (1.0, 1e4), "k_I": (0.0, 1e7)}
#: Largest sample period searched [s].
TS_MAX = 1e-3
#: Slow-pole rates ``k_I / (k_c + k_x)`` [1/s] searched.
INTEGRAL_RATES = (10.0, 100.0)
_PHASES = 4  # frozen phases 0, pi/2, pi, 3pi/2: pi is the lattice's softest (the simulation decides)
_ORBIT_PHASES = 64


@dataclass(frozen=True)
class SearchBox:
    """The region searched: gains within ``[lo, hi]`` (internal units), sample periods, estimators."""

    k_x: tuple[float, float]
    k_I: tuple[float, float]
    Ts: tuple[float, ...]
    estimators: tuple[str, ...] = SCREEN_ESTIMATORS
    feedforward: tuple[bool, ...] = (True, False)

    def edges(self, cand: Candidate) -> list[str]:
        """The box edges ``cand`` lies on, with units (e.g. ``"k_x = 10000 N/m (upper bound)"``)."""
        out = []
        for name in ("k_x", "k_I"):
            unit = FILE_UNITS[name]
            lo, hi = getattr(self, name)
            v = getattr(cand, name)
            if math.isclose(v, hi, rel_tol=1e-9):
                out.append(f"{name} = {v:.4g} {unit} (upper bound of the search box)")
            elif lo > 0 and math.isclose(v, lo, rel_tol=1e-9):
                out.append(f"{name} = {v:.4g} {unit} (lower bound of the search box)")
        if math.isclose(cand.Ts, min(self.Ts), rel_tol=1e-9):
            out.append(f"Ts = {cand.Ts:.4g} s (Ts_min, the fastest sample period allowed)")
        return out


@dataclass(frozen=True)
class Candidate:
    """One controller of the search (gains in internal units: nN/nm = N/m, nN/(nm s))."""

    estimator: str
    feedforward: bool
    Ts: float
    k_x: float
    k_I: float

    def apply(self, design: Design) -> Design:
        """``design`` with this controller (``T`` kept a multiple of ``Ts``; estimator options reset)."""
        c = design.controller
        n = max(1, round(c.T / self.Ts))
        ctrl = replace(c, k_x=self.k_x, k_I=self.k_I, Ts=self.Ts, T=round_sig(n * self.Ts),
                       estimator=self.estimator,
                       feedforward=self.feedforward, lowpass_tau=None, kalman_design_phase=None,
                       kalman_disturbance=None)
        return replace(design, controller=ctrl)

    def label(self) -> str:
        """``kalman, ff off, Ts = 1e-05 s, k_x = 1000 N/m, k_I = 1e+05 N/(m*s)``."""
        ff = "on" if self.feedforward else "off"
        return (f"{self.estimator}, feed-forward {ff}, Ts = {self.Ts:.4g} s, "
                f"k_x = {self.k_x:.4g} {FILE_UNITS['k_x']}, k_I = {self.k_I:.4g} {FILE_UNITS['k_I']}")


@dataclass(frozen=True)
class Prediction:
    """Predicted spec metrics of one candidate on one plant (see the module docstring)."""

    candidate: Candidate
    rho: float
    p_xi: float
    p_eta: float
    pv_xi: float
    pv_eta: float
    D_xi: float
    D_eta: float
    slip_index: float
    orbit_ok: bool
    hold_ratio: float
    v_star: float
    friction: str = "smooth"
    p_q: float = 0.0  # Var x of the DAC's rounding (white noise LSB^2/12 on the command)
    #: the candidate applied to the plant predicted on, and its estimator: for the margins, on demand
    loop: Design | None = field(default=None, compare=False, repr=False)
    choice: EstimatorChoice | None = field(default=None, compare=False, repr=False)

    @property
    def stable(self) -> bool:
        """Spectral radius below 1 and a lattice orbit."""
        return bool(self.rho < 1.0 and self.orbit_ok)

    def sigma_x(self, D_xi: float | None = None, D_eta: float | None = None) -> float:
        """Predicted ``sigma_x`` [nm] at these noise strengths (default the plant's)."""
        D_xi = self.D_xi if D_xi is None else D_xi
        D_eta = self.D_eta if D_eta is None else D_eta
        var = D_xi * self.p_xi + D_eta * self.p_eta + self.p_q
        return math.sqrt(max(var, 0.0)) if self.rho < 1 else math.inf

    def sigma_v(self, D_xi: float | None = None, D_eta: float | None = None) -> float:
        """Predicted sample-instant ``sigma_v`` [nm/s]."""
        D_xi = self.D_xi if D_xi is None else D_xi
        D_eta = self.D_eta if D_eta is None else D_eta
        return math.sqrt(max(D_xi * self.pv_xi + D_eta * self.pv_eta, 0.0)) if self.rho < 1 else math.inf

    def ratios(self, spec: Spec, design: Design, **noise: float) -> dict[str, float]:
        """Each predicted item over its limit (``< 1`` meets it); ``inf`` when unstable."""
        if not self.stable:
            return {"stable": math.inf}
        out = {"sigma_x": self.sigma_x(**noise) / spec.sigma_x_limit(design),
               "hold": self.hold_ratio / 0.1}
        if self.friction != "linear":  # the velocity item: only where friction is nonlinear in v
            out["velocity_noise"] = 3.0 * self.sigma_v(**noise) / self.v_star
        if spec.stick_slip == "forbid":
            out["stick_slip"] = self.slip_index / spec.stick_slip_threshold
        limits = spec.margin_limits()
        if limits and self.loop is not None:
            worst = _worst_margins(self.loop, self.choice)
            out.update({name: need / worst[name] if worst[name] > 0 else math.inf
                        for name, need in limits.items()})
        return out

    def score(self, spec: Spec, design: Design, **noise: float) -> float:
        """The worst ratio of :meth:`ratios`."""
        return max(self.ratios(spec, design, **noise).values())


@lru_cache(maxsize=4096)
def _worst_margins(loop: Design, choice: EstimatorChoice | None) -> dict[str, float]:
    """The worst gain [dB], phase [deg] and disk margins of ``loop`` over the frozen phases of the check."""
    per_phase = sampled_margins(loop, choice=choice)
    return {name: min(m.value(name) for m in per_phase) for name in MARGIN_NAMES}


def slip_index(design: Design, feedforward: bool, k_x: float) -> tuple[float, bool]:
    """Predicted stick-slip index of the quasi-static lattice orbit, and whether the orbit exists."""
    th = 2.0 * math.pi * np.arange(_ORBIT_PHASES) / _ORBIT_PHASES
    e, _, ok = lattice_orbit(design, feedforward, th, k_x=k_x)
    a = design.true_plant().a
    shifted = np.roll(e, -_ORBIT_PHASES // 4)
    return float(np.max(1.0 + (shifted - e) / (a / 4.0))), bool(np.all(ok))


def predict(design: Design, cand: Candidate) -> Prediction:
    """The predicted metrics of ``cand`` on ``design``'s true plant (nominal controller)."""
    p = design.plant
    if not cand.Ts > design.controller.delay:  # the latency must fit in a sample: not a candidate
        return Prediction(candidate=cand, rho=math.inf, p_xi=math.inf, p_eta=math.inf, pv_xi=math.inf,
                          pv_eta=math.inf, D_xi=p.D_xi, D_eta=p.D_eta, slip_index=math.inf, orbit_ok=False,
                          hold_ratio=math.inf, v_star=design.motion.v_star, friction=p.friction)
    d = cand.apply(design)
    quantized = d.controller.dac_bits is not None
    ideal = replace(d, controller=replace(d.controller, dac_bits=None, dac_range=None)) if quantized else d
    params: dict[str, Any] = {}
    if cand.estimator == "kalman":
        params = {"D_xi": p.D_xi, "D_eta": p.D_eta if p.D_eta > 0 else 1e-30}
    rho, hold, px, pvx = _unit_cov(ideal, cand, params, xi=True)
    pe = pve = math.inf
    pq = 0.0
    if rho < 1.0:
        _, _, pe, pve = _unit_cov(ideal, cand, params, xi=False)
        if quantized:
            _, _, pq, _ = _unit_cov(d, cand, params, xi=None)
    index, ok = slip_index(d, cand.feedforward, cand.k_x)
    return Prediction(candidate=cand, rho=rho, p_xi=px, p_eta=pe, pv_xi=pvx, pv_eta=pve, D_xi=p.D_xi,
                      D_eta=p.D_eta, slip_index=index, orbit_ok=ok, hold_ratio=hold,
                      v_star=design.motion.v_star, friction=p.friction, p_q=pq, loop=d,
                      choice=estimator_choice(cand.estimator, **params))


def _unit_cov(d: Design, cand: Candidate, params: dict[str, Any], *,
              xi: bool | None) -> tuple[float, float, float, float]:
    """``(rho, hold_ratio, Var x, Var v)``, the variances per unit strength of one noise source
    (``xi=None``: neither, the DAC's rounding alone)."""
    p = d.plant
    unit = ({"D_xi": 0.0, "D_eta": 0.0} if xi is None else
            {"D_xi": 1.0, "D_eta": 0.0} if xi else {"D_xi": 0.0, "D_eta": 1.0})
    r = sampled_loop(replace(d, plant=replace(p, **unit)), estimator=cand.estimator,
                     feedforward=cand.feedforward, n_phases=_PHASES, periodic=False, covariance=True,
                     **params)
    if r.sigma_x is None or r.sigma_v is None:
        return r.spectral_radius, r.hold_ratio, math.inf, math.inf
    return r.spectral_radius, r.hold_ratio, r.sigma_x**2, r.sigma_v**2


def search_box(design: Design, spec: Spec) -> SearchBox:
    """The box searched: the spec's bounds, else :data:`DEFAULT_BOX`; ``Ts`` from ``Ts_min`` to 1 ms."""
    def bound(name: str) -> tuple[float, float]:
        lo, hi = spec.bounds(name)
        dlo, dhi = DEFAULT_BOX[name]
        return (dlo if lo is None else lo, dhi if hi is None else hi)

    kx, ki = bound("k_x"), bound("k_I")
    if kx[0] > kx[1] or ki[0] > ki[1]:
        raise DesignError("spec", "the gain bounds leave an empty search box")
    top = max(TS_MAX, spec.Ts_min)
    Ts = tuple(t for t in spec.Ts_min * np.array([1, 3, 10, 30, 100, 300, 1000]) if t <= top)
    return SearchBox(k_x=kx, k_I=ki, Ts=tuple(round_sig(t) for t in Ts))


def round_sig(value: float) -> float:
    """``value`` on 12 significant digits (``1e-6 * 10`` is ``1e-05``, not ``9.999999999999999e-06``)."""
    return float(f"{float(value):.12g}")


def candidates(design: Design, box: SearchBox) -> list[Candidate]:
    """The grid: ``k_x`` on a 1-3-10 log grid in the box (and its ends), ``k_I`` at the slow-pole rates."""
    lo, hi = box.k_x
    grid = [v for v in (1.0, 3.0, 10.0, 30.0, 100.0, 300.0, 1000.0, 3000.0, 1e4, 3e4, 1e5) if lo <= v <= hi]
    kxs = sorted({max(lo, 1e-3), hi, *grid})
    out = []
    for est in box.estimators:
        for ff in box.feedforward:
            for Ts in box.Ts:
                for kx in kxs:
                    for rate in INTEGRAL_RATES:
                        kI = round_sig(min(max(rate * (design.plant.k_c + kx), box.k_I[0]), box.k_I[1]))
                        out.append(Candidate(est, ff, Ts, kx, kI))
    return list(dict.fromkeys(out))
