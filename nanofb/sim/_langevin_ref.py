"""Reference Langevin schemes for the linear oscillator, and its exact statistics.

The 1-D Langevin oscillator (linear friction, constant force ``f``)::

    dx = v dt,   m dv = (-K x - c v + f) dt + sigma dW,

with ``gamma = c/m``. For nanofb's tip, ``K = k_c + k_x``, ``c = F_f1/v*`` (the
paper's law linearized at ``v*``) and ``gamma = 6.7e9 1/s``. The schemes below
are small vectorized-numpy one-step maps with a common signature
``step(osc, x, v, h, xi) -> (x, v)``, ``xi`` of shape ``(n_noise, n_paths)``
standard normals; :data:`LANGEVIN_SCHEMES` is their registry. They are used
to measure what each scheme does at ``gamma h >> 1``
(``tests/test_sim_langevin_facts.py``, ``benchmarks/bench_sim_langevin.py``).

Each scheme is affine in ``(x, v, xi)``, so its exact law is that of a linear
recursion ``z' = M z + b + L xi``: :func:`scheme_law` extracts ``M, L`` by
applying the scheme to unit inputs (in units of the exact standard deviations,
to keep the 2x2 matrices well conditioned) and returns the scheme's own
stationary covariance and autocorrelation, with no sampling error.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from scipy.linalg import expm, solve_discrete_lyapunov

__all__ = [
    "Oscillator",
    "LangevinScheme",
    "LANGEVIN_SCHEMES",
    "SchemeLaw",
    "scheme_law",
    "zoh_loop_law",
    "RefPaths",
    "run_scheme",
]


@dataclass(frozen=True)
class Oscillator:
    """Parameters of ``m dv = (-K x - c v + f) dt + sigma dW``, ``dx = v dt`` (internal units)."""

    m: float
    K: float
    c: float
    sigma: float
    f: float = 0.0

    def __post_init__(self):
        for name in ("m", "K", "c", "sigma"):
            val = getattr(self, name)
            if not (isinstance(val, int | float) and math.isfinite(val) and val > 0):
                raise ValueError(f"Oscillator.{name} must be a positive finite number, got {val!r}")
        if not math.isfinite(self.f):
            raise ValueError(f"Oscillator.f must be finite, got {self.f!r}")

    @classmethod
    def from_design(cls, design, *, open_loop: bool = False) -> Oscillator:
        """The tip with friction linearized at ``v*``: ``K = k_c (+ k_x unless open_loop)``, ``f = 0``."""
        p = design.plant
        K = p.k_c + (0.0 if open_loop else design.controller.k_x)
        return cls(m=p.m, K=K, c=p.F_f1 / design.motion.v_star, sigma=math.sqrt(p.D_xi))

    @property
    def gamma(self) -> float:
        """Velocity relaxation rate ``c/m`` [1/s]."""
        return self.c / self.m

    @property
    def omega0(self) -> float:
        """Undamped angular frequency ``sqrt(K/m)`` [1/s]."""
        return math.sqrt(self.K / self.m)

    @property
    def var_x(self) -> float:
        """Exact stationary variance of ``x``, ``sigma^2/(2 c K)``."""
        return self.sigma**2 / (2.0 * self.c * self.K)

    @property
    def var_v(self) -> float:
        """Exact stationary variance of ``v``, ``sigma^2/(2 c m)`` (= k_B T/m)."""
        return self.sigma**2 / (2.0 * self.c * self.m)

    @property
    def mean_x(self) -> float:
        """Exact stationary mean of ``x``, ``f/K`` (the mean of ``v`` is 0)."""
        return self.f / self.K

    def rates(self) -> tuple[complex, complex]:
        """Roots of ``m s^2 + c s + K``: ``(slow, fast)``; complex pair when underdamped."""
        g, w2 = self.gamma, self.K / self.m
        disc = 0.25 * g * g - w2
        if disc >= 0.0:
            fast = -(0.5 * g + math.sqrt(disc))
            return complex(w2 / fast), complex(fast)  # product of the roots is w2: no cancellation
        wd = math.sqrt(-disc)
        return complex(-0.5 * g, wd), complex(-0.5 * g, -wd)

    @property
    def relaxation_time(self) -> float:
        """Integrated autocorrelation time of ``x``, ``int_0^inf C_x/C_x(0) = c/K`` exactly [s]."""
        return self.c / self.K

    def autocorrelation(self, tau) -> np.ndarray:
        """Exact stationary ``C_x(tau) = Cov(x(t), x(t + |tau|))`` [nm^2].

        Overdamped (``gamma > 2 omega0``, roots ``l1 > l2``):
        ``Vx (l1 e^{l2 t} - l2 e^{l1 t})/(l1 - l2)``; underdamped:
        ``Vx e^{-gamma t/2} (cos wd t + gamma/(2 wd) sin wd t)``; critical:
        ``Vx e^{-gamma t/2} (1 + gamma t/2)``.
        """
        t = np.abs(np.asarray(tau, dtype=float))
        g, w2 = self.gamma, self.K / self.m
        disc = 0.25 * g * g - w2
        if disc > 0.0:
            l1, l2 = (r.real for r in self.rates())
            mu2 = 2.0 * math.sqrt(disc)  # l1 - l2
            out = (-l2 * np.exp(l1 * t) + l1 * np.exp(l2 * t)) / mu2
        elif disc < 0.0:
            wd = math.sqrt(-disc)
            out = np.exp(-0.5 * g * t) * (np.cos(wd * t) + 0.5 * g / wd * np.sin(wd * t))
        else:
            out = np.exp(-0.5 * g * t) * (1.0 + 0.5 * g * t)
        return self.var_x * out


def _em(osc: Oscillator, x, v, h, xi):
    a = (-osc.K * x - osc.c * v + osc.f) / osc.m
    return x + h * v, v + h * a + osc.sigma * math.sqrt(h) / osc.m * xi[0]


def _implicit(osc: Oscillator, x, v, h, xi):
    # m v' = m v + h (f - K (x + h v') - c v') + sigma sqrt(h) xi,  x' = x + h v'
    vn = (osc.m * v + h * (osc.f - osc.K * x) + osc.sigma * math.sqrt(h) * xi[0]) / (
        osc.m + h * osc.c + h * h * osc.K
    )
    return x + h * vn, vn


def _baoab(osc: Oscillator, x, v, h, xi):
    e = math.exp(-osc.gamma * h)
    s = math.sqrt(osc.var_v * -math.expm1(-2.0 * osc.gamma * h))
    v = v + 0.5 * h * (osc.f - osc.K * x) / osc.m
    x = x + 0.5 * h * v
    v = e * v + s * xi[0]
    x = x + 0.5 * h * v
    return x, v + 0.5 * h * (osc.f - osc.K * x) / osc.m


def _gjf(osc: Oscillator, x, v, h, xi):
    g = 0.5 * osc.c * h / osc.m
    b = 1.0 / (1.0 + g)
    a = (1.0 - g) * b
    beta = osc.sigma * math.sqrt(h) * xi[0]  # N(0, 2 c kT h)
    F = osc.f - osc.K * x
    xn = x + b * h * v + b * h * h / (2.0 * osc.m) * F + b * h / (2.0 * osc.m) * beta
    Fn = osc.f - osc.K * xn
    return xn, a * v + h / (2.0 * osc.m) * (a * F + Fn) + b / osc.m * beta


def eb_covariance(osc: Oscillator, h: float) -> tuple[float, float, float]:
    """Covariance ``(Vxx, Vxv, Vvv)`` of the noise of one exact OU step (free particle with friction).

    ``Vvv = (kT/m)(1 - e^2)``, ``Vxv = (kT/m)(1 - e)^2/gamma``,
    ``Vxx = (kT/m)(2 gamma h - 2E - E^2)/gamma^2`` with ``e = exp(-gamma h)``,
    ``E = 1 - e`` (Chandrasekhar 1943; Ermak & Buckholz 1980).
    """
    g = osc.gamma
    E = -math.expm1(-g * h)
    kt = osc.var_v
    return kt * (2.0 * (g * h - E) - E * E) / g**2, kt * E * E / g, kt * E * (2.0 - E)


def _eb(osc: Oscillator, x, v, h, xi):
    g = osc.gamma
    E = -math.expm1(-g * h)
    vxx, vxv, vvv = eb_covariance(osc, h)
    F = (osc.f - osc.K * x) / osc.c  # frozen force as a drift velocity
    sv = math.sqrt(vvv)
    nv = sv * xi[0]
    nx = vxv / sv * xi[0] + math.sqrt(max(vxx - vxv * vxv / vvv, 0.0)) * xi[1]
    return x + v * E / g + F * (h - E / g) + nx, v * (1.0 - E) + F * E + nv


@dataclass(frozen=True)
class LangevinScheme:
    """A reference scheme: one-step map, number of normals per step, and literature."""

    name: str
    step: Callable
    n_noise: int
    reference: str


#: Registry of the reference schemes (all linear friction, constant force).
LANGEVIN_SCHEMES: dict[str, LangevinScheme] = {
    "euler-maruyama": LangevinScheme("euler-maruyama", _em, 1, "Kloeden & Platen 1992"),
    "implicit-euler": LangevinScheme("implicit-euler", _implicit, 1, "drift-implicit Euler, K&P 1992 12.2"),
    "baoab": LangevinScheme("baoab", _baoab, 1, "Leimkuhler & Matthews, AMRX 2013"),
    "gjf": LangevinScheme("gjf", _gjf, 1, "Gronbech-Jensen & Farago, Mol. Phys. 111 (2013)"),
    "ermak-buckholz": LangevinScheme(
        "ermak-buckholz", _eb, 2, "Ermak & Buckholz, J. Comput. Phys. 35 (1980)"
    ),
}


def _scheme(name: str) -> LangevinScheme:
    if name not in LANGEVIN_SCHEMES:
        raise KeyError(f"unknown scheme {name!r}; known: {', '.join(LANGEVIN_SCHEMES)}")
    return LANGEVIN_SCHEMES[name]


@dataclass(frozen=True)
class SchemeLaw:
    """Exact law of a scheme's linear recursion, in units of the exact standard deviations.

    ``M`` (2x2) and ``L`` (2 x n_noise) act on ``(x/sqrt(Vx), v/sqrt(Vv))``.
    ``P`` is the scheme's stationary covariance in those units (``None`` when
    the spectral radius is >= 1), so ``P[0, 0]`` and ``P[1, 1]`` are the
    ratios ``Var x / exact`` and ``Var v / exact``.
    """

    h: float
    M: np.ndarray
    L: np.ndarray
    spectral_radius: float
    P: np.ndarray | None

    @property
    def stable(self) -> bool:
        return self.P is not None

    def autocorrelation(self, lags) -> np.ndarray:
        """``C_x(k h)/Vx_exact`` of the stationary scheme at integer lags ``k``."""
        if self.P is None:
            raise ValueError("the scheme is unstable at this step: it has no stationary law")
        ks = np.atleast_1d(lags)
        return np.array([(np.linalg.matrix_power(self.M, int(k)) @ self.P)[0, 0] for k in ks])

    def tau_int(self) -> float:
        """Integrated autocorrelation time of ``x`` [s]: ``h (sum_{k>=0} rho_k - 1/2)``."""
        if self.P is None:
            raise ValueError("the scheme is unstable at this step: it has no stationary law")
        S = np.linalg.solve(np.eye(2) - self.M, self.P)
        return self.h * (S[0, 0] / self.P[0, 0] - 0.5)


def scheme_law(name: str, osc: Oscillator, h: float) -> SchemeLaw:
    """Extract the scheme's exact one-step law and its stationary covariance at step ``h``."""
    sch = _scheme(name)
    o = replace(osc, f=0.0)
    sx, sv = math.sqrt(o.var_x), math.sqrt(o.var_v)
    n = 2 + sch.n_noise
    x = np.zeros(n)
    v = np.zeros(n)
    x[0], v[1] = sx, sv
    xi = np.zeros((sch.n_noise, n))
    xi[np.arange(sch.n_noise), 2 + np.arange(sch.n_noise)] = 1.0
    xn, vn = sch.step(o, x, v, h, xi)
    T = np.vstack([xn / sx, vn / sv])
    M, L = T[:, :2], T[:, 2:]
    rho = float(np.max(np.abs(np.linalg.eigvals(M))))
    P = solve_discrete_lyapunov(M, L @ L.T) if rho < 1.0 else None
    return SchemeLaw(h=h, M=M, L=L, spectral_radius=rho, P=P)


