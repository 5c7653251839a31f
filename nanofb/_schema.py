"""The schema of the design keys: one entry per key, from which every table of keys is derived.

Each :class:`Key` says, once, what a design-file key is: its section, its internal unit (the
number nanofb stores) and the unit files and tables show (the same number: ``k_x`` is stored in
``nN/nm`` and written ``N/m``), its dimension, its plausible range, its sign rule, its
alternatives (:class:`Alias`: ``sqrt_D_xi`` gives ``D_xi``), its role (a gain, an axis of a region,
of a sampled region, of a sweep), its allowed values when it is a choice or a boolean, and a
one-line meaning. :data:`KEYS` lists them in file order. The tables other modules use are views
of it: :data:`UNITS`, :data:`FILE_UNITS`, :data:`RANGES`, :data:`SIGNED`, :data:`SIGN_RULES`,
:data:`CHOICES`, :data:`ACCEPTED_KEYS`, :data:`GAIN_NAMES`, :data:`REGION_AXES`,
:data:`SAMPLED_AXES`, :data:`SWEEP_KEYS`, :data:`PERTURBED_KEYS`, and the README's key table
(:func:`readme_table`, ``python -m nanofb._dev readme-table``, tested against the README). This
module uses only the standard library, so that the lowest layer (:mod:`nanofb._params`) can read it.

How to add a key
----------------
1. Add one :class:`Key` to :data:`KEYS` in the section it belongs to (file order is table order).
   A quantity needs ``unit``, ``file_unit`` (converting to ``unit`` by a factor of exactly 1),
   ``dimension``, ``sign`` and, when a loaded design must bound it, ``range``; a choice gives
   ``kind="choice"`` and ``choices`` (the first is the default, unless ``default`` says otherwise),
   a boolean ``kind="bool"``. Mark ``gain=True`` for a controller number a designer chooses, and
   list the axes it may be (``axes={"region", "sampled"}``; every quantity is a sweep axis).
2. Add the field of the same name to the section's dataclass in :mod:`nanofb._params` (its
   physics: a default of ``None`` makes the key optional) and use it where it acts.
3. Regenerate the README's table: ``python -m nanofb._dev readme-table --write``.

Parsing (:mod:`nanofb._design_file`), the sign and range checks (:mod:`nanofb._params`,
:mod:`nanofb._ranges`), the TOML writer, the example files (:mod:`nanofb._presets`), the gain axes
(:mod:`nanofb._inputs`), the sweep keys and the command-line help read the entry; nothing else
needs teaching.

* An alternative spelling of a key (``sqrt_D_xi`` for ``D_xi``, or a temperature for the thermal
  noise) is an :class:`Alias` of the key: its own unit, a conversion to the key's value that may
  read the other values of the design (``context``: every quantity parsed so far, by name), and
  it is mutually exclusive with the key and with the key's other aliases.
* A rule between keys (``lowpass_tau`` only with ``estimator = "direct"``) stays in the
  dataclass's ``__post_init__``, where the values meet.

Examples of entries (issue 20's keys are written this way)::

    # a choice: the first value is the default
    Key("plant", "friction", "friction law of the simulated tip", kind="choice",
        choices=("smooth", "paper", "linear"))
    # an alternative to D_xi (exclusive with it and with sqrt_D_xi), reading other keys:
    # fluctuation-dissipation D_xi = 2 k_B T F_f1 / v_star (k_B in nN nm/K)
    Alias("temperature", "K", "K", "temperature", "tip temperature", sign="positive",
          to_base=lambda T, c: 2 * 1.380649e-14 * T * c["F_f1"] / c["v_star"], needs=("F_f1", "v_star"))
    # the sensor noise as a one-sided amplitude spectral density A: D_eta = A**2 / 2
    Alias("force_noise_asd", "nN*s**0.5", "nN/Hz**0.5", "force / frequency**0.5", "...",
          to_base=lambda A, c: square_of_decimal(A) / 2)
    # a controller number with a range (optional: a dataclass default of None)
    Key("controller", "latency", "computation delay ...", "s", "s", "time", (0.0, 1e5),
        "nonnegative", default="0")
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from decimal import Decimal, localcontext

__all__ = [
    "Key",
    "Alias",
    "KEYS",
    "SECTIONS",
    "key",
    "keys_of",
    "alias",
    "UNITS",
    "FILE_UNITS",
    "RANGES",
    "SIGNED",
    "SIGN_RULES",
    "PERTURBED_KEYS",
    "BOUNDED_GAINS",
    "CHOICES",
    "ACCEPTED_KEYS",
    "GAIN_NAMES",
    "REGION_AXES",
    "SAMPLED_AXES",
    "SWEEP_KEYS",
    "square_of_decimal",
    "readme_table",
    "keys_help",
    "shown_unit",
]

#: Sections of a design file, in file order (``[design]`` holds only the name and description).
SECTIONS = ("plant", "motion", "controller", "uncertainty", "initial", "spec")

#: Sign rules: ``positive`` (> 0), ``nonnegative`` (>= 0), ``any`` (signed; a range bounds |value|).
SIGNS = ("positive", "nonnegative", "any")
#: Kinds of key: a number with units, a string from a list, a TOML boolean.
KINDS = ("quantity", "choice", "bool")
#: Axes a key may be: of ``nanofb region`` (continuous analysis), of the sampled region
#: (``region --sampled``, :func:`nanofb.analysis.sampled_region`), of ``nanofb sweep``.
AXES = ("region", "sampled", "sweep")


def square_of_decimal(value: float) -> float:
    """``value**2`` computed on the shortest decimal that prints ``value``, rounded once.

    ``sqrt_D_xi = "0.1 nN*s**0.5"`` then gives ``D_xi = 0.01`` exactly as written, not the
    float product ``0.1 * 0.1 = 0.010000000000000002``.
    """
    with localcontext() as ctx:
        ctx.prec = 50
        return float(Decimal(repr(float(value))) ** 2)


def _square(value: float, context: Mapping[str, float]) -> float:
    return square_of_decimal(value)


@dataclass(frozen=True)
class Alias:
    """Another way to give a key: its own name and unit, converted to the key's value.

    Parameters
    ----------
    name : str
        Key name in the file (``sqrt_D_xi``).
    unit : str
        Internal unit of the alias's number (a pint expression).
    file_unit : str
        Unit it is written and shown in (the same number as ``unit``).
    dimension : str
        What it measures, in words.
    meaning : str
        One line for the tables.
    to_base : callable
        ``to_base(value, context) -> float``: the key's value in its internal unit; ``context`` maps
        the names of the quantities parsed so far (the sections above and this one) to their values.
    sign : str
        Sign rule of the alias's own number (one of :data:`SIGNS`).
    needs : tuple of str
        Keys ``to_base`` reads from ``context`` (``F_f1``, ``v_star`` for a temperature).
    """

    name: str
    unit: str
    file_unit: str
    dimension: str
    meaning: str
    to_base: Callable[[float, Mapping[str, float]], float]
    sign: str = "nonnegative"
    needs: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.sign not in SIGNS:
            raise ValueError(f"alias {self.name}: sign must be one of {SIGNS}, got {self.sign!r}")


@dataclass(frozen=True)
class Key:
    """One design-file key: everything nanofb knows about it apart from its physics.

    Parameters
    ----------
    section : str
        One of :data:`SECTIONS`.
    name : str
        Key name, the same as the dataclass field it sets; unique over all sections.
    meaning : str
        One line (the README's table).
    unit : str
        Internal unit (pint syntax) of a quantity; ``"1"`` for a pure number; ``""`` for a choice
        or boolean.
    file_unit : str
        The unit files are written in and tables show, one spelling (``N/(m*s)``): the same number
        as in ``unit`` (tested with pint).
    dimension : str
        What it measures, in words (``stiffness``, ``force**2 * time``).
    range : (float, float) or None
        Plausible ``(low, high)`` in ``unit``, checked when a design is loaded; of ``|value|``
        when ``sign == "any"``. ``None``: not bounded (an offset bounded through the true plant).
    sign : str
        One of :data:`SIGNS`, checked by the dataclass.
    kind : str
        One of :data:`KINDS`.
    choices : tuple of str
        Allowed values of a choice.
    gain : bool
        A controller number the designer chooses (``k_x``, ``k_I``, ``T``, ``gamma_ft``, ``Ts``).
    axes : frozenset of str
        Of :data:`AXES` besides ``sweep`` (every quantity and alias is a sweep axis).
    aliases : tuple of Alias
        Alternative spellings, mutually exclusive with the key.
    default : str
        The default in words for the tables (``""``: required, or a choice's first value).
    span : (float, float) or None
        Default range of a region axis (tuner sliders, region panel), in ``unit``; required with
        ``"region"`` in ``axes``.
    tex : str
        Axis label in matplotlib's mathtext (default ``$name$``).
    """

    section: str
    name: str
    meaning: str
    unit: str = ""
    file_unit: str = ""
    dimension: str = ""
    range: tuple[float, float] | None = None
    sign: str = "any"
    kind: str = "quantity"
    choices: tuple[str, ...] = ()
    gain: bool = False
    axes: frozenset[str] = field(default_factory=frozenset)
    aliases: tuple[Alias, ...] = ()
    default: str = ""
    span: tuple[float, float] | None = None
    tex: str = ""

    def __post_init__(self) -> None:
        where = f"{self.section}.{self.name}"
        if self.section not in SECTIONS:
            raise ValueError(f"{where}: section must be one of {SECTIONS}")
        if self.kind not in KINDS or self.sign not in SIGNS:
            raise ValueError(f"{where}: kind must be one of {KINDS} and sign one of {SIGNS}")
        if self.kind == "quantity" and not (self.unit and self.file_unit and self.dimension):
            raise ValueError(f"{where}: a quantity needs unit, file_unit and dimension")
        if self.kind != "quantity" and (self.unit or self.range or self.aliases or self.axes or self.gain):
            raise ValueError(f"{where}: a {self.kind} has no unit, range, alias, axis or gain role")
        if (self.kind == "choice") != bool(self.choices):
            raise ValueError(f"{where}: choices are for (and required by) kind='choice'")
        if self.range is not None:
            lo, hi = self.range
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo <= hi):
                raise ValueError(f"{where}: range must be finite with 0 <= low <= high, got {self.range}")
        bad = set(self.axes) - set(AXES)
        if bad:
            raise ValueError(f"{where}: unknown axes {sorted(bad)}; known {AXES}")
        if ("region" in self.axes) != (self.span is not None):
            raise ValueError(f"{where}: a region axis needs a span (and only a region axis has one)")
        object.__setattr__(self, "axes", frozenset(self.axes))

    @property
    def path(self) -> str:
        """``section.name``, as in sweep keys and error messages."""
        return f"{self.section}.{self.name}"

    @property
    def signed(self) -> bool:
        """Whether the sign is free (the range bounds the magnitude)."""
        return self.sign == "any"


# --------------------------------------------------------------------------- the keys
_NOISE_ROOT = "nN*s**0.5"
_PI2 = 2 * math.pi


def _times_a(value: float, context: Mapping[str, float]) -> float:
    """``scan_sites`` lattice constants of the nominal plant, in nm."""
    return float(value) * context["a"]


#: Boltzmann's constant in the internal units, nN nm/K (1.380649e-23 J/K exactly, 1 J = 1e18 nN nm).
K_B = 1.380649e-5


def _thermal(value: float, context: Mapping[str, float]) -> float:
    """Fluctuation-dissipation at the sliding velocity: ``D_xi = 2 k_B T F'(v*)``, ``F' = F_f1/v*``."""
    return 2.0 * K_B * value * context["F_f1"] / context["v_star"]


def _noise(name: str, meaning: str, *extra: Alias) -> Key:
    root = Alias(f"sqrt_{name}", _NOISE_ROOT, _NOISE_ROOT, "force * time**0.5",
                 f"square root of {name}", _square)
    return Key("plant", name, meaning, "nN**2*s", "nN**2*s", "force**2 * time", (0.0, 1e6),
               "nonnegative", aliases=(root, *extra))


def _half_square(value: float, context: Mapping[str, float]) -> float:
    """A one-sided force noise density (datasheet) as the two-sided strength: ``D_eta = ASD**2/2``."""
    return value * value / 2.0


def _deflection(value: float, context: Mapping[str, float]) -> float:
    """A one-sided deflection noise density read as force through the plant's ``k_c``."""
    force = context["k_c"] * value
    return force * force / 2.0


#: ``[plant] force_noise_asd``, ``deflection_noise_asd``: the sensor noise as a datasheet gives it.
SENSOR_ASD = (
    Alias("force_noise_asd", "nN*s**0.5", "nN/Hz**0.5", "force / frequency**0.5",
          "one-sided force noise density of the sensor: D_eta = ASD**2/2", _half_square),
    Alias("deflection_noise_asd", "nm*s**0.5", "nm/Hz**0.5", "length / frequency**0.5",
          "one-sided deflection noise density: D_eta = (k_c ASD)**2/2", _deflection, "nonnegative",
          ("k_c",)),
)

#: ``[plant] temperature``: the tip's temperature, D_xi by fluctuation-dissipation (linear friction only).
TEMPERATURE = Alias("temperature", "K", "K", "temperature",
                    "tip temperature: D_xi = 2 k_B T F_f1/v* (fluctuation-dissipation, friction linear "
                    "about v*; needs friction = \"linear\")", _thermal, "positive", ("F_f1", "v_star"))


def _gain(name: str, meaning: str, unit: str, file_unit: str, dimension: str, rng: tuple[float, float],
          sign: str, span: tuple[float, float] | None, tex: str = "") -> Key:
    axes = ("region", "sampled") if span is not None else ("sampled",)
    return Key("controller", name, meaning, unit, file_unit, dimension, rng, sign, gain=True,
               axes=frozenset(axes), span=span, tex=tex)


def _bound(name: str, end: str, base: Key) -> Key:
    return Key("spec", f"{name}_{end}", f"{'lower' if end == 'min' else 'upper'} bound on {name} "
               "(a design search stays inside)", base.unit, base.file_unit, base.dimension, base.range,
               base.sign, default="none")


# The region spans cover several decades (the paper's nominal bound on k_I is 4e10 N/(m*s) while its
# example uses 1): the region and tuner axes are logarithmic.
_K_X = _gain("k_x", "proportional gain", "nN/nm", "N/m", "stiffness", (0.0, 1e9), "nonnegative", (1e-2, 1e4))
_K_I = _gain("k_I", "integral gain", "nN/(nm*s)", "N/(m*s)", "stiffness / time", (0.0, 1e20), "nonnegative",
             (1e-3, 1e13))
_T = _gain("T", "filter window", "s", "s", "time", (1e-9, 1e6), "positive", (1e-4, 1e1))
_GAMMA = _gain("gamma_ft", "filter damping rate", "1/s", "1/s", "1 / time", (0.0, 1e9), "nonnegative",
               (1e-3, 1e3), r"$\gamma_{ft}$")

# plant: the paper's `Dynamical equations of the sample`
_PLANT: tuple[Key, ...] = (
    Key("plant", "k_c", "cantilever stiffness", "nN/nm", "N/m", "stiffness", (1e-6, 1e6), "positive"),
    Key("plant", "m", "effective tip mass", "kg", "kg", "mass", (1e-20, 1e-3), "positive"),
    Key("plant", "F_f0", "mean friction F_f0 + F_f1 ln(v/v_1): constant part", "nN", "nN", "force",
        (0.0, 1e6), "any"),
    Key("plant", "F_f1", "mean friction F_f0 + F_f1 ln(v/v_1): logarithmic slope", "nN", "nN", "force",
        (1e-6, 1e6), "positive"),
    Key("plant", "F_f2", "lattice force amplitude F_f2 sin(2 pi x/a)", "nN", "nN", "force", (0.0, 1e6),
        "nonnegative"),
    Key("plant", "v_1", "friction reference velocity", "nm/s", "nm/s", "velocity", (1e-9, 1e9), "positive"),
    Key("plant", "a", "lattice constant", "nm", "nm", "length", (1e-3, 1e3), "positive"),
    _noise("D_xi", "thermal noise strength, E xi(t) xi(t') = D_xi delta(t - t')", TEMPERATURE),
    _noise("D_eta", "force measurement noise strength (the paper gives none)", *SENSOR_ASD),
    Key("plant", "friction", "friction law of the instantaneous velocity: smooth (the log law regularized "
        "at v = 0), paper (the log law, v > 0), linear (the log law linearized at v*)", kind="choice",
        choices=("smooth", "paper", "linear")),
)
#: Plant parameters the ``[uncertainty]`` section offsets (``D<name>``, true = nominal + offset).
PERTURBED_KEYS: tuple[str, ...] = ("k_c", "F_f0", "F_f1", "F_f2", "v_1", "a")

#: The gains a ``[spec]`` bounds (``k_x_min``, ``k_x_max``, ...).
_BOUNDED = (_K_X, _K_I, _T, _GAMMA)
BOUNDED_GAINS: tuple[str, ...] = tuple(k.name for k in _BOUNDED)

#: Every design key, in file order.
KEYS: tuple[Key, ...] = (
    *_PLANT,
    # motion
    Key("motion", "v_star", "desired velocity, x* = v_star t", "nm/s", "nm/s", "velocity", (1e-6, 1e9),
        "positive"),
    # controller: the paper's `Real-time feedback control`
    _K_X,
    _K_I,
    _T,
    _GAMMA,
    Key("controller", "Ts", "sample period (zero-order hold), T/n for an integer n", "s", "s", "time",
        (1e-9, 1e6), "positive", gain=True, axes=frozenset({"sampled"}), default="T/100"),
    Key("controller", "estimator", "the estimator (docs/estimators.md); ideal/analysis are idealizations "
        "a design may not choose (--controller of simulate/validate)", kind="choice",
        choices=("paper", "direct", "kalman")),
    Key("controller", "feedforward", "the law's lattice feed-forward F_f2 sin(2 pi xhat/a)", kind="bool",
        default="true"),
    Key("controller", "lowpass_tau", "low-pass time constant of the direct estimator (only with it)", "s",
        "s", "time", (1e-9, 1e6), "positive", default="none"),
    Key("controller", "kalman_design_phase", "lattice phase the kalman gain is designed at (only with it)",
        "rad", "rad", "angle", None, "any", default="pi"),
    Key("controller", "kalman_disturbance", "random-walk intensity of a constant force the kalman "
        "estimator estimates (only with it)", "nN**2/s", "nN**2/s", "force**2 / time", (1e-30, 1e30),
        "positive", default="none"),
    # controller hardware: computation delay and the actuator's DAC (docs/simulator.md, "Actuator")
    Key("controller", "latency", "computation delay: the command computed at t_k acts from t_k + latency "
        "(the previous one holds until then), 0 <= latency < Ts", "s", "s", "time", (0.0, 1e5),
        "nonnegative", default="0"),
    Key("controller", "dac_bits", "resolution of the actuator's DAC over dac_range: LSB = dac_range/2**bits "
        "(only with dac_range; an integer)", "1", "1", "pure number", (1.0, 32.0), "positive",
        default="none (ideal)"),
    Key("controller", "dac_range", "travel of the actuator: u is held on the DAC grid within [0, dac_range], "
        "saturating at the ends (only with dac_bits)", "nm", "nm", "length", (1e-9, 1e12), "positive",
        default="none (ideal)"),
    # uncertainty: true plant = nominal + offset; the robust analysis uses |D|
    *(Key("uncertainty", f"D{k.name}", f"offset of {k.name} (true = nominal + D{k.name})", k.unit,
          k.file_unit, k.dimension, None, "any", default="0") for k in _PLANT if k.name in PERTURBED_KEYS),
    Key("uncertainty", "Dphi", "phase offset of the lattice force", "rad", "rad", "angle", (0.0, _PI2), "any",
        default="0"),
    # initial state (the paper gives none)
    Key("initial", "x0", "initial position x(0)", "nm", "nm", "length", (0.0, 1e9), "any", default="0"),
    Key("initial", "v0", "initial velocity v(0)", "nm/s", "nm/s", "velocity", (1e-6, 1e9), "positive",
        default="v_star"),
    Key("initial", "dxhat0", "initial estimation error xhat(0) - x(0) (analysis estimator)", "nm", "nm",
        "length", (0.0, 1e9), "any", default="0"),
    # spec: what the design must achieve
    Key("spec", "sigma_x_max", "largest stationary spread of x - x*", "nm", "nm", "length", (1e-9, 1e9),
        "positive", default="a/4"),
    Key("spec", "mean_error_max", "largest stationary abs(E(x) - x*)", "nm", "nm", "length", (1e-9, 1e9),
        "positive", default="a/4"),
    Key("spec", "stick_slip", "forbid: the stick-slip index must stay below the threshold on every run",
        kind="choice", choices=("forbid", "allow")),
    Key("spec", "stick_slip_threshold", "threshold of the windowed-velocity stick-slip index", "1", "1",
        "pure number", (1.0, 1e6), "positive", default="2"),
    Key("spec", "Ts_min", "fastest sample period the controller hardware allows", "s", "s", "time",
        (1e-9, 1e6), "positive", default="1 us"),
    Key("spec", "scan_length", "travel judged: the stationary window (second half of a validation run) "
        "spans at least this much of x*", "nm", "nm", "length", (1e-6, 1e9), "positive",
        aliases=(Alias("scan_sites", "1", "1", "pure number", "scan_length in lattice constants "
                       "(scan_length = scan_sites * a)", _times_a, "positive", ("a",)),),
        default="20 a"),
    Key("spec", "slip_max", "largest slip of any path: forward jump of x within two output intervals "
        "beyond v* times their length (docs/design.md)", "nm", "nm", "length", (1e-9, 1e9), "positive",
        default="none"),
    Key("spec", "dissipation_max", "largest energy a path dissipates per lattice site, a sum of "
        "F_p dx over the stationary window per site (docs/design.md)", "nN*nm", "nN*nm", "energy",
        (1e-9, 1e12), "positive", default="none"),
    *(_bound(k.name, end, k) for k in _BOUNDED for end in ("min", "max")),
    Key("spec", "robust", "the spec must hold on the nominal plant, the box corners and seeded samples "
        "inside the uncertainty box", kind="bool", default="true with [uncertainty]"),
    # the sampled loop broken at the plant input, worst over the frozen lattice phases (docs/conditions.md)
    Key("spec", "gain_margin_min", "smallest gain margin of the sampled loop, 20 log10 of the loop-gain "
        "factor either way to instability (docs/conditions.md#sampled-margins)", "dB", "dB",
        "amplitude level", (0.0, 100.0), "positive", default="none"),
    Key("spec", "phase_margin_min", "smallest phase margin of the sampled loop (docs/conditions.md"
        "#sampled-margins)", "deg", "deg", "angle", (0.0, 180.0), "positive", default="none"),
    Key("spec", "disk_margin_min", "smallest symmetric disk margin alpha = 1/max abs(S - 1/2) of the "
        "sampled loop (docs/conditions.md#sampled-margins)", "1", "1", "pure number", (0.0, 2.0),
        "positive", default="none"),
)


def _check_keys(keys: tuple[Key, ...]) -> None:
    names = [k.name for k in keys] + [a.name for k in keys for a in k.aliases]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"design key names must be unique over all sections: {dup}")


_check_keys(KEYS)

_BY_NAME: dict[str, Key] = {k.name: k for k in KEYS}
_ALIASES: dict[str, tuple[Key, Alias]] = {a.name: (k, a) for k in KEYS for a in k.aliases}


def key(name: str) -> Key:
    """The :class:`Key` named ``name`` (``KeyError`` if there is none)."""
    return _BY_NAME[name]


def keys_of(section: str) -> tuple[Key, ...]:
    """The keys of ``section``, in file order."""
    return tuple(k for k in KEYS if k.section == section)


def alias(name: str) -> tuple[Key, Alias] | None:
    """``(key, alias)`` when ``name`` is an alias (``sqrt_D_xi``), else ``None``."""
    return _ALIASES.get(name)


# --------------------------------------------------------------------------- derived tables
#: Internal unit of every quantity key (a pint expression), by name.
UNITS: dict[str, str] = {k.name: k.unit for k in KEYS if k.kind == "quantity"}
#: The unit each key (and alias) is written and shown in: the same number as the internal one.
FILE_UNITS: dict[str, str] = {
    **{k.name: k.file_unit for k in KEYS if k.kind == "quantity"},
    **{a.name: a.file_unit for k in KEYS for a in k.aliases},
}
#: Plausible ``(low, high)`` in the internal unit (of ``|value|`` for :data:`SIGNED` keys).
RANGES: dict[str, tuple[float, float]] = {k.name: k.range for k in KEYS if k.range is not None}
#: Keys whose sign is free.
SIGNED: frozenset[str] = frozenset(k.name for k in KEYS if k.kind == "quantity" and k.signed)
#: Sign rule of every quantity key by section: ``{section: {name: rule}}``.
SIGN_RULES: dict[str, dict[str, str]] = {
    sec: {k.name: k.sign for k in keys_of(sec) if k.kind == "quantity"} for sec in SECTIONS
}
#: Keys that are not quantities: ``(section, name) -> choices``, or ``"bool"`` for a TOML boolean.
CHOICES: dict[tuple[str, str], tuple[str, ...] | str] = {
    (k.section, k.name): ("bool" if k.kind == "bool" else k.choices) for k in KEYS if k.kind != "quantity"
}
#: Accepted keys per section with their internal unit (``"choice"`` for a choice or boolean);
#: aliases with theirs.
ACCEPTED_KEYS: dict[str, dict[str, str]] = {
    sec: {n: u for k in keys_of(sec) for n, u in ((k.name, k.unit or "choice"),
                                                   *((a.name, a.unit) for a in k.aliases))}
    for sec in SECTIONS
}
#: The controller numbers a designer chooses, in order (``k_x``, ``k_I``, ``T``, ``gamma_ft``, ``Ts``).
GAIN_NAMES: tuple[str, ...] = tuple(k.name for k in KEYS if k.gain)
#: Axes of a continuous stability region, with the unit they are given in.
REGION_AXES: dict[str, str] = {k.name: k.file_unit for k in KEYS if "region" in k.axes}
#: Axes of a sampled-loop stability region, with the unit they are given in.
SAMPLED_AXES: dict[str, str] = {k.name: k.file_unit for k in KEYS if "sampled" in k.axes}
#: Every key a sweep may vary (``section.name``) with its internal unit: the quantities and aliases.
SWEEP_KEYS: dict[str, str] = {
    f"{k.section}.{n}": u for k in KEYS if k.kind == "quantity"
    for n, u in ((k.name, k.unit), *((a.name, a.unit) for a in k.aliases))
}


def shown_unit(key: str, unit: str) -> str:
    """How a message writes ``unit`` for ``key`` (``section.name`` or ``name``): the key's file unit.

    ``unit`` is returned unchanged unless it is the internal unit of ``key`` (or of its alias),
    whose design-file unit (:data:`FILE_UNITS`, the same number) is then the one spelling shown:
    ``shown_unit("controller.k_x", "nN/nm") == "N/m"``.
    """
    name = key.rsplit(".", 1)[-1]
    return FILE_UNITS[name] if _INTERNAL.get(name) == unit else unit


_INTERNAL: dict[str, str] = {**UNITS, **{a.name: a.unit for k in KEYS for a in k.aliases}}


# --------------------------------------------------------------------------- documentation
def _num(x: float) -> str:
    """``1e-6``, ``0.001``, ``1e20``, ``2 pi``: short, as a person writes them."""
    if x == _PI2:
        return "2 pi"
    mant, _, exp = f"{x:.6e}".partition("e")
    if x == 0 or abs(int(exp)) < 3:
        return f"{x:g}"
    return f"{float(mant):g}e{int(exp)}"


def _range_cell(k: Key) -> str:
    if k.range is None:
        return "the true plant `nominal + D` in the ranges above" if k.section == "uncertainty" else ""
    lo, hi = k.range
    if k.signed:
        return f"abs <= {_num(hi)}"
    return f"{_num(lo)} to {_num(hi)}"


def _unit_cell(k: Key) -> str:
    if k.kind == "choice":
        return "string: " + ", ".join(f'`"{c}"`' for c in k.choices)
    if k.kind == "bool":
        return "boolean"
    return " / ".join(f"`{u}`" for u in (k.file_unit, *(a.file_unit for a in k.aliases)))


def _default_cell(k: Key) -> str:
    if k.default:
        return k.default if k.kind != "choice" else f'`"{k.default}"`'
    return f'`"{k.choices[0]}"`' if k.kind == "choice" else "required"


def readme_table(keys: Iterable[Key] = KEYS) -> str:
    """The README's design-key table (Markdown), one row per key, generated from the schema.

    ``python -m nanofb._dev readme-table --write`` puts it between the README's markers;
    ``tests/test_schema.py`` checks that the README holds exactly this text.
    """
    rows = ["| section | key | unit (any of the same dimension) | default | meaning | accepted range |",
            "|---|---|---|---|---|---|"]
    for k in keys:
        names = " / ".join(f"`{n}`" for n in (k.name, *(a.name for a in k.aliases)))
        role = " (gain)" if k.gain else ""
        rows.append(f"| `{k.section}` | {names} | {_unit_cell(k)} | {_default_cell(k)} | "
                    f"{k.meaning}{role} | {_range_cell(k)} |")
    return "\n".join(rows) + "\n"


def keys_help() -> str:
    """One line listing every sweepable key with its unit, for the command-line help."""
    return ", ".join(f"{path} [{FILE_UNITS[path.split('.', 1)[1]]}]" for path in SWEEP_KEYS)
