"""The simulator's base step, from the physical time scales of the regime a design is in.

Three regimes, told apart at the operating point: the external force ``F*`` at which the tip's
mean velocity is ``v*`` (with noise, the law of the velocity given the force, :mod:`._noise_average`).

``linear`` (and ``noise-free``)
    The velocity noise stays inside the range where friction is linear about the slaved velocity
    (the criterion of the kernel's stiff step, ``StepControl.noise_lin``). The exponential scheme is
    exact for the linearized spring-mass-damper, so neither the friction's relaxation time
    ``m v*/F_f1`` nor the ringing period on ``k_c`` plus the lattice curvature needs resolving; what
    does is the lattice passage ``a/v*`` and the sample period ``Ts``: ``dt = min(Ts, a/v*)/10``
    (as ``Ts/n``). Slips are resolved by the adaptive refinement.
``noise-averaged``
    The noise spreads the velocity across friction's nonlinearity, down to and across ``v = 0``
    where the smooth law is Coulomb-like, but the velocity relaxes (correlation time ``tau_v``) far
    faster than the position moves (``1/(mu' K_max)``, ``mu'`` the mobility, ``K_max = k_c + 2 pi
    F_f2/a``): ``tau_v mu' K_max <= StepControl.separation``. The kernel then averages the stiff
    step over the velocity's law, and ``tau_v`` need not be resolved: the same ``min(Ts, a/v*)/10``.
``hot``
    The velocity decorrelates no faster than the position moves (the paper's noise: a tip that
    rings on its spring): it must be resolved. ``tau = (sqrt(D_xi)/F_c)^2`` with the Coulomb-like
    level ``F_c`` at the noise velocity ``D_xi/(2 m F_f0)``; ``dt = tau/8`` rounded down to
    ``Ts/2^k`` (measured: 0.3 % on sigma_x for the paper, ``docs/simulator.md``), and at most a
    twentieth of the ringing period on ``k_c``.

Before this module the step switched to ``tau/8`` as soon as the velocity half of the paper's
``Tiny fluctuation condition`` failed by the margin; for ``D_xi = 1e-10 .. 1e-6 nN^2 s`` that gave
``1e-13 .. 2e-10 s``, 1e7-1e10 steps per path and simulated second (measured in
``docs/benchmarks.md``, "Noise range").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba

from .._params import Design, DesignError
from ._integrators import StepControl
from ._noise_average import velocity_law

__all__ = ["StepChoice", "choose_step", "default_dt", "REGIMES", "operating_force"]

REGIMES = ("noise-free", "linear", "noise-averaged", "hot")
#: Relative sigma_x accuracy of each regime's default step (measured, docs/benchmarks.md "Noise range").
ACCURACY = {"noise-free": 0.02, "linear": 0.02, "noise-averaged": 0.02, "hot": 0.02}
#: Kernel cost per path-step on one core [s] (measured, docs/benchmarks.md "Noise range"):
#: the exponential step, and the noise-averaged one (a 97-node quadrature of the velocity law).
COST_STEP_S = 5.0e-7
COST_AVERAGED_STEP_S = 1.0e-5
#: Python and launch overhead per kernel call [s] (measured, same table).
COST_CALL_S = 3.0e-5


@dataclass(frozen=True)
class StepChoice:
    """The base step ``simulate`` uses and why.

    Attributes
    ----------
    dt : float
        Base step [s].
    regime : str
        One of :data:`REGIMES`.
    averaging : bool
        Whether the kernel averages noise-blurred stiff steps.
    resolves : str
        Name of the time scale in ``timescales`` that the step must resolve.
    timescales : tuple of (str, float)
        The physical time scales [s] the choice used (see :func:`choose_step`).
    path_steps : float
        Estimated base path-steps of the run (refinement adds to it).
    cost_s : float
        Estimated wall time of the kernel [s] (order of magnitude).
    sigma_x_accuracy : float
        Relative accuracy of sigma_x that the regime's default step reaches (measured,
        ``docs/benchmarks.md``); NaN for a step given by the caller.
    """

    dt: float
    regime: str
    averaging: bool
    resolves: str
    timescales: tuple[tuple[str, float], ...]
    path_steps: float
    cost_s: float
    sigma_x_accuracy: float = math.nan

    def __post_init__(self) -> None:
        if not (isinstance(self.dt, float) and math.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"StepChoice.dt must be a positive finite float, got {self.dt!r}")
        if self.regime not in REGIMES:
            raise ValueError(f"StepChoice.regime must be one of {REGIMES}, got {self.regime!r}")
        names = [n for n, _ in self.timescales]
        if self.resolves not in names:
            raise ValueError(f"StepChoice.resolves {self.resolves!r} is not among the time scales {names}")
        for n, t in self.timescales:
            if not (math.isfinite(t) and t > 0):
                raise ValueError(f"StepChoice time scale {n!r} must be positive and finite, got {t!r}")
        if not (self.path_steps >= 0 and self.cost_s >= 0):
            raise ValueError("StepChoice.path_steps and cost_s must be >= 0")

    def timescale(self, name: str) -> float:
        """The time scale ``name`` [s]."""
        return dict(self.timescales)[name]

    def line(self) -> str:
        """One line for the start of a run."""
        return (f"nanofb simulate: {self.regime} regime, dt = {self.dt:.3g} s (resolves {self.resolves} = "
                f"{self.timescale(self.resolves):.3g} s), about {self.path_steps:.3g} path-steps, "
                f"{self.cost_s:.2g} s (estimate)")

    def attrs(self) -> dict[str, float | str | int]:
        """Dataset attributes (netCDF-safe: floats, ints and strings)."""
        out: dict[str, float | str | int] = {"dt_regime": self.regime, "dt_averaging": int(self.averaging),
                                             "dt_resolves": self.resolves}
        out.update({f"dt_timescale_{n}_s": float(t) for n, t in self.timescales})
        out["dt_est_path_steps"] = float(self.path_steps)
        out["dt_est_cost_s"] = float(self.cost_s)
        if math.isfinite(self.sigma_x_accuracy):
            out["dt_sigma_x_accuracy"] = float(self.sigma_x_accuracy)
        return out


def operating_force(design: Design) -> float:
    """External force [nN] at which the smooth-law tip's mean velocity is ``v*`` (noise included)."""
    p, vs = design.true_plant(), design.motion.v_star
    z = math.log(vs) - (math.log(2.0 * p.v_1) - p.F_f0 / p.F_f1)  # log(v*/v_r), v_r = 2 v_1 exp(-F_f0/F_f1)
    # asinh(e^z) = z + log 2 to double precision beyond z = 40, where e^z or v_r alone may overflow
    F_lin = p.F_f1 * (z + math.log(2.0) if z > 40.0 else math.asinh(math.exp(z)))
    if p.D_xi == 0:
        return F_lin
    kw = dict(D_xi=p.D_xi, m=p.m, F_f0=p.F_f0, F_f1=p.F_f1, v_1=p.v_1)
    lo, hi = 0.0, F_lin  # mu(0) = 0; the noise only raises mu at a given F > 0
    while velocity_law(hi, **kw)["mu"] < vs:
        lo, hi = hi, 2.0 * hi
    for _ in range(200):  # bisection: mu is increasing (its slope is beta Var > 0)
        mid = 0.5 * (lo + hi)
        if velocity_law(mid, **kw)["mu"] < vs:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-12 * hi:
            break
    return 0.5 * (lo + hi)


