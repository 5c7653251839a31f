"""Arithmetic back ends of the Routh array: float, exact Q(eps), symbolic."""

from __future__ import annotations

import numbers
from typing import Any

import numpy as np
import sympy as sp

__all__ = ["EPS", "FloatArith", "FieldArith", "SympyArith", "NeedExact", "exact_zero", "to_exact"]

#: The epsilon of the zero-pivot rule (limit eps -> 0+).
EPS = sp.Symbol("epsilon", positive=True)


def _sign(value: Any) -> int | None:
    """Sign of a sympy entry (limit eps -> 0+); None if it depends on free symbols."""
    expr = sp.sympify(value)
    if EPS in expr.free_symbols:
        num, den = sp.fraction(sp.together(expr))
        others = (num.free_symbols | den.free_symbols) - {EPS}
        if others:
            return None
        # lowest-order non-zero coefficient decides the sign as eps -> 0+
        signs = [_sign(sp.Poly(part, EPS).terms()[-1][1]) for part in (num, den)]
        if None in signs:
            return None
        return signs[0] * signs[1]
    if expr.is_positive:
        return 1
    if expr.is_negative:
        return -1
    if expr.is_zero:
        return 0
    return None


class NeedExact(Exception):
    """A float pivot is too small to trust; restart exactly."""


def exact_zero(x: Any) -> bool:
    """Whether a sympy expression is identically zero (cheap tests first)."""
    x = sp.sympify(x)
    if x.is_Rational:
        return x == 0
    x = sp.cancel(x)
    if x == 0:
        return True
    free = sorted(x.free_symbols, key=lambda y: y.name)
    if free:
        # a non-zero value at a random point proves x is not identically zero
        rng = np.random.default_rng(12345)
        point = {y: sp.Float(rng.uniform(0.5, 2.0)) for y in free}
        value = complex(x.evalf(subs=point))
        if abs(value) > 1e-9:
            return False
    return bool(sp.simplify(x) == 0)


class FloatArith:
    """Float arithmetic; a near-zero pivot asks for an exact restart."""

    exact = False
    zero = 0.0

    def __init__(self, rtol: float):
        self.rtol = rtol

    def convert(self, c: Any) -> float:
        return float(c)

    def is_zero(self, x: float, scale: float) -> bool:
        if abs(x) <= self.rtol * scale:
            if x != 0:
                raise NeedExact
            return True
        return False

    def eps(self) -> float:
        raise NeedExact

    def tidy(self, x: float) -> float:
        return x

    def sign(self, x: float) -> int | None:
        return int(np.sign(x))

    def out(self, x: float) -> float:
        return x


class FieldArith:
    """Exact rational arithmetic in the field Q(eps) (fast: no sympy assumptions)."""

    exact = True

    def __init__(self) -> None:
        self.K, self._eps = sp.field([EPS], sp.QQ)
        self.zero = self.K(0)

    def convert(self, c: Any) -> Any:
        return self.K(to_exact(c))

    def is_zero(self, x: Any, scale: float) -> bool:
        return x == 0

    def eps(self) -> Any:
        return self._eps

    def tidy(self, x: Any) -> Any:
        return x

    def sign(self, x: Any) -> int | None:
        if x == 0:
            return 0
        low = [min(part.terms(), key=lambda t: t[0])[1] for part in (x.numer, x.denom)]
        return (1 if low[0] > 0 else -1) * (1 if low[1] > 0 else -1)

    def out(self, x: Any) -> sp.Expr:
        return x.as_expr()


class SympyArith:
    """Symbolic arithmetic (coefficients with free symbols)."""

    exact = True
    zero = sp.S.Zero

    def convert(self, c: Any) -> sp.Expr:
        return to_exact(c)

    def is_zero(self, x: Any, scale: float) -> bool:
        return exact_zero(x)

    def eps(self) -> sp.Symbol:
        return EPS

    def tidy(self, x: Any) -> sp.Expr:
        return sp.cancel(sp.together(x))

    def sign(self, x: Any) -> int | None:
        return _sign(x)

    def out(self, x: Any) -> sp.Expr:
        return x


def to_exact(c: Any) -> Any:
    if isinstance(c, sp.Float):
        return sp.Rational(c)
    if isinstance(c, sp.Basic):
        return c
    if isinstance(c, numbers.Integral):
        return sp.Integer(int(c))
    return sp.Rational(float(c))  # exact binary value of the float
