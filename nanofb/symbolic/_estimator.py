"""The force-sensing estimator, derived: window filter, static bias, algebraic loop.

The paper's estimator is ``Fhat(t) = (1/T) int_{t-T}^t exp(-gamma_ft (t - tau)) F_p^m(tau) dtau``
(``Estimation of the measured pushing force``) and ``xhat = u - Fhat/k_c``
(``Estimations of the position``). Writing ``h = u - x`` (so ``F_p = k_c h``),
``xhat - x = h - H * h`` with ``H`` the filter's transfer function: the
estimate is exact only where ``H = 1``. The appendix's model
``d(xhat - x) = -gamma_ft (xhat - x) dt`` drops this.
"""

from __future__ import annotations

import sympy as sp

from ._cache import disk_cached
from ._paper_bounds import max_abs_over_phase
from ._symbols import SYMBOLS, s, x_star

__all__ = [
    "exprel",
    "window_filter_response",
    "filter_dc_gain",
    "estimator_static_bias",
    "estimator_lattice_error",
    "estimator_loop_slope",
    "estimator_noise",
    "zoh_lattice_force_error",
]


class exprel(sp.Function):  # noqa: N801  (the scipy.special name)
    """``exprel(z) = (exp(z) - 1)/z``, ``exprel(0) = 1`` (scipy.special.exprel)."""

    @classmethod
    def eval(cls, z):
        if z.is_zero:
            return sp.S.One

    def _eval_rewrite_as_exp(self, z, **kwargs):
        return (sp.exp(z) - 1) / z

    def _eval_is_positive(self):
        return self.args[0].is_real


@disk_cached
def window_filter_response() -> sp.Expr:
    """Transfer function ``H(s)`` of the window filter, by integrating its kernel.

    ``H(s) = (1/T) int_0^T exp(-gamma_ft tau) exp(-s tau) dtau
    = (1 - exp(-(s + gamma_ft) T)) / ((s + gamma_ft) T)``.
    """
    tau = sp.Symbol("tau", positive=True)
    T, g = SYMBOLS["T"], SYMBOLS["gamma_ft"]
    H = sp.integrate(sp.exp(-(g + s) * tau), (tau, 0, T), conds="none") / T
    return sp.simplify(H)


@disk_cached
def filter_dc_gain() -> sp.Expr:
    """``H(0) = (1 - exp(-gamma_ft T))/(gamma_ft T)``, as ``exprel(-gamma_ft T)``.

    The ``exprel`` form is finite at ``gamma_ft = 0`` (gain 1); it is checked
    against the integrated ``H(0)``.
    """
    T, g = SYMBOLS["T"], SYMBOLS["gamma_ft"]
    integrated = sp.simplify(window_filter_response().subs(s, 0))
    gain = exprel(-g * T)
    if sp.simplify(gain.rewrite(sp.exp) - integrated) != 0:
        raise ArithmeticError(f"window filter DC gain {integrated} is not exprel(-gamma_ft T)")
    return gain


@disk_cached
def estimator_noise() -> sp.Expr:
    """Standard deviation of ``xhat`` from the force measurement noise ``eta`` [nm].

    ``Fhat`` carries ``(1/T) int_0^T exp(-gamma_ft tau) eta(t - tau) dtau``; for
    white ``eta`` of strength ``D_eta`` its variance is
    ``D_eta int_0^T (exp(-gamma_ft tau)/T)**2 dtau = D_eta exprel(-2 gamma_ft T)/T``,
    and ``xhat = u - Fhat/k_c`` divides it by ``k_c**2``.
    """
    S = SYMBOLS
    tau = sp.Symbol("tau", positive=True)
    T, g = S["T"], S["gamma_ft"]
    integrated = sp.simplify(sp.integrate((sp.exp(-g * tau) / T) ** 2, (tau, 0, T), conds="none"))
    closed = exprel(-2 * g * T) / T
    if sp.simplify(closed.rewrite(sp.exp) - integrated) != 0:
        raise ArithmeticError(f"kernel energy {integrated} is not exprel(-2 gamma_ft T)/T")
    return sp.sqrt(S["D_eta"] * closed) / S["k_c"]


@disk_cached
def estimator_static_bias() -> sp.Expr:
    """Static estimation error ``xhat - x`` from the filter's DC gain [nm].

    In steady sliding at ``v = v*`` the pushing force balances the friction;
    its lattice average (from the plant equation) is
    ``k_c (u - x) = F_f0 + F_f1 ln(v*/v_1)``, and the filter passes only the
    fraction ``H(0)`` of it: ``bias = (1 - H(0)) (F_f0 + F_f1 ln(v*/v_1)) / k_c``.
    Returned as its absolute value.
    """
    S = SYMBOLS
    h = sp.Symbol("h", real=True)
    theta = S["theta"]
    friction = S["F_f0"] + S["F_f1"] * sp.log(S["v_star"] / S["v_1"]) + S["F_f2"] * sp.sin(theta)
    balance = S["k_c"] * h - friction
    (h_theta,) = sp.solve(balance, h)
    # expand_log: simplify combines F_f1 log(v*/v_1) into log(v_1**-F_f1 v***F_f1), which overflows
    h_mean = sp.expand_log(sp.simplify(sp.integrate(h_theta, (theta, 0, 2 * sp.pi)) / (2 * sp.pi)))
    return sp.Abs((1 - filter_dc_gain()) * h_mean)


