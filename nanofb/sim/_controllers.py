"""Python sampled-data controllers (the slow path): estimators, control laws, and their pairing.

The simulator calls a Python controller at the sample instants ``t_k = k Ts``
with the measurement of the interval ``(t_{k-1}, t_k]`` and holds the returned
control until ``t_{k+1}`` (zero-order hold). Everything here is vectorized
over paths (numpy arrays of shape ``(n_paths,)``); the plant between samples
is the compiled kernel's business, so adding an estimator or a law never
touches the integrator. The simulator returns to Python once per sample for
these (about 0.1 ms a sample for 20 paths); the built-ins also run compiled inside the kernel
(:mod:`nanofb.sim._kbuiltins`, the default), and these classes are their
reference implementations (``simulate(..., controller_impl="python")``).

Measurement
    ``F_m[k] = (1/Ts) int_{t_{k-1}}^{t_k} k_c,true (u - x) dt + eta_k`` with
    ``eta_k ~ N(0, D_eta/Ts)``: an integrate-and-dump sampler, which is the
    exact sampled form of the white measurement noise of strength ``D_eta``.

Built-in estimators
    ``paper``: the window filter ``Fhat(t) = (1/T) int_{t-T}^t e^{-gamma (t-tau)} F_m dtau``
    with the measurement piecewise constant over samples, realized in O(1)
    per sample by ``S_k = r S_{k-1} + F_k - r^N F_{k-N}`` (``r = e^{-gamma Ts}``,
    ``N = T/Ts`` taps in a ring buffer, exact re-summation every ``N`` samples,
    per path in a fixed order, so that round-off cannot accumulate), ``Fhat_k = Ts c S_k / T`` with
    ``c = (1 - r)/(gamma Ts)``; its DC gain is exactly the continuous one,
    ``(1 - e^{-gamma T})/(gamma T)``. The history before ``t = 0`` is the
    force consistent with the initial estimate, ``k_c (u_0 - xhat_0)``.
    Loop rule (``paper``): solve ``xhat_k = u(xhat_k) - Fhat_k/k_c`` at the
    sample (causal: it uses measurements up to ``t_k`` only) and take the
    root nearest to ``xhat_{k-1}``; the number of roots is recorded.
    ``paper-zoh`` uses ``xhat_k = u_{k-1} - Fhat_k/k_c`` instead, which with
    the paper's gains is an unstable discrete loop (documented, measured).
    ``analysis``: ``xhat_k = x(t_k) + dxhat0 exp(-gamma_ft t_k)``, the
    estimator the paper's analysis assumes.
    ``ideal``: ``xhat_k = x(t_k)``.
    ``direct`` and ``kalman`` (:mod:`nanofb.sim._estimators_py`, numbers from
    :mod:`nanofb.estimators`): the force reading's position, optionally low-passed, and a
    steady-state Kalman filter of the sampled tip.

Built-in law
    ``paper``: ``Real-time feedback control`` with nominal parameters,
    ``u = x* + [F_f0 + F_f1 ln(v*/v_1) + F_f2 sin(2 pi xhat/a) - k_x e - k_I q]/k_c``,
    ``e = xhat - x*``, ``q`` by the trapezoidal rule on the samples; ``feedforward=False``
    (a factory keyword of every paired controller) drops the lattice term.
    :meth:`PaperLaw.loop_roots` counts the solutions of the simultaneous
    equation ``xhat = u(xhat) - Fhat/k_c`` that a non-causal realization
    would have to pick from.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .._params import Design, DesignError
from ..estimators import PaperWindow, implementations
from ._loop import loop_root_count, nearest_roots

__all__ = [
    "Measurement",
    "Estimator",
    "Law",
    "PythonController",
    "PaperEstimator",
    "AnalysisEstimator",
    "IdealEstimator",
    "PaperLaw",
    "OpenLoop",
    "SampledController",
    "PYTHON_CONTROLLERS",
    "paired",
    "loop_root_count",
    "loop_unique",
]


@dataclass(frozen=True)
class Measurement:
    """What a controller sees at sample ``k``: time, measured force, and the true position.

    ``x`` is there for the idealized estimators (``analysis``, ``ideal``);
    a realizable estimator uses ``F_m`` only. ``u`` is the applied command's mean over the
    interval when the design has an actuator (``[controller] latency``, ``dac_bits``), which the
    estimator reads as ``u_prev``; ``None`` (an ideal actuator): the controller's own last command.
    """

    k: int
    t: float
    F_m: np.ndarray
    x: np.ndarray
    u: np.ndarray | None = None


class Estimator:
    """Base class of position estimators (override :meth:`start` and :meth:`update`)."""

    #: True when ``xhat`` depends on the control of the same instant (algebraic loop).
    uses_control = False

    def __init__(self, design: Design, *, Ts: float, n_paths: int):
        self.design = design
        self.Ts = Ts
        self.n_paths = n_paths

    def start(self, x0: np.ndarray, xhat0: np.ndarray, u0: np.ndarray) -> None:
        """Initialize with the initial state, initial estimate and initial control."""

    def update(self, y: Measurement, u_prev: np.ndarray) -> np.ndarray:
        """Return ``xhat_k`` from the measurement and the control held over the last interval."""
        raise NotImplementedError


class Law:
    """Base class of control laws (override :meth:`start` and :meth:`control`)."""

    def __init__(self, design: Design, *, Ts: float, n_paths: int):
        self.design = design
        self.Ts = Ts
        self.n_paths = n_paths

    def start(self, xhat0: np.ndarray) -> np.ndarray:
        """Return the initial control ``u_0`` for the initial estimate."""
        raise NotImplementedError

    def control(self, k: int, t: float, xhat: np.ndarray) -> np.ndarray:
        """Return ``u_k`` for the estimate ``xhat_k``."""
        raise NotImplementedError


class PythonController:
    """The per-sample Python protocol (the slow path): the simulator returns to Python at every sample.

    Subclass it (or pair an :class:`Estimator` with a :class:`Law`) for prototyping; for speed,
    write a :class:`~nanofb.sim.CompiledController` instead, which runs inside the kernel.
    ``feedback = False`` lets the simulator skip per-sample calls. (The controller *gains* of a
    design are :class:`nanofb.ControllerParams`.)
    """

    feedback = True
    #: Ramp rate of ``u`` between samples (0: zero-order hold).
    u_rate = 0.0

    def start(self, x0: np.ndarray) -> np.ndarray:
        """Return ``u_0`` (shape ``(n_paths,)``)."""
        raise NotImplementedError

    def sample(self, y: Measurement) -> np.ndarray:
        """Return ``u_k`` from the measurement at sample ``k``."""
        raise NotImplementedError

    @property
    def xhat(self) -> np.ndarray:
        """Current position estimate (NaN where the controller has none)."""
        return np.full(self.n_paths, np.nan)

    def report(self) -> dict[str, np.ndarray]:
        """Per-path diagnostics to store in the result (name -> array of shape (n_paths,))."""
        return {}


class PaperEstimator(Estimator):
    """The paper's window filter and position estimate ``xhat = u - Fhat/k_c``, realized causally.

    ``rule`` resolves the algebraic loop between ``xhat`` and ``u``:
    ``"solve"`` solves ``xhat_k = u(xhat_k) - Fhat_k/k_c`` at each sample and
    takes the root nearest to ``xhat_{k-1}`` (needs a law with ``solve_loop``);
    ``"zoh"`` uses the control held over the last interval,
    ``xhat_k = u_{k-1} - Fhat_k/k_c`` (explicit, but with the paper's law the
    loop ``u_{k-1} -> u_k`` has gain ``(F_f2 2 pi/a cos - k_x)/k_c``, magnitude
    far above 1: it diverges within a few samples).
    """

    uses_control = True

    def __init__(self, design: Design, *, Ts: float, n_paths: int, rule: str = "solve"):
        super().__init__(design, Ts=Ts, n_paths=n_paths)
        if rule not in ("solve", "zoh"):
            raise ValueError(f"unknown loop rule {rule!r}; known: solve, zoh")
        self.rule = rule
        w = PaperWindow(rule=rule).coefficients(design, Ts=Ts)  # the window's numbers, written once
        self.N, self.r, self.rN, self.gain, self.powers = w.N, w.r, w.rN, w.gain, w.powers
        self.buf = np.zeros((self.N, n_paths))
        self.S = np.zeros(n_paths)
        self.Fhat = np.zeros(n_paths)

    @property
    def dc_gain(self) -> float:
        """Static gain of the realized filter, ``(1 - e^{-gamma T})/(gamma T)``."""
        return float(self.gain * self.powers.sum())

    def start(self, x0, xhat0, u0):
        f0 = self.design.plant.k_c * (u0 - xhat0)
        self.buf[:] = f0
        self.S = f0 * self.powers.sum()
        self.Fhat = self.gain * self.S

    def filter(self, y: Measurement) -> np.ndarray:
        """Feed the measurement of sample ``k`` and return ``Fhat_k``."""
        i = y.k % self.N
        old = self.buf[i].copy()
        self.buf[i] = y.F_m
        if i == 0:  # exact re-summation, newest first, path by path in a fixed order (not BLAS, whose
            S = np.zeros(self.buf.shape[1])  # rounding depends on the number of paths)
            for j in range(self.N):
                S = S + self.powers[j] * self.buf[(y.k - j) % self.N]
            self.S = S
        else:
            self.S = self.r * self.S + y.F_m - self.rN * old
        self.Fhat = self.gain * self.S
        return self.Fhat

    def update(self, y, u_prev):
        return u_prev - self.filter(y) / self.design.plant.k_c


class AnalysisEstimator(Estimator):
    """``xhat - x`` decays exactly as ``exp(-gamma_ft t)`` (the paper's analysis)."""

    def update(self, y, u_prev):
        d = self.design
        return y.x + d.initial.dxhat0 * math.exp(-d.controller.gamma_ft * y.t)


class IdealEstimator(Estimator):
    """``xhat = x``."""

    def update(self, y, u_prev):
        return y.x.copy()


class PaperLaw(Law):
    """The paper's ``Real-time feedback control`` with nominal parameters.

    ``feedforward=False`` drops the lattice term ``F_f2 sin(2 pi xhat/a)`` (the law then has no
    lattice model; a loop with ``k_c + k_x > 2 pi F_f2/a`` is stiff enough without it).
    """

    def __init__(self, design: Design, *, Ts: float, n_paths: int, feedforward: bool = True):
        super().__init__(design, Ts=Ts, n_paths=n_paths)
        if not isinstance(feedforward, bool):
            raise DesignError("controller.feedforward", f"must be true or false, got {feedforward!r}")
        p = design.plant
        self.feedforward = feedforward
        #: Amplitude of the lattice feed-forward: ``F_f2``, or 0 without the feed-forward.
        self.F_ff = p.F_f2 if feedforward else 0.0
        self.F_mean = p.F_f0 + p.F_f1 * math.log(design.motion.v_star / p.v_1)
        self.q = np.zeros(n_paths)
        self.e_prev = np.zeros(n_paths)

    def _u(self, t, xhat, e):
        d = self.design
        p, c = d.plant, d.controller
        with np.errstate(over="ignore", invalid="ignore"):  # a diverged path (flagged by the kernel) is inf
            lattice = self.F_ff * np.sin(2.0 * math.pi * xhat / p.a)
        return d.motion.v_star * t + (self.F_mean + lattice - c.k_x * e - c.k_I * self.q) / p.k_c

    def start(self, xhat0):
        self.q = np.zeros(self.n_paths)
        self.e_prev = np.asarray(xhat0, dtype=float).copy()
        return self._u(0.0, xhat0, self.e_prev)

    def control(self, k, t, xhat):
        e = xhat - self.design.motion.v_star * t
        self.q = self.q + 0.5 * self.Ts * (self.e_prev + e)
        self.e_prev = e
        return self._u(t, xhat, e)

    def loop_roots(self, t: float, Fhat: np.ndarray) -> np.ndarray:
        """Roots of the simultaneous estimator/law equation at this sample (call before :meth:`control`).

        With ``q_k = q_{k-1} + Ts (e_{k-1} + xhat - x*)/2`` the equation
        ``k_c xhat = k_c u(xhat) - Fhat`` reads
        ``K xhat - F_ff sin(2 pi xhat/a) = K x* + F_mean - k_I (q_{k-1} + Ts e_{k-1}/2) - Fhat``
        with ``K = k_c + k_x + k_I Ts/2`` (``F_ff = F_f2``, or 0 without the feed-forward: one root).
        """
        d = self.design
        p, c = d.plant, d.controller
        K = p.k_c + c.k_x + 0.5 * self.Ts * c.k_I
        rhs = K * d.motion.v_star * t + self.F_mean - c.k_I * (self.q + 0.5 * self.Ts * self.e_prev) - Fhat
        return loop_root_count(rhs, K=K, A=self.F_ff, a=p.a)

    def solve_loop(self, t: float, Fhat: np.ndarray, xhat_prev: np.ndarray) -> np.ndarray:
        """Solve ``xhat = u(xhat) - Fhat/k_c`` (see :meth:`loop_roots`), root nearest ``xhat_prev``."""
        d = self.design
        p, c = d.plant, d.controller
        K = p.k_c + c.k_x + 0.5 * self.Ts * c.k_I
        rhs = K * d.motion.v_star * t + self.F_mean - c.k_I * (self.q + 0.5 * self.Ts * self.e_prev) - Fhat
        return nearest_roots(np.ascontiguousarray(rhs, dtype=float),
                             np.ascontiguousarray(xhat_prev, dtype=float), K, self.F_ff, p.a)


class SampledController(PythonController):
    """An estimator and a law, sampled at ``Ts`` with zero-order hold."""

    def __init__(self, design: Design, estimator: Estimator, law: Law):
        self.design = design
        self.est = estimator
        self.law = law
        self.n_paths = estimator.n_paths
        self._xhat = np.zeros(self.n_paths)
        self._u = np.zeros(self.n_paths)
        self.roots_max = np.ones(self.n_paths, dtype=np.int64)
        self.nonunique = np.zeros(self.n_paths, dtype=np.int64)
        self.samples = 0
        self._check_loop = estimator.uses_control and hasattr(law, "loop_roots")
        if getattr(estimator, "rule", None) == "solve" and not hasattr(law, "solve_loop"):
            raise TypeError(f"{type(law).__name__} has no solve_loop: use the estimator rule 'zoh'")

    def start(self, x0):
        xhat0 = x0 + self.design.initial.dxhat0
        u0 = self.law.start(xhat0)
        self.est.start(x0, xhat0, u0)
        self._xhat, self._u = xhat0, u0
        return u0

    def sample(self, y):
        if self._check_loop and self.est.rule == "solve":
            Fhat = self.est.filter(y)
            roots = self.law.loop_roots(y.t, Fhat)
            xhat = self.law.solve_loop(y.t, Fhat, self._xhat)
        else:
            xhat = self.est.update(y, self._u if y.u is None else y.u)
            roots = self.law.loop_roots(y.t, self.est.Fhat) if self._check_loop else None
        if roots is not None:
            np.maximum(self.roots_max, roots, out=self.roots_max)
            self.nonunique += roots > 1
        u = self.law.control(y.k, y.t, xhat)
        self.samples += 1
        self._xhat, self._u = xhat, u
        return u

    @property
    def xhat(self):
        return self._xhat

    def report(self):
        if not self._check_loop:
            return {}
        frac = self.nonunique / max(self.samples, 1)
        return {"loop_roots_max": self.roots_max.copy(), "loop_nonunique_fraction": frac}


class OpenLoop(PythonController):
    """``u = v* t`` exactly (a ramp, not a staircase)."""

    feedback = False

    def __init__(self, design: Design, *, Ts: float, n_paths: int):
        self.design = design
        self.n_paths = n_paths
        self.u_rate = design.motion.v_star

    def start(self, x0):
        return np.zeros(self.n_paths)

    def sample(self, y):
        return np.full(self.n_paths, self.design.motion.v_star * y.t)


ControllerFactory = Callable[..., PythonController]


def loop_unique(design: Design, *, feedforward: bool = True) -> int:
    """1 when the estimator/law loop ``xhat = u(xhat) - Fhat/k_c`` has one root for every input.

    That is ``2 pi F_ff/a <= k_c + k_x`` with the law's lattice amplitude ``F_ff`` (``F_f2``, or
    0 without the feed-forward).
    """
    p, c = design.plant, design.controller
    return int(2 * math.pi * (p.F_f2 if feedforward else 0.0) / p.a <= p.k_c + c.k_x)


#: Factory keywords that go to the law (the rest go to the estimator).
LAW_OPTIONS = ("feedforward",)


def paired(est_cls: type[Estimator], law_cls: type[Law], **est_kw) -> ControllerFactory:
    """Factory of a :class:`SampledController` pairing ``est_cls`` and ``law_cls``.

    The factory's keyword options :data:`LAW_OPTIONS` go to the law, the others to the estimator.
    """

    def make(design: Design, *, Ts: float, n_paths: int, **options) -> PythonController:
        law_kw = {k: options.pop(k) for k in LAW_OPTIONS if k in options}
        return SampledController(
            design, est_cls(design, Ts=Ts, n_paths=n_paths, **est_kw, **options),
            law_cls(design, Ts=Ts, n_paths=n_paths, **law_kw),
        )

    make.__doc__ = (f"{est_cls.__name__} + {law_cls.__name__}, sampled with zero-order hold; keywords "
                    f"{', '.join(LAW_OPTIONS)} go to the law, others to the estimator.")
    return make


#: The Python reference implementations of the built-in controllers (slow path):
#: ``factory(design, *, Ts, n_paths, **options) -> PythonController`` (``feedforward=False`` for the
#: paper law): the open loop, and the estimators of :data:`nanofb.estimators.ESTIMATOR_ENTRIES` whose
#: Python reference is in this module, paired with the paper's law (a view; ``direct`` and ``kalman``
#: are in :mod:`nanofb.sim._estimators_py`).
PYTHON_CONTROLLERS: dict[str, ControllerFactory] = {
    "open-loop": OpenLoop,
    **{name: paired(cls, PaperLaw, **options)
       for name, (cls, options) in implementations("python", __name__).items()},
}
