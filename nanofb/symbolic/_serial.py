"""Derivation results as data: a JSON node table, rebuilt from an allow-list (no pickle, no eval).

:func:`encode` turns a derivation result -- sympy expressions, matrices and
polynomials, the frozen dataclasses of ``nanofb.symbolic`` holding them, tuples,
lists, dicts and plain scalars -- into a JSON-ready table of nodes; :func:`decode`
rebuilds it. Each node is a list whose first item names its kind; a node refers
to others only by the index of an *earlier* node, so decoding is one pass over
the table without recursion (a hostile entry cannot exhaust the stack), and a
subexpression shared by several trees is stored once:

``["sym", name, {assumption: bool}]``
    ``sympy.Symbol`` with the assumptions it was created with.
``["int", "digits"]``, ``["rat", "p", "q"]``, ``["flt", [sign, "man", exp, bc], prec]``
    sympy numbers (exact: the mpf tuple of a Float).
``["const", name]``
    A sympy singleton: ``Zero``, ``One``, ``NegativeOne``, ``Half``, ``Pi``, ``E``, ...
``["op", class, [i, ...]]``
    ``class(*args, evaluate=False)`` for a class of :data:`OPERATIONS` or a
    ``sympy.Function`` subclass defined in ``nanofb.symbolic`` (``exprel``).
``["poly", i, [gen, ...]]``, ``["mat", class, rows, cols, [i, ...]]``
    ``Poly(expr, *gens)`` and dense matrices.
``["str", s]``, ``["pyint", "digits"]``, ``["float", repr]``, ``["bool", b]``, ``["none"]``
    A string node may be referred to only as a dict key or as a dataclass field
    declared ``str``: never as an argument of an operation, a matrix entry, a
    list/tuple item or a dict value, where a later ``sympify`` would parse it.
``["tuple", [i, ...]]``, ``["list", [i, ...]]``, ``["dict", [[k, v], ...]]``
``["dc", "module.Class", {field: i}]``
    A dataclass of a module of ``nanofb.symbolic`` that is already imported.

Anything else, an index that does not point backwards, a string where an
expression may stand, or a value of the wrong type raises :class:`ValueError`
(the cache then derives the entry again). No text is ever parsed: symbols are
built by name, numbers from digit strings, classes looked up in the allow-list.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from typing import Any

import mpmath
import sympy as sp
from sympy.core.assumptions import _assume_defined

__all__ = ["encode", "decode", "OPERATIONS", "CONSTANTS"]

#: sympy classes a compound node may name (rebuilt with ``evaluate=False``).
OPERATIONS: dict[str, type] = {cls.__name__: cls for cls in (
    sp.Add, sp.Mul, sp.Pow, sp.exp, sp.log, sp.sin, sp.cos, sp.tan, sp.asin, sp.acos, sp.atan, sp.atan2,
    sp.sinh, sp.cosh, sp.tanh, sp.asinh, sp.acosh, sp.atanh, sp.Abs, sp.sign, sp.Max, sp.Min, sp.re, sp.im,
    sp.conjugate, sp.floor, sp.ceiling, sp.Heaviside, sp.Piecewise, sp.StrictLessThan, sp.LessThan,
    sp.StrictGreaterThan, sp.GreaterThan, sp.Eq, sp.Ne, sp.And, sp.Or, sp.Not,
)}
OPERATIONS["ExprCondPair"] = sp.functions.elementary.piecewise.ExprCondPair
_NO_EVALUATE = {"ExprCondPair"}

#: sympy singletons by name.
CONSTANTS: dict[str, Any] = {name: getattr(sp.S, name) for name in (
    "Zero", "One", "NegativeOne", "Half", "Pi", "Exp1", "ImaginaryUnit", "Infinity", "NegativeInfinity",
    "ComplexInfinity", "NaN", "EulerGamma", "GoldenRatio", "true", "false",
)}
_CONST_OF = {id(v): k for k, v in CONSTANTS.items()}
_MATRICES = {cls.__name__: cls for cls in (sp.MutableDenseMatrix, sp.ImmutableDenseMatrix)}
_PACKAGE = "nanofb.symbolic."


def _local_class(path: str, base: type | None) -> type:
    """``module.Class`` of an imported ``nanofb.symbolic`` module (a dataclass, or a subclass of ``base``)."""
    if not isinstance(path, str) or "." not in path:
        raise ValueError(f"bad class name {path!r}")
    module, _, name = path.rpartition(".")
    mod = sys.modules.get(module) if module.startswith(_PACKAGE) else None
    cls = getattr(mod, name, None) if mod is not None and name.isidentifier() else None
    ok = isinstance(cls, type) and (dataclasses.is_dataclass(cls) if base is None else issubclass(cls, base))
    if not ok:
        raise ValueError(f"{path!r} is not an allowed class")
    return cls


# ------------------------------------------------------------------ encode
def encode(obj: Any) -> dict[str, Any]:
    """The node table of ``obj``: ``{"nodes": [...], "root": index}``.

    Raises
    ------
    TypeError
        ``obj`` holds something the table cannot represent.
    """
    nodes: list[list] = []
    memo: dict[Any, int] = {}

    def add(node: list, key: Any = None) -> int:
        nodes.append(node)
        if key is not None:
            memo[key] = len(nodes) - 1
        return len(nodes) - 1

    def enc(x: Any) -> int:
        if isinstance(x, sp.Poly):  # before Basic: a Poly (and an immutable matrix) is a Basic too
            return add(["poly", enc(x.as_expr()), [enc(g) for g in x.gens]])
        if isinstance(x, sp.MatrixBase):
            name = type(x).__name__
            if name not in _MATRICES:
                raise TypeError(f"cannot store a {name}")
            return add(["mat", name, x.rows, x.cols, [enc(e) for e in x]])
        if isinstance(x, sp.Basic):
            key = ("basic", type(x), x)
            if key in memo:
                return memo[key]
            return add(_basic(x, enc), key)
        if dataclasses.is_dataclass(x) and not isinstance(x, type):
            path = f"{type(x).__module__}.{type(x).__qualname__}"
            if not type(x).__module__.startswith(_PACKAGE):
                raise TypeError(f"cannot store a {path}")
            return add(["dc", path, {f.name: enc(getattr(x, f.name)) for f in dataclasses.fields(x)}])
        if x is None:
            return add(["none"])
        if isinstance(x, bool):
            return add(["bool", x])
        if isinstance(x, int):
            return add(["pyint", str(x)])
        if isinstance(x, float):
            return add(["float", repr(x)])
        if isinstance(x, str):
            return add(["str", x])
        if isinstance(x, tuple | list):
            return add([type(x).__name__, [enc(e) for e in x]])
        if isinstance(x, dict):
            return add(["dict", [[enc(k), enc(v)] for k, v in x.items()]])
        raise TypeError(f"cannot store a {type(x).__name__}")

    root = enc(obj)
    return {"nodes": nodes, "root": root}


def _basic(x: sp.Basic, enc: Any) -> list:
    if id(x) in _CONST_OF:
        return ["const", _CONST_OF[id(x)]]
    if isinstance(x, sp.Symbol):
        if type(x) is not sp.Symbol:
            raise TypeError(f"cannot store a {type(x).__name__}")
        orig = getattr(x, "_assumptions_orig", None)
        return ["sym", x.name, dict(orig if orig is not None else x.assumptions0)]
    if isinstance(x, sp.Integer):
        return ["int", str(int(x))]
    if isinstance(x, sp.Rational):
        return ["rat", str(x.p), str(x.q)]
    if isinstance(x, sp.Float):
        sign, man, exp, bc = x._mpf_
        return ["flt", [sign, str(man), exp, bc], x._prec]
    name = type(x).__name__
    if OPERATIONS.get(name) is type(x):
        return ["op", name, [enc(a) for a in x.args]]
    if isinstance(x, sp.Function) and type(x).__module__.startswith(_PACKAGE):
        return ["op", f"{type(x).__module__}.{name}", [enc(a) for a in x.args]]
    raise TypeError(f"cannot store a sympy {name}")


# ------------------------------------------------------------------ decode
def _want(cond: bool, what: str) -> None:
    if not cond:
        raise ValueError(what)


def _int_text(text: Any) -> int:
    _want(isinstance(text, str) and 0 < len(text) <= 4000 and text.lstrip("-").isdigit(), "bad integer")
    return int(text)


def decode(table: Any) -> Any:
    """Rebuild the object of an :func:`encode` table.

    Raises
    ------
    ValueError
        The table is not one :func:`encode` writes (see the module notes).
    """
    _want(isinstance(table, dict) and isinstance(table.get("nodes"), list), "not a node table")
    nodes = table["nodes"]
    out: list[Any] = []

    def text_ref(i: Any) -> Any:
        """A node that may be a string (a dict key, a ``str`` field)."""
        _want(isinstance(i, int) and not isinstance(i, bool) and 0 <= i < len(out), "bad node reference")
        return out[i]

    def ref(i: Any) -> Any:
        """A node that may not be a string (it could reach ``sympify``)."""
        value = text_ref(i)
        _want(not isinstance(value, str), "a string where a value belongs")
        return value

    def refs(items: Any) -> list:
        _want(isinstance(items, list), "bad node list")
        return [ref(i) for i in items]

    for node in nodes:
        _want(isinstance(node, list) and node and isinstance(node[0], str), "bad node")
        out.append(_node(node, ref, refs, text_ref))
    root = table.get("root")
    return ref(root)


def _node(node: list, ref: Any, refs: Any, text_ref: Any) -> Any:
    kind, args = node[0], node[1:]
    if kind == "sym":
        _want(len(args) == 2 and isinstance(args[0], str) and isinstance(args[1], dict), "bad symbol")
        assumptions = args[1]
        _want(all(k in _assume_defined and isinstance(v, bool) for k, v in assumptions.items()),
              "bad assumption")
        return sp.Symbol(args[0], **assumptions)
    if kind == "int":
        _want(len(args) == 1, "bad integer")
        return sp.Integer(_int_text(args[0]))
    if kind == "rat":
        _want(len(args) == 2, "bad rational")
        p, q = _int_text(args[0]), _int_text(args[1])
        _want(q > 0, "bad rational")
        return sp.Rational(p, q)
    if kind == "flt":
        _want(len(args) == 2 and isinstance(args[0], list) and len(args[0]) == 4, "bad float")
        (sign, man, exp, bc), prec = args[0], args[1]
        _want(sign in (0, 1) and all(isinstance(v, int) and not isinstance(v, bool) for v in (exp, bc, prec))
              and 0 < prec <= 10000, "bad float")
        return sp.Float._new((sign, mpmath.libmp.MPZ(_int_text(man)), exp, bc), prec)
    if kind == "const":
        _want(len(args) == 1 and args[0] in CONSTANTS, "bad constant")
        return CONSTANTS[args[0]]
    if kind == "op":
        _want(len(args) == 2 and isinstance(args[0], str), "bad operation")
        name = args[0]
        cls = OPERATIONS.get(name) or _local_class(name, sp.Function)
        items = refs(args[1])
        _want(all(isinstance(a, sp.Basic) for a in items), "bad operation arguments")
        return cls(*items) if name in _NO_EVALUATE else cls(*items, evaluate=False)
    if kind == "poly":
        _want(len(args) == 2, "bad polynomial")
        expr, gens = ref(args[0]), refs(args[1])
        _want(isinstance(expr, sp.Expr) and all(isinstance(g, sp.Symbol) for g in gens), "bad polynomial")
        return sp.Poly(expr, *gens)
    if kind == "mat":
        _want(len(args) == 4 and args[0] in _MATRICES, "bad matrix")
        rows, cols, entries = args[1], args[2], refs(args[3])
        _want(isinstance(rows, int) and isinstance(cols, int) and rows * cols == len(entries), "bad matrix")
        _want(all(isinstance(e, sp.Basic) for e in entries), "bad matrix entry")
        return _MATRICES[args[0]](rows, cols, entries)
    if kind == "dc":
        _want(len(args) == 2 and isinstance(args[1], dict), "bad dataclass")
        cls = _local_class(args[0], None)
        fields = {f.name: f for f in dataclasses.fields(cls)}
        _want(set(args[1]) == set(fields), "dataclass fields differ")
        values = {k: text_ref(i) if fields[k].type in ("str", str) else ref(i) for k, i in args[1].items()}
        _want(all(isinstance(values[k], str) for k in values if fields[k].type in ("str", str)), "bad field")
        obj = object.__new__(cls)  # the stored fields as they were: no __init__/__post_init__ to re-run
        for k, v in values.items():
            object.__setattr__(obj, k, v)
        return obj
    return _plain(kind, args, ref, refs, text_ref)


def _plain(kind: str, args: list, ref: Any, refs: Any, text_ref: Any) -> Any:
    if kind == "str":
        _want(len(args) == 1 and isinstance(args[0], str), "bad string")
        return args[0]
    if kind == "pyint":
        _want(len(args) == 1, "bad integer")
        return _int_text(args[0])
    if kind == "float":
        _want(len(args) == 1 and isinstance(args[0], str) and len(args[0]) <= 40, "bad float")
        value = float(args[0])
        _want(not math.isnan(value) or args[0] == "nan", "bad float")
        return value
    if kind == "bool":
        _want(len(args) == 1 and isinstance(args[0], bool), "bad bool")
        return args[0]
    if kind == "none":
        _want(not args, "bad None")
        return None
    if kind in ("tuple", "list"):
        _want(len(args) == 1, f"bad {kind}")
        items = refs(args[0])
        return tuple(items) if kind == "tuple" else items
    if kind == "dict":
        _want(len(args) == 1 and isinstance(args[0], list), "bad dict")
        out = {}
        for pair in args[0]:
            _want(isinstance(pair, list) and len(pair) == 2, "bad dict item")
            key = text_ref(pair[0])
            _want(isinstance(key, str | int | float | bool | tuple | sp.Basic) or key is None, "bad dict key")
            out[key] = ref(pair[1])
        return out
    raise ValueError(f"unknown node kind {kind!r}")