def _slaved_linear_ok(p, V: float, step: StepControl, v_floor: float) -> bool:
    """The kernel's ``_slaved_ok`` at velocity ``V`` (smooth law), for the regime decision."""
    vr = math.exp(math.log(2.0 * p.v_1) - p.F_f0 / p.F_f1)
    ell = math.hypot(V, vr)
    if ell == 0.0:  # v_r underflows (F_f0/F_f1 > ~700) at rest: Coulomb-like, never linear
        return False
    cs = p.F_f1 / ell
    c2 = -p.F_f1 * V / ell**3
    var = p.D_xi / (2.0 * p.m * cs)
    shift = abs(var * c2 / (2.0 * cs))
    return var <= (step.noise_lin * ell) ** 2 or shift <= step.tol_v * (abs(V) + v_floor)


def _hot_tau(p) -> float:
    """Velocity decorrelation time ``(sqrt(D_xi)/F_c)^2`` of a hot tip (Coulomb-like friction ``F_c``)."""
    vn = p.D_xi / (2.0 * p.m * max(p.F_f0, p.F_f1))
    Fc = max(p.F_f0 + p.F_f1 * math.log(max(vn / p.v_1, 1.0)), p.F_f1)
    return p.D_xi / (Fc * Fc)


#: Largest ``log(2 v_1) - F_f0/F_f1`` for which the smooth law's ``v_r`` is a float (exp(709.78) overflows).
_MAX_LOG_VR = 700.0


