"""Routh array of a polynomial of any degree, numeric or symbolic.

Zero pivots are handled by the two classic rules:

* a whole row of zeros (roots placed symmetrically about the origin) is
  replaced by the derivative of the auxiliary polynomial formed from the row
  above; the sign changes from that row down count the right-half-plane roots
  of the auxiliary polynomial, the rest of its roots lie on the imaginary axis;
* a zero first element in a non-zero row is replaced by ``eps -> 0+`` and the
  signs are those of the limit.

The ``eps`` rule can miscount when the polynomial has roots placed
symmetrically about the origin but no zero row appears; in exact arithmetic
such a factor is detected as ``gcd(p(s), p(-s))`` and counted separately.
Float input runs in float arithmetic; a pivot below ``rtol`` (relative to its
rows) restarts the array in exact rational arithmetic on the (exactly
converted) coefficients, so the special rules never act on rounding noise.

References
----------
.. [1] E. J. Routh, *A Treatise on the Stability of a Given State of Motion*, 1877.
.. [2] K. Ogata, *Modern Control Engineering*, 5th ed., sec. 5-6 (special cases).
"""

from __future__ import annotations

import numbers
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy as sp

from ._routh_arith import EPS, FieldArith, FloatArith, NeedExact, SympyArith, exact_zero

__all__ = ["RouthArray", "RouthEvent", "routh_array", "hurwitz_conditions"]



@dataclass(frozen=True)
class RouthEvent:
    """A special case met while building the array.

    ``kind`` is ``"zero_root"`` (trailing zero coefficients, roots at 0),
    ``"zero_row"`` (row replaced by the auxiliary polynomial's derivative),
    ``"epsilon"`` (zero pivot replaced by eps -> 0+), ``"symmetric_factor"``
    (roots placed symmetrically about the origin counted separately) or
    ``"exact_restart"`` (float input re-run exactly). ``row`` indexes
    :attr:`RouthArray.rows`; ``detail`` holds e.g. the auxiliary polynomial.
    """

    kind: str
    row: int
    detail: str = ""


@dataclass(frozen=True)
class RouthArray:
    """Result of :func:`routh_array`.

    Attributes
    ----------
    coefficients : tuple
        The polynomial, highest power first, as given.
    rows : tuple of tuple
        The array, row ``k`` for power ``s**(n-k)`` (after stripping zero roots).
    first_column : tuple
        ``rows[k][0]``; may contain ``epsilon`` where that rule was used.
    events : tuple of RouthEvent
        Special cases met (empty in the regular case).
    n_rhp, n_imag, n_lhp : int or None
        Roots with positive, zero and negative real part; ``None`` when the
        signs depend on free symbols.
    exact : bool
        Whether the array was computed in exact (sympy) arithmetic.
    """

    coefficients: tuple
    rows: tuple
    first_column: tuple
    events: tuple
    n_rhp: int | None
    n_imag: int | None
    n_lhp: int | None
    exact: bool

    @property
    def degree(self) -> int:
        """Degree of the polynomial."""
        return len(self.coefficients) - 1

    @property
    def is_hurwitz(self) -> bool | None:
        """All roots in the open left half plane (``None`` if undecidable)."""
        if self.n_rhp is None or self.n_imag is None:
            return None
        return self.n_rhp == 0 and self.n_imag == 0

    @property
    def epsilon(self) -> sp.Symbol:
        """The symbol used by the epsilon rule."""
        return EPS


def _is_number(c: Any) -> bool:
    if isinstance(c, sp.Basic):
        return bool(c.is_number)
    return isinstance(c, numbers.Number) and not isinstance(c, bool)


def _sign_changes(column: Sequence[Any], arith: Any) -> int | None:
    signs = [arith.sign(c) for c in column]
    if any(sg is None or sg == 0 for sg in signs):
        return None
    return sum(1 for a, b in zip(signs[:-1], signs[1:], strict=True) if a != b)


