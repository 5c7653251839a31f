"""Parameters of a design: frozen, self-validating dataclasses.

Internal units are nm, nN, s and kg. They are consistent because
1 nN = 1 kg nm / s**2 exactly; a stiffness in nN/nm has the same number as in
N/m. Every field is stored as a float in the internal unit listed in
:data:`UNITS`; :func:`to_si` converts for output.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace
from decimal import Decimal, localcontext
from typing import Any

__all__ = [
    "UNITS",
    "SI_UNITS",
    "DesignError",
    "Plant",
    "Motion",
    "ControllerParams",
    "Uncertainty",
    "Initial",
    "Design",
    "to_si",
    "to_display",
    "square_of_decimal",
    "as_internal",
    "is_quantity",
]

#: Internal unit of every parameter (a pint expression).
UNITS: dict[str, str] = {
    # plant
    "k_c": "nN/nm",
    "m": "kg",
    "F_f0": "nN",
    "F_f1": "nN",
    "F_f2": "nN",
    "v_1": "nm/s",
    "a": "nm",
    "D_xi": "nN**2*s",
    "D_eta": "nN**2*s",
    # motion
    "v_star": "nm/s",
    # controller
    "k_x": "nN/nm",
    "k_I": "nN/(nm*s)",
    "T": "s",
    "Ts": "s",
    "gamma_ft": "1/s",
    # uncertainty
    "Dk_c": "nN/nm",
    "DF_f0": "nN",
    "DF_f1": "nN",
    "DF_f2": "nN",
    "Dv_1": "nm/s",
    "Da": "nm",
    "Dphi": "rad",
    # initial conditions
    "x0": "nm",
    "v0": "nm/s",
    "dxhat0": "nm",
}

#: SI unit for each internal unit, with the factor internal -> SI.
_SI: dict[str, tuple[str, float]] = {
    "nN/nm": ("N/m", 1.0),
    "kg": ("kg", 1.0),
    "nN": ("N", 1e-9),
    "nm/s": ("m/s", 1e-9),
    "nm": ("m", 1e-9),
    "nN**2*s": ("N**2*s", 1e-18),
    "nN/(nm*s)": ("N/(m*s)", 1.0),
    "s": ("s", 1.0),
    "1/s": ("1/s", 1.0),
    "rad": ("rad", 1.0),
    "1": ("1", 1.0),
    "nm**2": ("m**2", 1e-18),
    "nm**2/s**2": ("m**2/s**2", 1e-18),
    "nN/(nm*kg)": ("1/s**2", 1.0),
}
SI_UNITS = {unit: si for unit, (si, _) in _SI.items()}


def to_si(value: float, unit: str) -> tuple[float, str]:
    """Convert a value in an internal unit to SI.

    Parameters
    ----------
    value : float
        Value in the internal unit ``unit``.
    unit : str
        One of the internal unit strings of :data:`UNITS` (or a derived one
        such as ``"nm**2"``).

    Returns
    -------
    tuple of (float, str)
        The value in SI and the SI unit string.
    """
    si, factor = _SI[unit]
    return value * factor, si


#: SI unit -> (the unit human-facing tables show, factor SI -> shown): the design file's units
#: (nm, nN, N/m, ...), each spelled one way (pint syntax, ``N/(m*s)``). JSON stays SI.
_DISPLAY: dict[str, tuple[str, float]] = {
    "m": ("nm", 1e9),
    "m/s": ("nm/s", 1e9),
    "N": ("nN", 1e9),
    "N**2*s": ("nN**2*s", 1e18),
    "m**2": ("nm**2", 1e18),
    "m**2/s**2": ("nm**2/s**2", 1e18),
}


def to_display(value: float, unit: str) -> tuple[float, str]:
    """Convert an SI value to the unit tables show (nm, nN, N/m, ``N/(m*s)``, ...).

    Parameters
    ----------
    value : float
        Value in the SI unit ``unit`` (as :func:`to_si` returns).
    unit : str
        An SI unit string of :data:`SI_UNITS`, or any other label (then unchanged).

    Returns
    -------
    tuple of (float, str)
        The value and the unit to print beside it.
    """
    shown, factor = _DISPLAY.get(unit, (unit, 1.0))
    return value * factor, shown


class DesignError(ValueError):
    """Unusable design input; ``str(err)`` is one line naming file, key and problem."""

    def __init__(self, key: str, problem: str, file: str | None = None):
        self.key = key
        self.problem = problem
        self.file = file
        super().__init__(self._text())

    def _text(self) -> str:
        where = f"{self.file}: " if self.file else ""
        return _one_line(f"{where}{self.key}: {self.problem}")

    def with_file(self, file: str) -> DesignError:
        """Return the same error attributed to ``file``."""
        return DesignError(self.key, self.problem, file)


def _one_line(text: str) -> str:
    """``text`` with line breaks and other control characters escaped, so that it prints as one line."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def integer_ratio(value: float, unit: float) -> int | None:
    """``value / unit`` when it is a positive integer to ``1e-9`` relative, else ``None``.

    The one test of "a positive multiple of" used for ``T/Ts``, ``Ts/dt``, ``t_end/Ts``, ...
    """
    n = value / unit
    k = int(round(n))
    return k if k >= 1 and abs(n - k) <= 1e-9 * max(n, 1.0) else None