@disk_cached
def estimator_lattice_error() -> sp.Expr:
    """Amplitude of ``xhat - x`` from the lattice component of ``u - x`` [nm].

    In tracking, ``u - x`` carries the compensation ``F_f2 sin(2 pi x*/a)/k_c``
    at the lattice frequency ``omega_L = 2 pi v*/a``; the estimate misses the
    fraction ``|1 - H(i omega_L)|`` of it.
    """
    S = SYMBOLS
    # H depends on s only through z = (s + gamma_ft) T; evaluate at z = X + i Y. The real and
    # imaginary parts are taken of 1 - H itself, not of a numerator brought over exp(z): they
    # hold exp(-X) only, which underflows harmlessly where exp(+X) overflowed (gamma_ft T > 709).
    X, Y, z = sp.symbols("X Y z", real=True)
    H_z = sp.simplify(window_filter_response().subs(s, z / S["T"] - S["gamma_ft"]))
    parts = sp.expand_complex((1 - H_z).subs(z, X + sp.I * Y)).as_real_imag()
    re, im = (sp.trigsimp(p) for p in parts)
    miss = sp.sqrt(re**2 + im**2)
    omega_L = 2 * sp.pi * S["v_star"] / S["a"]
    miss = miss.subs({X: S["gamma_ft"] * S["T"], Y: omega_L * S["T"]})
    return miss * S["F_f2"] / S["k_c"]


@disk_cached
def zoh_lattice_force_error() -> sp.Expr:
    """Largest drift of the held lattice feed-forward from the plant's lattice force [nN].

    The sampled law holds ``F_f2 sin(2 pi xhat_k/a)`` over ``[t_k, t_k + Ts)`` while
    the tracking tip advances by ``v* (t - t_k)``; to first order in ``v* Ts`` the
    mismatch is ``|d/dx F_f2 sin(2 pi x/a)| v* (t - t_k)``, largest (``|cos| = 1``)
    at the end of the hold: ``2 pi F_f2 v* Ts / a``.
    """
    S = SYMBOLS
    x, tau = sp.symbols("x tau", real=True)
    lattice = S["F_f2"] * sp.sin(2 * sp.pi * x / S["a"])
    held_error = sp.series(lattice.subs(x, x + S["v_star"] * tau) - lattice, tau, 0, 2).removeO()
    slope = sp.diff(held_error, tau)  # F_f2 (2 pi/a) v* cos(2 pi x/a)
    bound = sp.Abs(slope).subs(sp.cos(2 * sp.pi * x / S["a"]), 1)
    return sp.simplify(bound * S["Ts"])


@disk_cached
def estimator_loop_slope() -> tuple[sp.Expr, sp.Expr]:
    """Well-posedness of ``xhat = u(xhat) - Fhat/k_c``.

    With the law of ``Real-time feedback control`` inserted, ``xhat = y``
    solves ``R(y) = k_c (y - u(y)) + Fhat = 0`` (``Fhat`` and ``q`` are filter
    and integrator states, fixed at an instant). ``R`` is monotone, so the
    solution unique for every ``Fhat``, iff ``min_y dR/dy > 0``.

    Returns
    -------
    constant : sympy.Expr
        The mean of ``dR/dy``, ``k_c + k_x``.
    swing : sympy.Expr
        ``max_y`` of its oscillating part, ``2 pi F_f2/a``. Well posed iff
        ``swing < constant``.
    """
    S = SYMBOLS
    y = sp.Symbol("y", real=True)
    q = sp.Symbol("q", real=True)
    u = x_star + (
        S["F_f0"] + S["F_f1"] * sp.log(S["v_star"] / S["v_1"]) + S["F_f2"] * sp.sin(2 * sp.pi * y / S["a"])
        - S["k_x"] * (y - x_star) - S["k_I"] * q
    ) / S["k_c"]
    slope = sp.expand(sp.diff(S["k_c"] * (y - u), y))
    slope = slope.subs(2 * sp.pi * y / S["a"], S["theta"])
    constant = slope.subs({sp.cos(S["theta"]): 0, sp.sin(S["theta"]): 0})
    swing = max_abs_over_phase(slope - constant)
    return sp.simplify(constant), sp.simplify(swing)
