"""Parameters of a design: frozen, self-validating dataclasses.

Internal units are nm, nN, s and kg. They are consistent because
1 nN = 1 kg nm / s**2 exactly; a stiffness in nN/nm has the same number as in
N/m. Every field is stored as a float in the internal unit listed in
:data:`UNITS`; :func:`to_si` converts for output.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

from . import _schema
from ._schema import square_of_decimal

__all__ = [
    "UNITS",
    "SI_UNITS",
    "DesignError",
    "Plant",
    "Motion",
    "ControllerParams",
    "DESIGN_ESTIMATORS",
    "Spec",
    "STICK_SLIP_CHOICES",
    "FRICTION_CHOICES",
    "Uncertainty",
    "Initial",
    "Design",
    "to_si",
    "to_display",
    "resolve_Ts",
    "square_of_decimal",
    "as_internal",
    "is_quantity",
]

#: Internal unit of every parameter (a pint expression): a view of :mod:`nanofb._schema`.
UNITS: dict[str, str] = _schema.UNITS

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
    "nN**2/s": ("N**2/s", 1e-18),
    "nN*nm": ("J", 1e-18),
    "K": ("K", 1.0),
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
    "N**2/s": ("nN**2/s", 1e18),
    "m**2": ("nm**2", 1e18),
    "m**2/s**2": ("nm**2/s**2", 1e18),
    "J": ("nN*nm", 1e18),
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
    if unit == "dB" and value.units != value._REGISTRY.Unit("dB"):
        # pint's dB is a power level (10 log10): a ratio or another level would convert silently wrong
        raise DesignError(key, f"give a level in dB (20 log10 of an amplitude ratio), got {value:~}")
    try:
        converted = value.to(unit)
    except Exception:  # pint.DimensionalityError (pint is not imported in this layer)
        want = value._REGISTRY.Quantity(1, unit).dimensionality
        raise DesignError(key, f"wrong dimension: {value:~} is {value.dimensionality}, "
                               f"expected {want} (e.g. {_schema.shown_unit(key, unit)})") from None
    magnitude = converted.magnitude
    if isinstance(magnitude, bool) or not isinstance(magnitude, int | float) and not (
            hasattr(magnitude, "shape") and magnitude.shape == () and magnitude.dtype.kind in "iuf"):
        raise DesignError(key, f"expected a real number with units, got {value!r}")
    return float(magnitude)


def _check(obj: Any, section: str) -> None:
    """Validate the number fields of a dataclass by the schema's sign rules (:mod:`nanofb._schema`).

    pint Quantities are converted to the internal unit; every value must be finite and obey its
    key's sign rule. An optional field (default ``None``) left at ``None`` is not checked.
    """
    rules = _schema.SIGN_RULES[section]
    for f in fields(obj):
        if f.name not in rules or (f.default is None and getattr(obj, f.name) is None):
            continue
        key = f"{section}.{f.name}"
        value = as_internal(getattr(obj, f.name), UNITS[f.name], key)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise DesignError(key, f"expected a number, got {type(value).__name__}")
        if not math.isfinite(value):
            raise DesignError(key, f"must be finite, got {value}")
        rule = rules[f.name]
        if rule == "positive" and not value > 0:
            raise DesignError(key, f"must be > 0, got {value:g} {_schema.FILE_UNITS[f.name]}")
        if rule == "nonnegative" and not value >= 0:
            raise DesignError(key, f"must be >= 0, got {value:g} {_schema.FILE_UNITS[f.name]}")
        object.__setattr__(obj, f.name, float(value))


#: The sampled-loop margins a ``[spec]`` may require (``<name>_min``; docs/conditions.md#sampled-margins).
MARGIN_NAMES: tuple[str, ...] = ("gain_margin", "phase_margin", "disk_margin")

#: Friction laws a design may name (``[plant] friction``; the simulator's ``FRICTION_LAWS``).
FRICTION_CHOICES: tuple[str, ...] = _schema.key("friction").choices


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
    friction : str
        The friction law the simulator applies to the instantaneous velocity (``smooth``, the
        default; ``paper``; ``linear``, the law linearized at ``v*``): :data:`FRICTION_CHOICES`.
        Which law a verdict belongs to is part of the verdict (docs/design.md).
    temperature : float or None
        Tip temperature [K], the alternative to ``D_xi`` (design file: ``temperature = "300 K"``,
        which sets ``D_xi = 2 k_B T F_f1/v*``: fluctuation-dissipation with the friction linear about
        ``v*``, the model's equivalent temperature); kept so that the file round-trips. A
        :class:`Design` whose ``D_xi``, ``F_f1`` or ``v*`` no longer give that value drops the label
        (``D_xi`` is what is simulated). Only with ``friction = "linear"``: the log law on a thermal
        tip runs it hot, so no temperature describes it.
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
    friction: str = "smooth"
    temperature: float | None = None

    def __post_init__(self) -> None:
        _check(self, "plant")
        if not isinstance(self.friction, str) or self.friction not in FRICTION_CHOICES:
            raise DesignError("plant.friction", f"must be one of {', '.join(FRICTION_CHOICES)}, "
                              f"got {self.friction!r}")
        if self.temperature is not None:
            T = as_internal(self.temperature, "K", "plant.temperature")
            if isinstance(T, bool) or not isinstance(T, int | float) or not (math.isfinite(T) and T > 0):
                raise DesignError("plant.temperature", f"must be a finite temperature > 0 K, got {T!r}")
            if self.friction != "linear":
                raise DesignError("plant.temperature", "needs friction = \"linear\" "
                                  f"(got {self.friction!r}): the log law on a thermal tip runs it hot, "
                                  "no temperature describes it; give D_xi instead")
            object.__setattr__(self, "temperature", float(T))

    def noise_free(self) -> Plant:
        """The same plant without thermal and measurement noise (``D_xi = D_eta = 0``)."""
        return replace(self, D_xi=0.0, D_eta=0.0)


@dataclass(frozen=True)
class Motion:
    """Desired motion ``x* = v_star t`` with ``v_star`` [nm/s] > 0."""

    v_star: float

    def __post_init__(self) -> None:
        _check(self, "motion")


#: Estimators a design may choose (``controller.estimator``). ``ideal`` and ``analysis`` are
#: labelled idealizations (not realizable): simulate/validate controller choices, never a design's.
DESIGN_ESTIMATORS: tuple[str, ...] = _schema.key("estimator").choices

#: ``spec.stick_slip`` values.
STICK_SLIP_CHOICES: tuple[str, ...] = _schema.key("stick_slip").choices

#: The controller fields that are gains/filter numbers (the rest choose the estimator).
_GAIN_FIELDS = _schema.GAIN_NAMES


@dataclass(frozen=True)
class ControllerParams:
    """Gains and filter of the paper's ``Real-time feedback control``, and the estimator choice.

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
    estimator : str
        ``controller.estimator``: ``"paper"`` (the paper's window filter, default), ``"direct"``
        or ``"kalman"`` (:mod:`nanofb.estimators`). ``ideal``/``analysis`` are idealizations a
        design may not choose.
    feedforward : bool
        ``controller.feedforward``: the law's lattice feed-forward ``F_f2 sin(2 pi xhat/a)`` on
        (default, the paper) or off.
    lowpass_tau : float or None
        ``controller.lowpass_tau`` [s]: low-pass time constant of the ``direct`` estimator.
    kalman_design_phase : float or None
        ``controller.kalman_design_phase`` [rad]: lattice phase the ``kalman`` gain is designed at
        (default the filter's own, pi).
    kalman_disturbance : float or None
        ``controller.kalman_disturbance`` [nN^2/s]: random-walk intensity of an estimated constant force.
    latency : float or None
        ``controller.latency`` [s]: computation delay, ``0 <= latency < Ts``: the command computed at
        ``t_k`` acts from ``t_k + latency``, the previous one holds until then. ``None``: none.
    dac_bits : int or None
        ``controller.dac_bits``: resolution of the actuator's DAC (an integer, 1 to 32), with
        ``dac_range``: the applied command is ``u`` rounded to the grid ``j LSB``,
        ``LSB = dac_range / 2**dac_bits``, within ``[0, dac_range]``. ``None``: an ideal actuator.
    dac_range : float or None
        ``controller.dac_range`` [nm]: the actuator's travel (the piezo stage position ``u`` spans
        ``[0, dac_range]``), with ``dac_bits``.
    """

    k_x: float
    k_I: float
    T: float
    gamma_ft: float
    Ts: float | None = None
    estimator: str = "paper"
    feedforward: bool = True
    lowpass_tau: float | None = None
    kalman_design_phase: float | None = None
    kalman_disturbance: float | None = None
    latency: float | None = None
    dac_bits: int | None = None
    dac_range: float | None = None

    def __post_init__(self) -> None:
        _check(self, "controller")
        self._check_actuator()
        if self.Ts is not None and integer_ratio(self.T, self.Ts) is None:
            raise DesignError(
                "controller.Ts", f"T = {self.T:g} s must be an integer multiple of Ts = {self.Ts:g} s"
            )
        if not isinstance(self.estimator, str) or self.estimator not in DESIGN_ESTIMATORS:
            extra = (" (ideal/analysis are idealizations: choose them with --controller, not in a design)"
                     if self.estimator in ("ideal", "analysis") else "")
            raise DesignError("controller.estimator", f"must be one of {', '.join(DESIGN_ESTIMATORS)}, "
                              f"got {self.estimator!r}{extra}")
        if not isinstance(self.feedforward, bool):
            raise DesignError("controller.feedforward", f"must be true or false, got {self.feedforward!r}")
        if self.lowpass_tau is not None and self.estimator != "direct":
            raise DesignError("controller.lowpass_tau",
                              f"is for the direct estimator only, not {self.estimator!r}")
        for key in ("kalman_design_phase", "kalman_disturbance"):
            if getattr(self, key) is not None and self.estimator != "kalman":
                raise DesignError(f"controller.{key}",
                                  f"is for the kalman estimator only, not {self.estimator!r}")

    def _check_actuator(self) -> None:
        """``latency < Ts``; ``dac_bits`` an integer 1..32 and given together with ``dac_range``."""
        if self.latency is not None and not self.latency < self.sample_period:
            raise DesignError("controller.latency", f"must be less than one sample period Ts = "
                              f"{self.sample_period:g} s, got {self.latency:g} s")
        if (self.dac_bits is None) != (self.dac_range is None):
            given, other = ("dac_bits", "dac_range") if self.dac_range is None else ("dac_range", "dac_bits")
            raise DesignError(f"controller.{given}", f"needs {other} too (the DAC's grid is "
                              "dac_range/2**dac_bits)")
        if self.dac_bits is not None:
            bits = self.dac_bits
            if bits != int(bits) or not 1 <= bits <= 32:
                raise DesignError("controller.dac_bits", f"must be an integer from 1 to 32, got {bits:g}")
            object.__setattr__(self, "dac_bits", int(bits))

    @property
    def dac_lsb(self) -> float | None:
        """The DAC's step ``dac_range / 2**dac_bits`` [nm]; ``None`` for an ideal actuator."""
        return None if self.dac_bits is None else self.dac_range / 2.0**self.dac_bits

    @property
    def delay(self) -> float:
        """The latency [s], 0 when none is set."""
        return 0.0 if self.latency is None else self.latency

    @property
    def sample_period(self) -> float:
        """The sample period [s]: ``Ts``, or ``T / 100`` when it is not set."""
        return self.Ts if self.Ts is not None else self.T / 100.0

    def gains(self) -> dict[str, float]:
        """The numeric fields ``k_x``, ``k_I``, ``T``, ``gamma_ft`` (and ``Ts`` when set)."""
        return {k: getattr(self, k) for k in _GAIN_FIELDS if getattr(self, k) is not None}

    def choice(self) -> dict[str, Any]:
        """The estimator choice as keywords of :func:`nanofb.sim.design_controller`."""
        return {"estimator": self.estimator, "feedforward": self.feedforward,
                "lowpass_tau": self.lowpass_tau, "kalman_design_phase": self.kalman_design_phase,
                "kalman_disturbance": self.kalman_disturbance}

    def estimator_params(self) -> dict[str, float]:
        """Parameters of :func:`nanofb.estimators.estimator_choice` for the chosen estimator."""
        out: dict[str, float] = {}
        if self.lowpass_tau is not None:
            out["tau"] = self.lowpass_tau
        if self.kalman_design_phase is not None:
            out["design_phase"] = self.kalman_design_phase
        if self.kalman_disturbance is not None:
            out["disturbance"] = self.kalman_disturbance
        return out


@dataclass(frozen=True)
class Spec:
    """What a design must achieve (the design file's ``[spec]``); ``None`` means the default.

    Parameters
    ----------
    sigma_x_max : float or None
        Largest stationary spread of ``x - x*`` [nm]; default ``a/4``.
    mean_error_max : float or None
        Largest stationary ``|E(x) - x*|`` [nm]; default ``a/4``.
    stick_slip : str
        ``"forbid"`` (default) or ``"allow"``: the windowed-velocity stick-slip index must stay
        below ``stick_slip_threshold`` on every run.
    stick_slip_threshold : float
        Threshold of the stick-slip index (default 2).
    Ts_min : float
        Fastest sample period the controller hardware allows [s] (default 1 us).
    scan_length : float or None
        Travel judged [nm]: a validation's stationary window (the second half of its runs) spans at
        least this much of ``x*``; default ``20 a`` (the file may give ``scan_sites``, in lattice
        constants, instead).
    slip_max : float or None
        Largest slip of any path [nm] (the largest forward jump of ``x`` within two output
        intervals beyond ``v*`` times their length, docs/design.md); default unbounded.
    dissipation_max : float or None
        Largest energy a path dissipates per lattice site [nN nm], ``a * sum F_p dx / (x(t1) -
        x(t0))`` over the stationary window (docs/design.md); default unbounded.
    k_x_min, k_x_max : float or None
        Bounds on ``k_x`` [nN/nm] (a design search stays inside).
    k_I_min, k_I_max : float or None
        Bounds on ``k_I`` [nN/(nm s)].
    T_min, T_max : float or None
        Bounds on the window ``T`` [s].
    gamma_ft_min, gamma_ft_max : float or None
        Bounds on ``gamma_ft`` [1/s].
    robust : bool or None
        The spec must hold over the ``[uncertainty]`` box (nominal, corners, seeded samples);
        default: true when the design has an uncertainty section.
    gain_margin_min : float or None
        Smallest gain margin [dB, 20 log10 of the amplitude factor] of the sampled loop broken at
        the plant input, worst over the frozen lattice phases (docs/conditions.md#sampled-margins);
        default not judged.
    phase_margin_min : float or None
        Smallest phase margin [deg] of the same loop; default not judged.
    disk_margin_min : float or None
        Smallest symmetric disk margin ``alpha = 1/max|S - 1/2|`` (a pure number, ``0 < alpha <= 2``
        for a strictly proper loop) of the same loop; default not judged.
    """

    sigma_x_max: float | None = None
    mean_error_max: float | None = None
    stick_slip: str = "forbid"
    stick_slip_threshold: float = 2.0
    Ts_min: float = 1e-6
    scan_length: float | None = None
    slip_max: float | None = None
    dissipation_max: float | None = None
    k_x_min: float | None = None
    k_x_max: float | None = None
    k_I_min: float | None = None
    k_I_max: float | None = None
    T_min: float | None = None
    T_max: float | None = None
    gamma_ft_min: float | None = None
    gamma_ft_max: float | None = None
    robust: bool | None = None
    gain_margin_min: float | None = None
    phase_margin_min: float | None = None
    disk_margin_min: float | None = None

    def __post_init__(self) -> None:
        _check(self, "spec")
        if not isinstance(self.stick_slip, str) or self.stick_slip not in STICK_SLIP_CHOICES:
            raise DesignError("spec.stick_slip", f"must be one of {', '.join(STICK_SLIP_CHOICES)}, "
                              f"got {self.stick_slip!r}")
        if self.robust is not None and not isinstance(self.robust, bool):
            raise DesignError("spec.robust", f"must be true or false, got {self.robust!r}")
        for name in _schema.BOUNDED_GAINS:
            lo, hi = getattr(self, f"{name}_min"), getattr(self, f"{name}_max")
            if lo is not None and hi is not None and not lo <= hi:
                raise DesignError(f"spec.{name}_min",
                                  f"{lo:g} {_schema.FILE_UNITS[name]} exceeds {name}_max = {hi:g} "
                                  f"{_schema.FILE_UNITS[name]}")

    def sigma_x_limit(self, design: Design) -> float:
        """``sigma_x_max`` [nm], default ``a/4`` of ``design``."""
        return design.plant.a / 4.0 if self.sigma_x_max is None else self.sigma_x_max

    def mean_error_limit(self, design: Design) -> float:
        """``mean_error_max`` [nm], default ``a/4`` of ``design``."""
        return design.plant.a / 4.0 if self.mean_error_max is None else self.mean_error_max

    def scan_length_limit(self, design: Design) -> float:
        """``scan_length`` [nm], default ``20 a`` of ``design`` (nominal lattice constant)."""
        return 20.0 * design.plant.a if self.scan_length is None else self.scan_length

    def is_robust(self, design: Design) -> bool:
        """Whether the spec must hold over the uncertainty box (default: the design has one)."""
        return design.uncertainty is not None if self.robust is None else bool(self.robust and
                                                                              design.uncertainty is not None)

    def margin_limits(self) -> dict[str, float]:
        """The sampled-loop margins required, by name (``gain_margin`` [dB], ``phase_margin`` [deg],
        ``disk_margin`` [1]); only those the spec sets."""
        return {name: v for name in MARGIN_NAMES if (v := getattr(self, f"{name}_min")) is not None}

    def bounds(self, name: str) -> tuple[float | None, float | None]:
        """``(min, max)`` of ``k_x``, ``k_I``, ``T`` or ``gamma_ft`` (``None``: unbounded)."""
        return getattr(self, f"{name}_min"), getattr(self, f"{name}_max")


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
        _check(self, "uncertainty")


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
        _check(self, "initial")


@dataclass(frozen=True)
class Design:
    """A complete design: plant, desired motion, controller, optional uncertainty."""

    plant: Plant
    motion: Motion
    controller: ControllerParams
    uncertainty: Uncertainty | None = None
    initial: Initial = field(default_factory=Initial)
    name: str = "design"
    spec: Spec | None = None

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
        if self.spec is not None and not isinstance(self.spec, Spec):
            raise DesignError("spec", "expected Spec or None")
        p = self.plant
        if p.temperature is not None:  # the label holds only while D_xi is its fluctuation-dissipation value
            D_xi = _schema.TEMPERATURE.to_base(p.temperature, {"F_f1": p.F_f1, "v_star": self.motion.v_star})
            if not math.isclose(D_xi, p.D_xi, rel_tol=1e-12):  # D_xi, F_f1 or v* changed since: D_xi rules
                object.__setattr__(self, "plant", replace(p, temperature=None))
        if self.uncertainty is not None:
            for name in ("k_c", "F_f1", "F_f2", "v_1", "a"):
                true = getattr(self.plant, name) + getattr(self.uncertainty, f"D{name}")
                if not (true > 0 or (name == "F_f2" and true == 0)):
                    raise DesignError(
                        f"uncertainty.D{name}", f"makes the true {name} non-positive ({true:g})"
                    )

    # ------------------------------------------------------------------ views
    @property
    def spec_or_default(self) -> Spec:
        """The design's :class:`Spec`, or the default one when it has no ``[spec]``."""
        return self.spec if self.spec is not None else Spec()

    @property
    def v0(self) -> float:
        """Initial velocity [nm/s] (``v_star`` unless set)."""
        return self.motion.v_star if self.initial.v0 is None else self.initial.v0

    def true_plant(self) -> Plant:
        """The plant the simulator integrates: nominal + signed uncertainty.

        With a ``temperature`` the thermal noise follows the true friction (fluctuation-dissipation at
        the true ``F_f1``: ``D_xi = 2 k_B T (F_f1 + DF_f1)/v*``); a plain ``D_xi`` is kept as given.
        """
        u = self.uncertainty
        if u is None:
            return self.plant
        p = self.plant
        F_f1 = p.F_f1 + u.DF_f1
        T, context = p.temperature, {"F_f1": F_f1, "v_star": self.motion.v_star}
        D_xi = p.D_xi if T is None else _schema.TEMPERATURE.to_base(T, context)
        return replace(
            p,
            k_c=p.k_c + u.Dk_c,
            F_f0=p.F_f0 + u.DF_f0,
            F_f1=F_f1,
            F_f2=p.F_f2 + u.DF_f2,
            v_1=p.v_1 + u.Dv_1,
            a=p.a + u.Da,
            D_xi=D_xi,
        )

    def values(self) -> dict[str, float]:
        """All parameters by name (internal units), uncertainties zero if absent."""
        out: dict[str, float] = {}
        out.update({k: v for k, v in asdict(self.plant).items() if k not in ("friction", "temperature")})
        out.update(asdict(self.motion))
        out.update(self.controller.gains())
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


def resolve_Ts(design: Design, Ts: float | None = None) -> float:
    """The sample period [s] of a computation: ``Ts`` when given, else the design's.

    The one place of the rule "``Ts`` if given, else :attr:`ControllerParams.sample_period`"
    (``T / 100`` when the design sets no ``Ts``). ``None`` always means the design's period, never
    continuous time: a continuous-time computation is a separate function (``law_system`` beside
    ``sampled_law_system`` in :mod:`nanofb.analysis`).
    """
    return design.controller.sample_period if Ts is None else float(Ts)