def square_of_decimal(value: float) -> float:
    """``value**2`` computed on the shortest decimal that prints ``value``, rounded once.

    ``sqrt_D_xi = "0.1 nN*s**0.5"`` then gives ``D_xi = 0.01`` exactly as written, not the
    float product ``0.1 * 0.1 = 0.010000000000000002``.
    """
    with localcontext() as ctx:
        ctx.prec = 50
        return float(Decimal(repr(float(value))) ** 2)


def is_quantity(value: Any) -> bool:
    """Whether ``value`` is a pint Quantity (duck-typed: this layer does not import pint)."""
    return all(hasattr(value, a) for a in ("magnitude", "units", "dimensionality", "to"))


def as_internal(value: Any, unit: str, key: str) -> Any:
    """A pint Quantity converted to the internal ``unit`` (a float); anything else unchanged.

    Parameters
    ----------
    value : Any
        E.g. ``Q_(50, "N/m")`` from any pint registry, or a plain number (already in ``unit``).
    unit : str
        Internal unit (a value of :data:`UNITS`, or ``"s"``, ``"nm"``, ...).
    key : str
        Name for the error message (``controller.k_x``, ``t_end``).

    Raises
    ------
    DesignError
        If the quantity has another dimension than ``unit`` or is not a real scalar.
    """
    if not is_quantity(value):
        return value
    try:
        converted = value.to(unit)
    except Exception:  # pint.DimensionalityError (pint is not imported in this layer)
        want = value._REGISTRY.Quantity(1, unit).dimensionality
        raise DesignError(key, f"wrong dimension: {value:~} is {value.dimensionality}, "
                               f"expected {want} (e.g. {unit})") from None
    magnitude = converted.magnitude
    if isinstance(magnitude, bool) or not isinstance(magnitude, int | float) and not (
            hasattr(magnitude, "shape") and magnitude.shape == () and magnitude.dtype.kind in "iuf"):
        raise DesignError(key, f"expected a real number with units, got {value!r}")
    return float(magnitude)


def _check(obj: Any, section: str, rules: dict[str, str]) -> None:
    """Validate float fields of a dataclass: pint Quantities converted, finite and by rule."""
    for f in fields(obj):
        if f.name not in rules:
            continue
        key = f"{section}.{f.name}"
        value = as_internal(getattr(obj, f.name), UNITS[f.name], key)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise DesignError(key, f"expected a number, got {type(value).__name__}")
        if not math.isfinite(value):
            raise DesignError(key, f"must be finite, got {value}")
        rule = rules[f.name]
        if rule == "positive" and not value > 0:
            raise DesignError(key, f"must be > 0, got {value:g} {UNITS[f.name]}")
        if rule == "nonnegative" and not value >= 0:
            raise DesignError(key, f"must be >= 0, got {value:g} {UNITS[f.name]}")
        object.__setattr__(obj, f.name, float(value))


