"""The paper's parameter sets as designs.

``System parameters`` (open loop, F_f2 = 0.25 nN or 15 nN), ``System
parameters2`` (feedback) and ``Uncertainties of the system parameters``.
Where the paper is silent nanofb chooses, and says so here:

* ``D_eta`` (measurement noise) = 1e-4 nN**2 s, i.e. 10 pN/sqrt(Hz), a typical
  AFM lateral-force noise floor. After the T = 0.1 s window its position
  equivalent is sqrt(D_eta/T)/k_c = 0.03 nm.
* ``sqrt(D_xi) = 0.1 nN s**0.5`` in both sets (the first set prints
  ``nN s**-1/2``, a unit typo: ``D_xi`` has units of force**2 x time).
* initial state x(0) = 0, v(0) = v*, xhat(0) = x(0).
* ``Dv_1`` and ``Dphi`` are not given: 0.
* ``weak-noise-quiet`` (not from the paper) is ``weak-noise`` with only ``D_eta`` lowered to
  1e-12 nN**2 s (1 fN/sqrt(Hz)): the thermal force noise of the cantilever itself,
  ``2 k_B T m omega_0 / Q`` with the preset's ``k_c = 1 N/m``, ``m = 5e-11 kg``
  (``omega_0 = 1.41e5 rad/s``), ``T = 300 K`` and ``Q = 6e4`` (a cantilever in ultra-high
  vacuum), is 0.98e-12 nN**2 s: the floor of a force measurement whose detector adds less. At
  the presets' D_eta = 1e-4 no causal estimator meets the default spec (``nanofb.design.spec_limits``).
* ``room-temperature`` (not from the paper): an AFM at 300 K dragging a tip over NaCl(001), with
  the calibration errors a real instrument has. Sources and choices:

  - ``a = 0.5 nm``, effective lateral stiffness ``k_c = 1 N/m`` and a Tomlinson parameter
    ``eta = 2 pi F_f2/(a k_c) = 3.8`` (``F_f2 = 0.3 nN``): the regime of atomic stick-slip on
    NaCl(001) in ultra-high vacuum, where the load tunes eta between about 1 and 5 (Socoliuc,
    Bennewitz, Gnecco, Meyer, Phys. Rev. Lett. 92, 134301 (2004));
  - mean friction ``F_f0 + F_f1 ln(v/v_1)`` growing logarithmically with velocity (Gnecco et al.,
    Phys. Rev. Lett. 84, 1172 (2000), NaCl(001)); the values ``F_f0 = 0.5 nN``, ``F_f1 = 0.05 nN``
    at ``v_1 = 10 nm/s`` are nanofb's choice of that order, not a fit;
  - ``v* = 50 nm/s``, within the 1 nm/s to 1 um/s of those experiments;
  - ``temperature = "300 K"`` with ``friction = "linear"``: ``D_xi = 2 k_B T F_f1/v*`` (docs/design.md);
  - a sensor noise of ``100 fm/Hz**0.5`` of deflection (``D_eta = (k_c ASD)**2/2 = 5e-9 nN**2 s``),
    a good commercial optical-lever floor (low-noise designs reach 17 fm/Hz**0.5: Fukuma et al.,
    Rev. Sci. Instrum. 76, 053704 (2005));
  - ``m = 1e-11 kg``: nanofb's choice (the effective mass of a Prandtl-Tomlinson tip is a fit
    parameter; the overdamped loop here makes the results insensitive to it);
  - the box: ``k_c`` known to 5 % (thermal-noise and Sader calibrations, lateral ones no better),
    the lattice constant to 1 % (piezo calibration), the friction parameters to 10 %.
* The controller sample period ``Ts`` is not given (the analysis is in continuous
  time): ``T/100`` = 1 ms, except ``weak-noise-fast`` (``T/2000``).
* The open-loop sets carry the feedback gains of ``System parameters2`` so that
  they are complete designs; open-loop runs ignore them.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, replace

from . import _schema
from ._params import ControllerParams, Design, DesignError, Motion, Plant, Spec, Uncertainty

__all__ = ["PRESETS", "PRESET_NOTES", "preset", "example_toml", "FILE_UNITS"]

_D_ETA = 1e-4  # nN**2 s


def _plant(F_f2: float) -> Plant:
    return Plant(
        k_c=1.0, m=5e-11, F_f0=10.0, F_f1=1.0, F_f2=F_f2, v_1=1.0, a=0.25,
        D_xi=0.01, D_eta=_D_ETA,
    )


_MOTION = Motion(v_star=3.0)
_GAINS = ControllerParams(k_x=5.0, k_I=1.0, T=0.1, gamma_ft=1.0)
_PAPER_UNC = Uncertainty(Dk_c=0.1, DF_f0=1.0, DF_f1=0.1, DF_f2=0.1, Dv_1=0.0, Da=0.01, Dphi=0.0)

PRESETS: dict[str, Design] = {
    "paper-open-loop-smooth": Design(_plant(0.25), _MOTION, _GAINS, name="paper-open-loop-smooth"),
    "paper-open-loop-stickslip": Design(
        _plant(15.0), _MOTION, _GAINS, name="paper-open-loop-stickslip"
    ),
    "paper-feedback": Design(_plant(15.0), _MOTION, _GAINS, name="paper-feedback"),
    "paper-uncertain": Design(
        _plant(15.0), _MOTION, _GAINS, uncertainty=_PAPER_UNC, name="paper-uncertain"
    ),
}
# Weak-noise variant: D_xi chosen so that both `Tiny fluctuation condition`
# inequalities hold with the default margin 10 (the binding one is
# D_xi << 2 F_f1 m v* = 3e-10 nN**2 s).
PRESETS["weak-noise"] = replace(
    PRESETS["paper-feedback"],
    plant=replace(_plant(15.0), D_xi=2e-11),
    name="weak-noise",
)
# ... and sampled fast enough (Ts = T/2000) that the held lattice feed-forward stays
# small against F_f1 (`sampled_lattice_feedforward`, docs/conditions.md): the regime
# in which the paper's continuous-time linear analysis describes the simulation.
PRESETS["weak-noise-fast"] = replace(
    PRESETS["weak-noise"],
    controller=replace(_GAINS, Ts=5e-5),
    name="weak-noise-fast",
)

# ... and with the force measurement at the cantilever's own thermal noise floor (see above).
PRESETS["weak-noise-quiet"] = replace(
    PRESETS["weak-noise"],
    plant=replace(PRESETS["weak-noise"].plant, D_eta=1e-12),
    name="weak-noise-quiet",
)

# A room-temperature instrument (not from the paper; sources in the module docstring and README).
_ROOM = {"k_c": 1.0, "F_f1": 0.05, "v_star": 50.0}
_ROOM_PLANT = Plant(k_c=_ROOM["k_c"], m=1e-11, F_f0=0.5, F_f1=_ROOM["F_f1"], F_f2=0.3, v_1=10.0, a=0.5,
                    D_xi=_schema.TEMPERATURE.to_base(300.0, _ROOM),  # 300 K by fluctuation-dissipation
                    D_eta=_schema.SENSOR_ASD[1].to_base(1e-4, _ROOM),  # 100 fm/Hz**0.5 of deflection
                    friction="linear", temperature=300.0)
PRESETS["room-temperature"] = Design(
    _ROOM_PLANT,
    Motion(v_star=_ROOM["v_star"]),
    ControllerParams(k_x=10.0, k_I=200.0, T=0.01, gamma_ft=1.0, Ts=1e-5, estimator="direct",
                     feedforward=False),
    uncertainty=Uncertainty(Dk_c=0.05, DF_f0=0.05, DF_f1=0.005, DF_f2=0.03, Da=0.005),
    spec=Spec(),
    name="room-temperature",
)


def preset(name: str) -> Design:
    """Return a preset design by name (see :data:`PRESETS`); the one lookup of a preset name.

    Raises
    ------
    DesignError
        For an unknown name (key ``<preset>``), listing the known ones.
    """
    if name not in PRESETS:
        raise DesignError("<preset>", f"unknown preset {name!r}; known: {', '.join(PRESETS)}")
    return PRESETS[name]


#: One line per preset: what it is (the ``description`` of its example file).
PRESET_NOTES: dict[str, str] = {
    "paper-open-loop-smooth": "Zhang et al., System parameters (open loop, F_f2 = 0.25 nN)",
    "paper-open-loop-stickslip": "Zhang et al., System parameters (open loop, F_f2 = 15 nN)",
    "paper-feedback": "Zhang et al., System parameters2",
    "paper-uncertain": "Zhang et al., System parameters2 with Uncertainties of the system parameters",
    "weak-noise": "System parameters2 with D_xi lowered so that both weak-noise inequalities "
                  "hold by the default margin 10",
    "weak-noise-fast": "weak-noise sampled at Ts = T/2000, so that sampled_lattice_feedforward "
                       "holds too: the regime of the paper's continuous-time linear analysis",
    "weak-noise-quiet": "weak-noise with only D_eta lowered to 1e-12 nN**2*s (1 fN/sqrt(Hz)), the thermal "
                        "force noise 2 k_B T m omega_0/Q of this cantilever (1 N/m, 5e-11 kg) at 300 K and "
                        "Q = 6e4 in ultra-high vacuum: the floor of a lateral-force measurement",
    "room-temperature": "an AFM at 300 K on NaCl(001) (a = 0.5 nm, k_c = 1 N/m, eta = 3.8), friction linear "
                        "about v* = 50 nm/s, a 100 fm/Hz**0.5 deflection sensor, k_c known to 5 %, the "
                        "lattice to 1 %, friction to 10 % (sources: nanofb/_presets.py)",
}

#: The unit each key is written in by :func:`example_toml` (the README's design-file units; a view
#: of :mod:`nanofb._schema`). Each converts to the internal unit by a power of ten that pint
#: applies exactly (tested).
FILE_UNITS: dict[str, str] = _schema.FILE_UNITS


def _number(value: float) -> str:
    text = repr(float(value))
    return text[:-2] if text.endswith(".0") else text


def _noise_line(key: str, value: float) -> str:
    """``sqrt_D = "..."`` when the square root prints exactly back to ``value``, else ``D = "..."``."""
    root = math.sqrt(value)
    alt = next(a for a in _schema.key(key).aliases if a.name.startswith("sqrt_"))
    if alt.to_base(root, {}) == value:
        return f'{alt.name} = "{_number(root)} {alt.file_unit}"'
    return f'{key} = "{_number(value)} {FILE_UNITS[key]}"'


def _section_lines(obj: object, section: str) -> list[str]:
    """One line per key of ``section`` in schema order (:mod:`nanofb._schema`): a quantity in its
    file unit (a noise as ``sqrt_`` when that prints exactly), a choice or boolean unless default."""
    lines = []
    for k in _schema.keys_of(section):
        value = getattr(obj, k.name)
        if value is None:
            continue
        if k.kind == "quantity":
            root = any(a.name == f"sqrt_{k.name}" for a in k.aliases)
            lines.append(_noise_line(k.name, value) if root else
                         f'{k.name} = "{_number(value)} {FILE_UNITS[k.name]}"')
        elif k.kind == "bool" and str(value).lower() != (k.default or "false"):
            lines.append(f"{k.name} = {str(value).lower()}")
        elif k.kind == "choice" and value != (k.default or k.choices[0]):
            lines.append(f"{k.name} = {json.dumps(value)}")
    return lines


def example_toml(design: Design, *, description: str | None = None) -> str:
    """An editable design file for ``design`` in the design-file units (``nanofb example NAME``).

    Parameters
    ----------
    design : Design
        Usually a preset (:data:`PRESETS`).
    description : str, optional
        The ``[design] description``; default the preset's note of :data:`PRESET_NOTES`.

    Returns
    -------
    str
        TOML that :func:`nanofb.load_design` reads back equal to ``design``.
    """
    note = PRESET_NOTES.get(design.name) if description is None else description
    lines = [
        f"# nanofb design {json.dumps(design.name)}. Every quantity is a string with units (any unit of the",
        "# same dimension works); `nanofb check FILE` evaluates it. Where the paper is silent (D_eta,",
        "# Ts, the initial state) nanofb's choices are used: see the README, \"Design files\".",
        "[design]",
        f"name = {json.dumps(design.name)}",
    ]
    if note:
        lines.append(f"description = {json.dumps(note)}")
    plant = _section_lines(design.plant, "plant")
    if design.plant.temperature is not None:  # the temperature instead of the D_xi it gives
        plant = [f'temperature = "{_number(design.plant.temperature)} K"' if ln.split(" = ")[0] in (
            "D_xi", "sqrt_D_xi") else ln for ln in plant]
    lines += ["", "[plant]"] + plant
    lines += ["", "[motion]", f'v_star = "{_number(design.motion.v_star)} {FILE_UNITS["v_star"]}"']
    lines += ["", "[controller]"]
    c = design.controller
    lines += [f'{k} = "{_number(v)} {FILE_UNITS[k]}"' for k, v in c.gains().items()]
    if c.estimator != "paper" or not c.feedforward:
        lines += [f"estimator = {json.dumps(c.estimator)}", f"feedforward = {str(c.feedforward).lower()}"]
    options = ("lowpass_tau", "kalman_design_phase", "kalman_disturbance", "latency", "dac_range")
    lines += [f'{k} = "{_number(getattr(c, k))} {FILE_UNITS[k]}"'
              for k in options if getattr(c, k) is not None]
    if c.dac_bits is not None:
        lines.append(f"dac_bits = {c.dac_bits}")
    if design.controller.Ts is None:
        Ts = _number(design.controller.sample_period)
        lines.append(f'# Ts = "{Ts} s"   # sample period; default T/100')
    if design.uncertainty is not None:
        lines += ["", "[uncertainty]",
                  "# true plant = nominal + these signed offsets; the robust analysis uses |D|"]
        lines += [f'{k} = "{_number(v)} {FILE_UNITS[k]}"' for k, v in asdict(design.uncertainty).items()]
    if design.spec is not None:
        lines += ["", "[spec]",
                  "# what the design must achieve (README, \"Design files\"); absent keys: defaults"]
        for k, v in asdict(design.spec).items():
            if isinstance(v, str):
                lines.append(f"{k} = {json.dumps(v)}")
            elif isinstance(v, bool):
                lines.append(f"{k} = {str(v).lower()}")
            elif k == "stick_slip_threshold":
                lines.append(f"{k} = {_number(v)}")
            elif v is not None:
                lines.append(f'{k} = "{_number(v)} {FILE_UNITS[k]}"')
    lines += ["", "[initial]"]
    for k, v in asdict(design.initial).items():
        if v is None:
            lines.append(f'# {k} = "{_number(design.v0)} {FILE_UNITS[k]}"   # default v_star')
        else:
            lines.append(f'{k} = "{_number(v)} {FILE_UNITS[k]}"')
    return "\n".join(lines) + "\n"
