"""The sympy symbols of every design parameter.

One symbol per key of :meth:`nanofb.Design.values`, with the assumptions the
parameter dataclasses enforce (``positive`` where the dataclass demands > 0,
``nonnegative`` where it demands >= 0, ``real`` otherwise), plus the two
lattice phases of the linearization:

* ``theta = 2 pi x*/a`` -- the phase the controller uses (nominal ``a``);
* ``theta_p = 2 pi x*/(a + Da) + Dphi`` -- the phase of the true plant.

The linearization about ``x = x* = v* t`` is time periodic through these phases,
so they stay symbols.
"""

from __future__ import annotations

import sympy as sp

from .. import _schema

__all__ = ["SYMBOLS", "PLANT_KEYS", "UNCERTAINTY_KEYS", "GAIN_KEYS", "sym", "s", "x_star", "t"]

_POSITIVE = ("k_c", "m", "F_f1", "v_1", "a", "v_star", "T", "Ts")
_NONNEGATIVE = ("F_f2", "D_xi", "D_eta", "k_x", "k_I", "gamma_ft")
_REAL = ("F_f0", "Dk_c", "DF_f0", "DF_f1", "DF_f2", "Dv_1", "Da", "Dphi", "theta", "theta_p")

#: Nominal plant parameters perturbed by the uncertainty ``D<name>`` (:mod:`nanofb._schema`).
PLANT_KEYS = _schema.PERTURBED_KEYS
#: Uncertainty keys (signed offsets; true = nominal + D).
UNCERTAINTY_KEYS = tuple(k.name for k in _schema.keys_of("uncertainty"))
#: Controller parameters the designer chooses (gains, filter, sample period).
GAIN_KEYS = _schema.GAIN_NAMES

SYMBOLS: dict[str, sp.Symbol] = {}
for _name in _POSITIVE:
    SYMBOLS[_name] = sp.Symbol(_name, positive=True)
for _name in _NONNEGATIVE:
    SYMBOLS[_name] = sp.Symbol(_name, nonnegative=True)
for _name in _REAL:
    SYMBOLS[_name] = sp.Symbol(_name, real=True)
del _name

#: Laplace variable, desired position ``x* = v* t`` and time (internal helpers).
s = sp.Symbol("s")
x_star = sp.Symbol("x_star", real=True)
t = sp.Symbol("t", real=True)


def sym(*names: str) -> tuple[sp.Symbol, ...]:
    """Return the symbols for ``names`` (a tuple, in order).

    Parameters
    ----------
    *names : str
        Keys of :data:`SYMBOLS`.

    Returns
    -------
    tuple of sympy.Symbol
    """
    return tuple(SYMBOLS[n] for n in names)