@dataclass(frozen=True)
class Plant:
    """AFM tip on a lattice: the paper's ``Dynamical equations of the sample``.

    Parameters
    ----------
    k_c : float
        Cantilever stiffness [nN/nm].
    m : float
        Effective tip mass [kg].
    F_f0, F_f1 : float
        Mean friction ``F_f0 + F_f1 ln(v/v_1)`` [nN].
    F_f2 : float
        Amplitude of the lattice force ``F_f2 sin(2 pi x/a)`` [nN].
    v_1 : float
        Reference velocity of the friction law [nm/s].
    a : float
        Lattice constant [nm].
    D_xi : float
        Thermal noise strength [nN**2 s], ``E xi(t) xi(t') = D_xi delta(t-t')``.
    D_eta : float
        Force measurement noise strength [nN**2 s] (the paper gives no value).
    """

    k_c: float
    m: float
    F_f0: float
    F_f1: float
    F_f2: float
    v_1: float
    a: float
    D_xi: float
    D_eta: float

    def __post_init__(self) -> None:
        _check(
            self,
            "plant",
            {
                "k_c": "positive",
                "m": "positive",
                "F_f0": "any",
                "F_f1": "positive",
                "F_f2": "nonnegative",
                "v_1": "positive",
                "a": "positive",
                "D_xi": "nonnegative",
                "D_eta": "nonnegative",
            },
        )


@dataclass(frozen=True)
class Motion:
    """Desired motion ``x* = v_star t`` with ``v_star`` [nm/s] > 0."""

    v_star: float

    def __post_init__(self) -> None:
        _check(self, "motion", {"v_star": "positive"})


@dataclass(frozen=True)
class ControllerParams:
    """Gains and filter of the paper's ``Real-time feedback control``.

    Parameters
    ----------
    k_x : float
        Proportional gain [nN/nm], >= 0.
    k_I : float
        Integral gain [nN/(nm s)], >= 0.
    T : float
        Filter window [s], > 0.
    gamma_ft : float
        Filter damping rate [1/s], >= 0.
    Ts : float or None
        Controller sample period [s] (zero-order hold), ``T / n`` for an integer
        ``n``; ``None`` (default) means ``T / 100``. The paper's analysis is in
        continuous time and gives no value; see :attr:`sample_period`.
    """

    k_x: float
    k_I: float
    T: float
    gamma_ft: float
    Ts: float | None = None

    def __post_init__(self) -> None:
        rules = {"k_x": "nonnegative", "k_I": "nonnegative", "T": "positive", "gamma_ft": "nonnegative"}
        if self.Ts is not None:
            rules["Ts"] = "positive"
        _check(self, "controller", rules)
        if self.Ts is not None and integer_ratio(self.T, self.Ts) is None:
            raise DesignError(
                "controller.Ts", f"T = {self.T:g} s must be an integer multiple of Ts = {self.Ts:g} s"
            )

    @property
    def sample_period(self) -> float:
        """The sample period [s]: ``Ts``, or ``T / 100`` when it is not set."""
        return self.Ts if self.Ts is not None else self.T / 100.0


@dataclass(frozen=True)
class Uncertainty:
    """Signed offsets of the true plant from the nominal one (``true = nominal + D``).

    The robust analysis treats each as the half-width of a symmetric box
    ``[-|D|, |D|]``; the simulator applies the signed value to the plant.
    ``Dphi`` [rad] is a phase offset of the lattice force.
    """

    Dk_c: float = 0.0
    DF_f0: float = 0.0
    DF_f1: float = 0.0
    DF_f2: float = 0.0
    Dv_1: float = 0.0
    Da: float = 0.0
    Dphi: float = 0.0

    def __post_init__(self) -> None:
        _check(self, "uncertainty", {f.name: "any" for f in fields(self)})


