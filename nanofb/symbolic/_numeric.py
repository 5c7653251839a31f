"""Cached lambdify with broadcasting over parameter arrays.

The symbolic expressions are the single source of truth; numeric code calls
them through :class:`NumericFunction`, which lambdifies once (cached per
expression) and evaluates on a mapping of parameter values that may hold
arrays of any broadcast-compatible shapes.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from functools import lru_cache
from typing import Any

import numpy as np
import scipy.special
import sympy as sp
from numpy.typing import ArrayLike

__all__ = ["NumericFunction", "numeric_function"]

#: Numeric implementations of the custom sympy functions nanofb uses.
_CUSTOM = {"exprel": scipy.special.exprel}


class NumericFunction:
    """A lambdified array of sympy expressions with a fixed output shape.

    Parameters
    ----------
    exprs : sympy.Matrix, sequence of expressions, or a single expression
        What to evaluate. A matrix gives output shape ``(rows, cols)``, a
        sequence ``(len,)``, a single expression ``()``.

    Notes
    -----
    Call it with a mapping from symbol name to value. Only the symbols the
    expressions use are read (extra keys are ignored); a missing one raises
    ``KeyError`` naming it. All values broadcast together to a batch shape
    ``B`` and the result has shape ``B + shape``, dtype float64.
    """

    def __init__(self, exprs: Any):
        if isinstance(exprs, sp.MatrixBase):
            self.shape: tuple[int, ...] = tuple(exprs.shape)
            flat = list(exprs)
        elif isinstance(exprs, Sequence) and not isinstance(exprs, str):
            flat = [sp.sympify(e) for e in exprs]
            self.shape = (len(flat),)
        else:
            flat = [sp.sympify(exprs)]
            self.shape = ()
        self.exprs: tuple[sp.Expr, ...] = tuple(sp.sympify(e) for e in flat)
        syms: set[sp.Symbol] = set()
        for e in self.exprs:
            syms |= e.free_symbols
        ordered = sorted(syms, key=lambda x: x.name)
        #: Names of the parameters the expressions depend on.
        self.arg_names: tuple[str, ...] = tuple(x.name for x in ordered)
        self._fn = sp.lambdify(ordered, list(self.exprs), modules=[_CUSTOM, "numpy"], cse=True)

    def __call__(self, values: Mapping[str, ArrayLike]) -> np.ndarray:
        """Evaluate on ``values`` (see class notes); returns ``B + shape`` float64."""
        missing = [n for n in self.arg_names if n not in values]
        if missing:
            raise KeyError(f"missing value(s) for {', '.join(missing)}")
        args = [np.asarray(values[n], dtype=np.float64) for n in self.arg_names]
        batch = np.broadcast_shapes(*(a.shape for a in args)) if args else ()
        out = self._fn(*args)
        parts = [np.broadcast_to(np.asarray(o, dtype=np.float64), batch) for o in out]
        stacked = np.stack(parts, axis=-1) if parts else np.zeros(batch + (0,))
        return stacked.reshape(batch + self.shape).copy()

    def __repr__(self) -> str:
        return f"NumericFunction(shape={self.shape}, args={self.arg_names})"


def _key(exprs: Any) -> Any:
    if isinstance(exprs, sp.MatrixBase):
        return ("matrix", sp.ImmutableMatrix(exprs))
    if isinstance(exprs, Iterable) and not isinstance(exprs, str | sp.Basic):
        return ("seq", tuple(sp.sympify(e) for e in exprs))
    return ("expr", sp.sympify(exprs))


@lru_cache(maxsize=256)
def _cached(key: Any) -> NumericFunction:
    kind, payload = key
    if kind == "seq":
        return NumericFunction(list(payload))
    return NumericFunction(payload)


def numeric_function(exprs: Any) -> NumericFunction:
    """Return the cached :class:`NumericFunction` of ``exprs``.

    Parameters
    ----------
    exprs : sympy.Matrix, sequence of expressions, or expression

    Returns
    -------
    NumericFunction
        Lambdified once per distinct expression for the whole process.

    Examples
    --------
    >>> from nanofb.symbolic import SYMBOLS, numeric_function
    >>> f = numeric_function(SYMBOLS["k_c"] + SYMBOLS["k_x"])
    >>> float(f({"k_c": 1.0, "k_x": 5.0}))
    6.0
    """
    return _cached(_key(exprs))