def _refuse_negative_friction(p) -> None:
    """Refuse, with the reason, a plant whose mean friction is negative at every representable velocity.

    ``F_f0 + F_f1 ln(v/v_1) < 0`` for every ``v < v_1 exp(-F_f0/F_f1)``; beyond ``F_f0/F_f1 ~ -700``
    that velocity (and the smooth law's ``v_r``) is not a float, and the friction would push the tip
    forward at every speed: nothing to simulate (the issue's ``F_f0 = -800 nN`` overflowed here).
    """
    if math.log(2.0 * p.v_1) - p.F_f0 / p.F_f1 > _MAX_LOG_VR:
        raise DesignError("plant.F_f0", f"F_f0/F_f1 = {p.F_f0 / p.F_f1:.4g} makes the mean friction "
                          "F_f0 + F_f1 ln(v/v_1) negative below v = v_1 exp(-F_f0/F_f1), beyond every "
                          "representable velocity: the friction would push the tip forward at every speed; "
                          f"need log(2 v_1/(nm/s)) - F_f0/F_f1 <= {_MAX_LOG_VR:g}")


def choose_step(design: Design, Ts: float, *, t_end: float | None = None, n_paths: int = 1,
                friction: str = "smooth", model: str = "inertial", scheme: str = "exponential",
                step: StepControl | None = None, dt: float | None = None, feedback: bool = True,
                threads: int | None = 1) -> StepChoice:
    """Choose the base step for ``design`` at sample period ``Ts`` (or describe a given ``dt``).

    Parameters
    ----------
    design : Design
        The design (its true plant is used).
    Ts : float
        Controller sample period [s].
    t_end, n_paths : float or None, int
        Run length [s] (default ``Ts``) and paths, for the cost estimate.
    friction, model, scheme : str
        As in ``simulate``; averaging needs ``smooth``, ``inertial`` and an ``exponential*`` scheme.
    step : StepControl or None
        Refinement settings (``noise_lin``, ``tol_v``, ``average``, ``separation``, ``v_floor``).
    dt : float or None
        A step given by the caller: the regime and time scales are still reported.
    feedback : bool
        Whether the controller runs every sample (one kernel call per sample), for the estimate.
    threads : int or None
        Threads the kernel may use, for the estimate; None: numba's thread count.

    Returns
    -------
    StepChoice
        Time scales (s): ``relax = m v*/F_f1``, ``ring = 2 pi sqrt(m/(k_c + 2 pi F_f2/a))``,
        ``ring_spring = 2 pi sqrt(m/k_c)``, ``lattice = a/v*``, ``sample = Ts``; with noise also
        ``velocity = tau_v`` and ``position = 1/(mu' K_max)`` at the operating force, and
        ``hot = (sqrt(D_xi)/F_c)^2``.
    """
    if not (isinstance(Ts, int | float) and math.isfinite(Ts) and Ts > 0):
        raise DesignError("Ts", f"must be a positive number of seconds, got {Ts!r}")
    step = step or StepControl()
    p, vs = design.true_plant(), design.motion.v_star
    _refuse_negative_friction(p)
    v_floor = step.v_floor if step.v_floor is not None else vs
    K_max = p.k_c + 2.0 * math.pi * p.F_f2 / p.a
    ts = {"relax": p.m * vs / p.F_f1, "ring": 2.0 * math.pi * math.sqrt(p.m / K_max),
          "ring_spring": 2.0 * math.pi * math.sqrt(p.m / p.k_c), "lattice": p.a / vs, "sample": float(Ts)}
    can_average = (step.average and friction == "smooth" and model == "inertial"
                   and scheme.startswith("exponential"))
    resolved = True  # the velocity's law resolved in floating point (else no noise averaging)
    if p.D_xi == 0:
        regime = "noise-free"
    else:
        ts["hot"] = _hot_tau(p)
        F_star = operating_force(design)
        law = velocity_law(F_star, D_xi=p.D_xi, m=p.m, F_f0=p.F_f0, F_f1=p.F_f1, v_1=p.v_1)
        resolved = all(math.isfinite(law[k]) and law[k] > 0 for k in ("tau_v", "mobility"))
        if resolved:
            ts["velocity"] = law["tau_v"]
            ts["position"] = 1.0 / (law["mobility"] * K_max)
        vr = math.exp(math.log(2.0 * p.v_1) - p.F_f0 / p.F_f1)
        V_star = vr * math.sinh(min(F_star / p.F_f1, 700.0))  # the slaved velocity at F*
        if not resolved:
            # the velocity's variance underflows (sqrt_D_xi = 1e-150 nN s^0.5: D_xi/(2 m F_f1/v*) ~ 1e-290):
            # the noise is below the rounding of the velocity, the motion is the noise-free one
            regime = "linear"
        elif friction == "linear" or _slaved_linear_ok(p, V_star, step, v_floor):
            regime = "linear"
        elif can_average and ts["velocity"] <= step.separation * ts["position"]:
            regime = "noise-averaged"
        else:
            regime = "hot"
    if regime == "hot":
        resolves = "hot" if ts["hot"] <= ts["ring_spring"] else "ring_spring"
        target = min(ts["hot"] / 8.0, ts["ring_spring"] / 20.0)
        k = max(0, math.ceil(math.log2(Ts / target)))
        choice_dt = min(Ts / 10.0, Ts / 2.0**k)
    else:
        resolves = "lattice" if ts["lattice"] < ts["sample"] else "sample"
        choice_dt = Ts / max(10, math.ceil(10.0 * Ts / ts[resolves]))
    accuracy = ACCURACY[regime]
    if dt is not None:
        choice_dt, accuracy = float(dt), math.nan
    T = float(t_end) if t_end is not None else float(Ts)
    path_steps = n_paths * T / choice_dt
    per = COST_AVERAGED_STEP_S if regime == "noise-averaged" else COST_STEP_S
    calls = T / Ts if feedback else min(T / Ts, 1000.0)
    if threads is None:
        threads = numba.get_num_threads()
    cost = path_steps * per / max(1, min(int(threads), int(n_paths))) + calls * COST_CALL_S
    averaging = bool(can_average and resolved and regime in ("linear", "noise-averaged"))
    return StepChoice(dt=choice_dt, regime=regime, averaging=averaging,
                      resolves=resolves, timescales=tuple(ts.items()), path_steps=path_steps, cost_s=cost,
                      sigma_x_accuracy=accuracy)


def default_dt(design: Design, Ts: float) -> float:
    """Default base step [s] (:func:`choose_step` with the default settings)."""
    return choose_step(design, Ts).dt