@dataclass(frozen=True)
class Initial:
    """Initial state (the paper gives none): ``x(0) = x0``, ``v(0) = v0``.

    ``v0 = None`` means ``v0 = v_star``. ``dxhat0`` is the initial estimation
    error ``xhat(0) - x(0)`` used by the ``analysis`` estimator.
    """

    x0: float = 0.0
    v0: float | None = None
    dxhat0: float = 0.0

    def __post_init__(self) -> None:
        rules = {"x0": "any", "dxhat0": "any"}
        if self.v0 is not None:
            rules["v0"] = "positive"
        _check(self, "initial", rules)


@dataclass(frozen=True)
class Design:
    """A complete design: plant, desired motion, controller, optional uncertainty."""

    plant: Plant
    motion: Motion
    controller: ControllerParams
    uncertainty: Uncertainty | None = None
    initial: Initial = field(default_factory=Initial)
    name: str = "design"

    def __post_init__(self) -> None:
        for attr, cls in (
            ("plant", Plant),
            ("motion", Motion),
            ("controller", ControllerParams),
            ("initial", Initial),
        ):
            if not isinstance(getattr(self, attr), cls):
                raise DesignError(attr, f"expected {cls.__name__}")
        if self.uncertainty is not None and not isinstance(self.uncertainty, Uncertainty):
            raise DesignError("uncertainty", "expected Uncertainty or None")
        if self.uncertainty is not None:
            for name in ("k_c", "F_f1", "F_f2", "v_1", "a"):
                true = getattr(self.plant, name) + getattr(self.uncertainty, f"D{name}")
                if not (true > 0 or (name == "F_f2" and true == 0)):
                    raise DesignError(
                        f"uncertainty.D{name}", f"makes the true {name} non-positive ({true:g})"
                    )

    # ------------------------------------------------------------------ views
    @property
    def v0(self) -> float:
        """Initial velocity [nm/s] (``v_star`` unless set)."""
        return self.motion.v_star if self.initial.v0 is None else self.initial.v0

    def true_plant(self) -> Plant:
        """The plant the simulator integrates: nominal + signed uncertainty."""
        u = self.uncertainty
        if u is None:
            return self.plant
        p = self.plant
        return replace(
            p,
            k_c=p.k_c + u.Dk_c,
            F_f0=p.F_f0 + u.DF_f0,
            F_f1=p.F_f1 + u.DF_f1,
            F_f2=p.F_f2 + u.DF_f2,
            v_1=p.v_1 + u.Dv_1,
            a=p.a + u.Da,
        )

    def values(self) -> dict[str, float]:
        """All parameters by name (internal units), uncertainties zero if absent."""
        out: dict[str, float] = {}
        out.update(asdict(self.plant))
        out.update(asdict(self.motion))
        out.update(asdict(self.controller))
        out["Ts"] = self.controller.sample_period
        out.update(asdict(self.uncertainty or Uncertainty()))
        return out

    def with_gains(self, **gains: Any) -> Design:
        """Copy with controller fields replaced (``k_x``, ``k_I``, ``T``, ``gamma_ft``, ``Ts``).

        Each value is a number in the internal unit (:data:`UNITS`) or a pint Quantity of the
        right dimension, e.g. ``with_gains(k_x=Q_(50, "N/m"), T=Q_(50, "ms"))``.

        A new ``T`` without a new ``Ts`` keeps the number of samples per window ``T/Ts``
        when ``Ts`` is set explicitly (``Ts = None`` follows ``T`` anyway).
        """
        c = self.controller
        gains = {k: as_internal(v, UNITS.get(k, "1"), f"controller.{k}") for k, v in gains.items()}
        if "T" in gains and "Ts" not in gains and c.Ts is not None:
            gains = {**gains, "Ts": c.Ts * float(gains["T"]) / c.T}
        return replace(self, controller=replace(c, **gains))

    def nominal(self) -> Design:
        """Copy without the uncertainty section."""
        return replace(self, uncertainty=None)