def _build(c: list[Any], arith: Any):
    n = len(c) - 1
    width = n // 2 + 1
    zero = arith.zero
    rows: list[list[Any]] = [
        (c[0::2] + [zero] * width)[:width],
        (c[1::2] + [zero] * width)[:width],
    ]
    events: list[RouthEvent] = []
    first_zero_row: tuple[int, int] | None = None  # (row index of aux, degree)
    k = 1
    while True:
        row = rows[k]
        power = n - k
        scale = 1.0 if arith.exact else max(abs(v) for v in rows[k - 1] + row)
        if all(arith.is_zero(v, scale) for v in row):
            above = rows[k - 1]
            p_above = power + 1
            new = [above[j] * (p_above - 2 * j) if p_above - 2 * j > 0 else zero for j in range(width)]
            aux = " + ".join(f"({arith.out(above[j])})*s**{p_above - 2 * j}"
                             for j in range(width) if p_above - 2 * j >= 0)
            events.append(RouthEvent("zero_row", k, f"auxiliary polynomial {aux}"))
            if first_zero_row is None:
                first_zero_row = (k - 1, p_above)
            rows[k] = row = new
        if arith.is_zero(row[0], scale):
            rows[k] = row = [arith.eps()] + list(row[1:])
            events.append(RouthEvent("epsilon", k, "zero pivot replaced by epsilon -> 0+"))
        if k == n:
            break
        prev = rows[k - 1]
        nxt = []
        for j in range(width):
            a = prev[j + 1] if j + 1 < width else zero
            b = row[j + 1] if j + 1 < width else zero
            nxt.append(arith.tidy((row[0] * a - prev[0] * b) / row[0]))
        rows.append(nxt)
        k += 1
    rows = [r[: max(1, (n - i) // 2 + 1)] for i, r in enumerate(rows)]
    return rows, events, first_zero_row


def routh_array(coefficients: Sequence[Any], *, rtol: float = 1e-10) -> RouthArray:
    """Routh array of ``c[0] s**n + c[1] s**(n-1) + ... + c[n]``.

    Parameters
    ----------
    coefficients : sequence of numbers or sympy expressions
        Highest power first; ``c[0]`` must be non-zero.
    rtol : float, optional
        Float input only: a pivot with ``|pivot| <= rtol * max|row|`` is
        treated as a possible zero and the array is recomputed exactly.

    Returns
    -------
    RouthArray
        The rows, the first column, the special cases met and the root counts.

    Examples
    --------
    >>> routh_array([1, 2, 3, 4]).n_rhp   # s^3 + 2 s^2 + 3 s + 4 (2*3 > 4)
    0
    >>> r = routh_array([1, 1, 1, 1])     # (s + 1)(s^2 + 1): a zero row
    >>> (r.n_rhp, r.n_imag, r.n_lhp)
    (0, 2, 1)
    """
    coeffs = list(coefficients)
    if len(coeffs) < 1:
        raise ValueError("routh_array needs at least one coefficient")
    numeric = all(_is_number(c) for c in coeffs)
    exact = not numeric or all(isinstance(c, numbers.Integral | sp.Rational) for c in coeffs)
    if numeric and not exact:
        vals = [float(c) for c in coeffs]
        if not all(np.isfinite(vals)):
            raise ValueError(f"non-finite coefficient in {coeffs}")
    if exact_zero(coeffs[0]) if exact else float(coeffs[0]) == 0.0:
        raise ValueError("leading coefficient is zero")
    return _routh(tuple(coeffs), numeric=numeric, exact=exact, rtol=rtol)


def _arith(numeric: bool, exact: bool, rtol: float) -> Any:
    if not exact:
        return FloatArith(rtol)
    return FieldArith() if numeric else SympyArith()


def _routh(coeffs: tuple, *, numeric: bool, exact: bool, rtol: float) -> RouthArray:
    events: list[RouthEvent] = []
    arith = _arith(numeric, exact, rtol)
    work = [arith.convert(c) for c in coeffs]
    n_zero = 0
    while len(work) > 1 and arith.is_zero(work[-1], 0.0):
        work.pop()
        n_zero += 1
    if n_zero:
        events.append(RouthEvent("zero_root", len(work) - 1, f"{n_zero} root(s) at s = 0"))
    n = len(work) - 1
    if n == 0:
        col = (arith.out(work[0]),)
        return RouthArray(tuple(coeffs), (col,), col, tuple(events), 0, n_zero, 0, exact)
    try:
        rows, ev, first_zero = _build(list(work), arith)
    except NeedExact:
        events.append(RouthEvent("exact_restart", 0, "near-zero float pivot"))
        res = _routh(coeffs, numeric=numeric, exact=True, rtol=rtol)
        return RouthArray(
            res.coefficients, res.rows, res.first_column, tuple(events) + res.events,
            res.n_rhp, res.n_imag, res.n_lhp, True,
        )
    events.extend(ev)
    n_rhp = _sign_changes([r[0] for r in rows], arith)
    n_imag: int | None = n_zero
    if first_zero is not None and n_rhp is not None:
        aux_row, aux_deg = first_zero
        below = _sign_changes([r[0] for r in rows[aux_row:]], arith)
        n_imag = None if below is None else n_zero + aux_deg - 2 * below
    elif any(e.kind == "epsilon" for e in ev) and numeric and n_rhp is not None:
        split = _split_symmetric([arith.out(w) for w in work])
        if split is not None:
            g, h = split
            events.append(RouthEvent("symmetric_factor", 0, f"gcd(p(s), p(-s)) = {g.as_expr()}"))
            rg, rh = routh_array(g.all_coeffs()), routh_array(h.all_coeffs())
            n_rhp = rg.n_rhp + rh.n_rhp
            n_imag = n_zero + rg.n_imag + rh.n_imag
    out_rows = tuple(tuple(arith.out(v) for v in r) for r in rows)
    column = tuple(r[0] for r in out_rows)
    if n_rhp is None or n_imag is None:
        return RouthArray(tuple(coeffs), out_rows, column, tuple(events), None, None, None, exact)
    n_lhp = n + n_zero - n_rhp - n_imag
    return RouthArray(tuple(coeffs), out_rows, column, tuple(events), n_rhp, n_imag, n_lhp, exact)


def _split_symmetric(work: list[Any]) -> tuple[sp.Poly, sp.Poly] | None:
    """Return ``(g, p/g)`` with ``g = gcd(p(s), p(-s))`` if ``deg g > 0``."""
    z = sp.Symbol("z")
    p = sp.Poly(work, z)
    g = sp.gcd(p, sp.Poly(p.as_expr().subs(z, -z), z))
    if g.degree() <= 0:
        return None
    h, r = sp.div(p, g)
    return g, h


def hurwitz_conditions(coefficients: Sequence[Any]) -> tuple[sp.Expr, ...]:
    """Conditions, all ``> 0``, equivalent to the polynomial being Hurwitz.

    They are the Routh first column divided by its first entry,
    ``rows[k][0] / rows[0][0]`` for ``k = 1..n``, each simplified. Where a pivot
    is identically zero the polynomial cannot be Hurwitz and the tuple ends in
    ``0`` at that row.

    Parameters
    ----------
    coefficients : sequence of sympy expressions or numbers
        Highest power first.

    Returns
    -------
    tuple of sympy.Expr
        For the monic cubic ``s^3 + a2 s^2 + a1 s + a0``:
        ``(a2, (a1*a2 - a0)/a2, a0)``.
    """
    c = [sp.sympify(x) for x in coefficients]
    n = len(c) - 1
    width = n // 2 + 1
    rows = [(c[0::2] + [sp.S.Zero] * width)[:width], (c[1::2] + [sp.S.Zero] * width)[:width]]
    out: list[sp.Expr] = []
    for k in range(1, n + 1):
        pivot = _tidy_ratio(rows[k][0] / rows[0][0])
        out.append(pivot)
        if pivot == 0 or k == n:
            break
        prev, row = rows[k - 1], rows[k]
        nxt = []
        for j in range(width):
            a = prev[j + 1] if j + 1 < width else sp.S.Zero
            b = row[j + 1] if j + 1 < width else sp.S.Zero
            nxt.append(sp.cancel(sp.together((row[0] * a - prev[0] * b) / row[0])))
        rows.append(nxt)
    return tuple(out)


def _tidy_ratio(expr: sp.Expr) -> sp.Expr:
    """``num/den`` with the numerator's common factors pulled out (cheap, no trigsimp)."""
    num, den = sp.fraction(sp.cancel(sp.together(expr)))
    return sp.factor_terms(num) / sp.factor(den)