def zoh_loop_law(osc: Oscillator, k_fb: float, Ts: float) -> SchemeLaw:
    """Exact law at the samples of ``osc`` under the held feedback force ``-k_fb x_k`` (zero-order hold).

    The plant spring is ``osc.K``; units are the standard deviations of the
    continuous loop with spring ``osc.K + k_fb``. ``Phi = e^{A Ts}`` and the
    held-force response come from one exponential of the augmented matrix; the
    noise covariance is ``Q = P_ol - Phi P_ol Phi^T`` with the open-loop
    stationary covariance ``P_ol`` (exact for a stable ``A``, and free of the
    overflow of Van Loan's method at ``gamma Ts >> 1``).
    """
    cl = replace(osc, K=osc.K + k_fb, f=0.0)
    sx, sv = math.sqrt(cl.var_x), math.sqrt(cl.var_v)
    aug = np.zeros((3, 3))  # state (x/sx, v/sv, held force/sx)
    aug[0, 1] = sv / sx
    aug[1, 0], aug[1, 1], aug[1, 2] = -osc.K * sx / (osc.m * sv), -osc.gamma, sx / (osc.m * sv)
    E = expm(aug * Ts)
    Phi, Gam = E[:2, :2], E[:2, 2]
    P_ol = np.diag([osc.var_x / cl.var_x, 1.0])
    Q = P_ol - Phi @ P_ol @ Phi.T
    M = Phi - k_fb * np.outer(Gam, [1.0, 0.0])
    w, U = np.linalg.eigh(0.5 * (Q + Q.T))
    rho = float(np.max(np.abs(np.linalg.eigvals(M))))
    P = solve_discrete_lyapunov(M, Q) if rho < 1.0 else None
    return SchemeLaw(h=Ts, M=M, L=U * np.sqrt(np.maximum(w, 0.0)), spectral_radius=rho, P=P)


@dataclass(frozen=True)
class RefPaths:
    """Sampled paths of a reference scheme: ``x``, ``v`` of shape ``(n_paths, n_out)`` at times ``t``.

    ``diverged_at`` is the step at which a path was found outside ``|x - f/K| < 1e100 sqrt(Vx)``
    (NaN afterwards), or -1; unstable schemes are checked every step.
    """

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    diverged_at: np.ndarray


def run_scheme(
    name: str,
    osc: Oscillator,
    h: float,
    *,
    n_steps: int,
    n_paths: int,
    seed: int,
    every: int = 1,
    x0: np.ndarray | None = None,
    v0: np.ndarray | None = None,
) -> RefPaths:
    """Integrate ``n_paths`` paths for ``n_steps`` steps, storing every ``every``-th state.

    The default initial state is drawn from the exact stationary law (``x``
    and ``v`` independent Gaussians), so a scheme that keeps that law needs no
    burn-in. One Python loop over steps, vectorized over paths.
    """
    sch = _scheme(name)
    if n_steps < 1 or every < 1 or n_steps % every:
        raise ValueError("n_steps must be a positive multiple of every")
    rng = np.random.default_rng(seed)
    sx, sv = math.sqrt(osc.var_x), math.sqrt(osc.var_v)
    x = osc.mean_x + sx * rng.standard_normal(n_paths) if x0 is None else np.array(x0, dtype=float)
    v = sv * rng.standard_normal(n_paths) if v0 is None else np.array(v0, dtype=float)
    n_out = n_steps // every + 1
    X, V = np.empty((n_paths, n_out)), np.empty((n_paths, n_out))
    X[:, 0], V[:, 0] = x, v
    div = np.full(n_paths, -1)
    lim = 1e100 * sx
    # an unstable scheme grows by at most ~gamma h per step: check every step; a stable one rarely
    check = 64 if scheme_law(name, osc, h).stable else 1
    block = max(1, min(n_steps, 2**20 // (n_paths * sch.n_noise)))
    for i0 in range(0, n_steps, block):
        Z = rng.standard_normal((min(block, n_steps - i0), sch.n_noise, n_paths))
        for j, z in enumerate(Z):
            x, v = sch.step(osc, x, v, h, z)
            if (i0 + j + 1) % check == 0:
                bad = ~(np.abs(x - osc.mean_x) < lim)
                if bad.any():  # stop before the next step can overflow (growth per step < 1e100)
                    div[bad & (div < 0)] = i0 + j + 1
                    x, v = np.where(bad, np.nan, x), np.where(bad, np.nan, v)
            if (i0 + j + 1) % every == 0:
                k = (i0 + j + 1) // every
                X[:, k], V[:, k] = x, v
    return RefPaths(t=h * every * np.arange(n_out), x=X, v=V, diverged_at=div)
