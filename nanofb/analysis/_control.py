"""The loop as python-control objects: plant, estimator, law, controller, closed loop.

Every system is a named-signal ``control.StateSpace`` in physical units (nm, nm/s, nN, s) that
``control.interconnect``, ``bode_plot``, ``margin``, ``step_response`` and ``feedback`` accept.
All signals are *deviations* from steady sliding at the lattice phase ``theta = 2 pi x*/a``,
frozen (the short-travel linearization of :func:`nanofb.analysis.error_realization`):

======  =======  ================================================================
signal  unit     meaning
======  =======  ================================================================
``x``   nm       tip position error ``x - x*``
``v``   nm/s     velocity error ``v - v*``
``u``   nm       stage command (the law's output) minus its steady value
``d_u`` nm       disturbance added to the command at the plant input
``xi``  nN       thermal force (the noise ``sqrt(D_xi) dW/dt``)
``F_p`` nN       pushing force ``k_c,true (u - x)``
``eta`` nN       force measurement noise, ``F_m = F_p + eta``
``F_m`` nN       measured force
``xhat`` nm      position estimate error ``xhat - x*``
``q``   nm*s     integral of ``xhat - x*`` (the law's state)
======  =======  ================================================================

The plant is the *true* one (nominal + the design's signed uncertainty, lattice phase
``theta_p = theta + Dphi``); the estimator and the law keep the nominal parameters.

Continuous-time estimators (:data:`ESTIMATOR_SYSTEMS`): ``analysis`` is the appendix's model
``d(xhat - x)/dt = -gamma_ft (xhat - x)`` that :func:`nanofb.symbolic.error_system` linearizes (its
closed loop has exactly the error system's poles, tested); ``ideal`` is ``xhat = x``; ``paper`` is
the window filter ``Fhat = (1/T) int_{t-T}^t e^{-gamma_ft (t - tau)} F_m dtau`` with
``xhat = u - Fhat/k_c``, realized as ``dFhat/dt = -gamma_ft Fhat + (F_m(t) - e^{-gamma_ft T} F_m(t-T))/T``
with a Pade approximation of the delay (the DC gain ``(1 - e^{-gamma_ft T})/(gamma_ft T)`` is exact).

Discrete-time estimators (``dt = Ts``) follow the convention of ``nanofb.estimators``
(``LinearEstimator.statespace()``): inputs ``ye`` (the interval-averaged position reading
``u_{k-1} - F_m,k/k_c``), ``du_prev`` (``u_{k-1}``), ``du`` (``u_k``, an algebraic loop with the
law) and ``e`` (``x(t_k)``, read only by idealizations), output ``eh`` (``xhat_k``), all deviations
in nm. :func:`closed_loop_system` closes them with :func:`sampled_plant_system` (zero-order hold,
integrate-and-dump force) and :func:`sampled_law_system` (trapezoidal integrator, as the simulator's
``PaperLaw``). ``Ts=None`` means the design's sample period in every ``sampled_*`` function; the
others are continuous time. A new estimator plugs in with its entry in
:data:`nanofb.estimators.ESTIMATOR_ENTRIES` (``system``: a builder here, or its choice's
``linear_model``); :data:`ESTIMATOR_SYSTEMS` is a view.
A discrete estimator's own states are named ``z[0]``, ``z[1]``, ... (never a signal's name).

Conditioning. In these units the plant mixes ``1`` and ``(k_c + ...)/m ~ 1e10`` in one matrix, so
python-control's time responses of the raw realization overflow (``step_response`` of the paper's
closed loop returned NaN). Every system is therefore returned *balanced* by default
(``balanced=True``): a diagonal similarity by powers of two (``scipy.linalg.matrix_balance``
without permutation), exact in floating point, which leaves every input, output, transfer function
and pole unchanged and rescales each state. Each returned system carries two documented
attributes: ``state_scale`` (physical state = ``state_scale[i] * state[i]``, in the unit of
``units[name]``) and ``units`` (the unit of every input, output and state name it knows, from
:data:`SIGNAL_UNITS`). ``balanced=False`` gives the physical realization.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.linalg

from .._params import Design, DesignError, resolve_Ts
from ..estimators import ESTIMATOR_ENTRIES, LINEAR_MODEL, EstimatorChoice, load_implementation

__all__ = [
    "ESTIMATOR_SYSTEMS",
    "SIGNAL_UNITS",
    "plant_system",
    "sampled_plant_system",
    "law_system",
    "sampled_law_system",
    "estimator_system",
    "controller_system",
    "closed_loop_system",
    "loop_transfer",
]

#: Unit of every signal and state name used by these systems.
SIGNAL_UNITS: dict[str, str] = {
    "x": "nm", "v": "nm/s", "u": "nm", "d_u": "nm", "xi": "nN", "F_p": "nN", "eta": "nN", "F_m": "nN",
    "xhat": "nm", "q": "nm*s", "e_hat": "nm", "Fhat": "nN", "ye": "nm", "u_prev": "nm", "e": "nm",
    "u_law": "nm", "u_in": "nm", "u_out": "nm", "delay": "nN",
}


def _control() -> Any:
    import control  # python-control takes ~2 s to import: only when a system is built

    return control


def _finish(system: Any, balanced: bool, scale: np.ndarray | None = None) -> Any:
    """``system`` balanced (or not), with its ``state_scale`` and ``units`` attributes (module docstring)."""
    n = system.nstates
    d = np.ones(n) if scale is None else np.asarray(scale, dtype=float)
    if balanced and n:
        A = np.asarray(system.A, dtype=float)
        if np.all(np.isfinite(A)):
            _, (b, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
            system = _control().ss(A * (b[None, :] / b[:, None]), np.asarray(system.B) / b[:, None],
                                   np.asarray(system.C) * b[None, :], system.D, dt=system.dt,
                                   inputs=system.input_labels, outputs=system.output_labels,
                                   states=system.state_labels, name=system.name)
            d = d * b
    labels = list(system.input_labels) + list(system.output_labels) + list(system.state_labels)
    units = {}
    for name in labels:
        base = name.split("_", 1)[1] if name.split("_", 1)[0] in _SUBSYSTEMS else name
        base = base.split("[", 1)[0]
        unit = SIGNAL_UNITS.get(name, SIGNAL_UNITS.get(base))
        if unit is not None:
            units[name] = unit
    system.state_scale = d
    system.units = units
    return system


#: Subsystem names that ``control.interconnect`` prefixes to the states of a closed loop.
_SUBSYSTEMS = ("plant", "controller", "estimator", "law", "stage", "measurement")


def _phases(design: Design, theta: float, theta_p: float | None) -> tuple[float, float]:
    dphi = design.uncertainty.Dphi if design.uncertainty is not None else 0.0
    return float(theta), float(theta + dphi if theta_p is None else theta_p)


def _plant_numbers(design: Design, theta_p: float) -> tuple[float, float, float, float]:
    """True plant: ``m``, ``k_c'``, friction slope ``F_f1'/v*``, lattice stiffness at ``theta_p``."""
    p = design.true_plant()
    lattice = 2.0 * math.pi * p.F_f2 / p.a * math.cos(theta_p)
    return p.m, p.k_c, p.F_f1 / design.motion.v_star, lattice


def _lattice_law(design: Design, theta: float) -> float:
    """The law's lattice feed-forward slope ``2 pi F_f2 cos(theta)/a`` [nN/nm] (nominal)."""
    p = design.plant
    return 2.0 * math.pi * p.F_f2 / p.a * math.cos(theta)


def plant_system(design: Design, *, theta: float = 0.0, theta_p: float | None = None,
                 balanced: bool = True) -> Any:
    """The linearized true plant: inputs ``u``, ``xi``; outputs ``x``, ``v``, ``F_p``; states ``x``, ``v``.

    ``m dv/dt = k_c'(u - x) - (F_f1'/v*) v - (2 pi F_f2'/a') cos(theta_p) x + xi`` (primes: true values).

    Parameters
    ----------
    design : Design
    theta : float, optional
        Controller lattice phase [rad] (the plant's is ``theta + Dphi`` unless ``theta_p`` is given).
    theta_p : float, optional
        Plant lattice phase [rad].
    balanced : bool, optional
        Return the balanced realization (default; see the module docstring).

    Returns
    -------
    control.StateSpace
        Named ``"plant"``, continuous time, units in :data:`SIGNAL_UNITS` (attribute ``units``).

    Examples
    --------
    >>> import control
    >>> from nanofb import PRESETS
    >>> from nanofb.analysis import plant_system
    >>> P = plant_system(PRESETS["paper-feedback"], theta=3.14159265 / 2)
    >>> round(float(control.dcgain(P[0, 0])), 6)   # x/u at DC: k_c / (k_c + 0) with cos = 0
    1.0
    """
    _, theta_p = _phases(design, theta, theta_p)
    m, k_c, c, lat = _plant_numbers(design, theta_p)
    A = np.array([[0.0, 1.0], [-(k_c + lat) / m, -c / m]])
    B = np.array([[0.0, 0.0], [k_c / m, 1.0 / m]])
    C = np.array([[1.0, 0.0], [0.0, 1.0], [-k_c, 0.0]])
    D = np.array([[0.0, 0.0], [0.0, 0.0], [k_c, 0.0]])
    return _finish(_control().ss(A, B, C, D, states=["x", "v"], inputs=["u", "xi"],
                                 outputs=["x", "v", "F_p"], name="plant"), balanced)


def law_system(design: Design, *, theta: float = 0.0) -> Any:
    """The linearized law ``u = [(2 pi F_f2 cos(theta)/a - k_x) xhat - k_I q]/k_c``, ``dq/dt = xhat``.

    Input ``xhat``, output ``u``, state ``q`` (nominal parameters); continuous time (the sampled
    law is :func:`sampled_law_system`).
    """
    c = design.controller
    k_c = design.plant.k_c
    slope = (_lattice_law(design, theta) - c.k_x) / k_c
    return _control().ss([[0.0]], [[1.0]], [[-c.k_I / k_c]], [[slope]], states=["q"], inputs=["xhat"],
                         outputs=["u"], name="law")


def sampled_law_system(design: Design, *, theta: float = 0.0, Ts: float | None = None) -> Any:
    """The sampled law of the simulator, ``dt = Ts`` (default the design's, as every ``sampled_*``).

    ``q_k = q_{k-1} + Ts (xhat_{k-1} + xhat_k)/2`` (trapezoidal), state ``q_{k-1} + Ts xhat_{k-1}/2``;
    input ``xhat``, output ``u`` as :func:`law_system`.
    """
    Ts = resolve_Ts(design, Ts)
    c = design.controller
    k_c = design.plant.k_c
    slope = (_lattice_law(design, theta) - c.k_x) / k_c
    return _control().ss([[1.0]], [[Ts]], [[-c.k_I / k_c]], [[slope - 0.5 * Ts * c.k_I / k_c]], dt=Ts,
                         states=["q"], inputs=["xhat"], outputs=["u"], name="law")


def _analysis_estimator(design: Design, *, theta: float, pade_order: int) -> Any:
    g = design.controller.gamma_ft
    return _control().ss([[-g]], [[0.0]], [[1.0]], [[1.0]], states=["e_hat"], inputs=["x"],
                         outputs=["xhat"], name="estimator")


def _ideal_estimator(design: Design, *, theta: float, pade_order: int) -> Any:
    return _control().ss([], [], [], [[1.0]], inputs=["x"], outputs=["xhat"], name="estimator")


def _paper_estimator(design: Design, *, theta: float, pade_order: int) -> Any:
    ctl = _control()
    c = design.controller
    k_c = design.plant.k_c
    num, den = ctl.pade(c.T, pade_order)
    delay = ctl.ss(ctl.tf(num, den))  # e^{-sT}
    r = math.exp(-c.gamma_ft * c.T)
    n = delay.nstates
    # states: Fhat, then the delay's; dFhat/dt = -gamma Fhat + (F_m - r * delay(F_m))/T
    A = np.zeros((n + 1, n + 1))
    A[0, 0] = -c.gamma_ft
    A[0, 1:] = -r * np.asarray(delay.C)[0] / c.T
    A[1:, 1:] = delay.A
    B = np.zeros((n + 1, 2))
    B[0, 0] = (1.0 - r * float(np.asarray(delay.D)[0, 0])) / c.T
    B[1:, 0] = np.asarray(delay.B)[:, 0]
    C = np.zeros((1, n + 1))
    C[0, 0] = -1.0 / k_c
    D = np.array([[0.0, 1.0]])  # xhat = u - Fhat/k_c
    states = ["Fhat"] + [f"delay{i}" for i in range(n)]
    return ctl.ss(A, B, C, D, states=states, inputs=["F_m", "u"], outputs=["xhat"], name="estimator")


#: Estimators by the name :func:`estimator_system` (``estimator=``) selects: a builder
#: ``f(design, *, theta, pade_order) -> control.StateSpace`` named ``"estimator"`` with output
#: ``xhat`` and inputs from ``x``, ``F_m``, ``u`` (continuous), or a discrete one (``dt = Ts``) in the
#: ``nanofb.estimators`` convention (inputs ``ye``, ``du_prev``, ``du``, ``e``, output ``eh``). The
#: causal estimators of ``nanofb.estimators`` (``direct``, ``kalman``) enter through their
#: ``linear_model`` at the design's sample period (:func:`_discrete`).
def _discrete(choice: EstimatorChoice) -> Callable[..., Any]:
    def build(design: Design, *, theta: float, pade_order: int) -> Any:
        return choice.linear_model(design, Ts=design.controller.sample_period, theta=theta).statespace()

    return build


ESTIMATOR_SYSTEMS: dict[str, Callable[..., Any]] = {  # a view of nanofb.estimators.ESTIMATOR_ENTRIES
    name: (_discrete(e.make_choice()) if e.system == LINEAR_MODEL else load_implementation(e.system))
    for name, e in ESTIMATOR_ENTRIES.items() if e.system is not None
}

#: ``nanofb.estimators`` signal names -> the names used here.
_DISCRETE_NAMES = {"ye": "ye", "du_prev": "u_prev", "du": "u", "e": "x", "eh": "xhat"}


def estimator_system(design: Design, estimator: Any = "paper", *, theta: float = 0.0,
                     pade_order: int = 6, balanced: bool = True) -> Any:
    """The estimator as a named ``StateSpace`` with output ``xhat`` (see :data:`ESTIMATOR_SYSTEMS`).

    Parameters
    ----------
    design : Design
    estimator : str, control.StateSpace or an estimator of ``nanofb.estimators``
        A key of :data:`ESTIMATOR_SYSTEMS`, a python-control system, a linear estimator model
        (``LinearEstimator``: its ``statespace()`` is used) or an estimator choice (``Kalman()``:
        its ``linear_model(design, Ts=design.controller.sample_period, theta=theta)``).
    theta : float, optional
        Lattice phase [rad] (used by estimators that linearize the law's lattice term).
    pade_order : int, optional
        Order of the Pade approximation of the window delay of ``paper`` (default 6).
    balanced : bool, optional
        Return the balanced realization (default; see the module docstring).

    Returns
    -------
    control.StateSpace
        Named ``"estimator"``; a discrete one keeps ``dt = Ts`` with its inputs renamed to
        ``ye``, ``u_prev``, ``u``, ``x``, its output to ``xhat`` and its states to ``z[i]``.
    """
    if isinstance(estimator, str):
        if estimator not in ESTIMATOR_SYSTEMS:
            known = ", ".join(ESTIMATOR_SYSTEMS)
            raise DesignError("estimator", f"unknown estimator {estimator!r}; known: {known}")
        system = ESTIMATOR_SYSTEMS[estimator](design, theta=theta, pade_order=int(pade_order))
    elif hasattr(estimator, "linear_model"):  # an estimator choice of nanofb.estimators (Direct(), Kalman())
        model = estimator.linear_model(design, Ts=design.controller.sample_period, theta=theta)
        system = model.statespace()
    elif hasattr(estimator, "statespace") and not hasattr(estimator, "nstates"):
        system = estimator.statespace()
    else:
        system = estimator
    ctl = _control()
    if not isinstance(system, ctl.StateSpace):
        system = ctl.ss(system)
    if system.isdtime(strict=True):
        inputs = [_DISCRETE_NAMES.get(n, n) for n in system.input_labels]
        outputs = [_DISCRETE_NAMES.get(n, n) for n in system.output_labels]
        signals = set(inputs) | set(outputs) | set(SIGNAL_UNITS)
        states = list(system.state_labels)
        if any(st.split("[", 1)[0] in signals for st in states):  # python-control's default x[i]
            states = [f"z[{i}]" for i in range(system.nstates)]
        system = ctl.ss(system.A, system.B, system.C, system.D, dt=system.dt, inputs=inputs,
                        outputs=outputs, states=states, name="estimator")
    if "xhat" not in system.output_labels:
        raise DesignError("estimator", f"an estimator system needs the output 'xhat', "
                                       f"got {system.output_labels}")
    return _finish(system, balanced)


def sampled_plant_system(design: Design, *, Ts: float | None = None, theta: float = 0.0,
                         theta_p: float | None = None, balanced: bool = True) -> Any:
    """The true plant sampled with a zero-order hold and the integrate-and-dump force reading.

    State ``(x_k, v_k, ye_k, u_prev_k)``, input ``u`` (``u_k``, held over ``[t_k, t_k + Ts)``),
    outputs ``x`` (``x(t_k)``), ``v``, ``ye = u_{k-1} - F_m,k/k_c`` (the interval-averaged position
    the force implies, with the nominal ``k_c``) and ``u_prev``; ``dt = Ts`` (default the design's).
    """
    Ts = resolve_Ts(design, Ts)
    _, theta_p = _phases(design, theta, theta_p)
    m, k_c, c, lat = _plant_numbers(design, theta_p)
    kappa = k_c / design.plant.k_c
    # augmented continuous system (x, v, s = int x dt) with input u, discretized exactly; v is
    # scaled by |A_vv| so that the exponential sees entries of comparable size (exact similarity)
    sv = max(c / m, 1.0)
    M = np.zeros((4, 4))
    M[0, 1] = sv
    M[1, 0] = -(k_c + lat) / m / sv
    M[1, 1] = -c / m
    M[1, 3] = k_c / m / sv
    M[2, 0] = 1.0
    E = scipy.linalg.expm(M * Ts)
    scale = np.array([1.0, sv, 1.0])
    Phi = E[:3, :3] * scale[None, :] / scale[:, None]
    Gam = E[:3, 3] / scale
    A = np.zeros((4, 4))
    B = np.zeros((4, 1))
    A[:2, :2], B[:2, 0] = Phi[:2, :2], Gam[:2]
    A[2, :2] = kappa * Phi[2, :2] / Ts          # ye_{k+1} = kappa s_{k+1}/Ts + (1 - kappa) u_k
    B[2, 0] = kappa * Gam[2] / Ts + (1.0 - kappa)
    B[3, 0] = 1.0                               # u_prev_{k+1} = u_k
    C = np.eye(4)
    return _finish(_control().ss(A, B, C, np.zeros((4, 1)), dt=Ts, states=["x", "v", "ye", "u_prev"],
                                 inputs=["u"], outputs=["x", "v", "ye", "u_prev"], name="plant"), balanced)


def controller_system(design: Design, estimator: Any = "paper", *, theta: float = 0.0,
                      pade_order: int = 6, balanced: bool = True) -> Any:
    """Estimator and law as one controller: measurements in, ``u`` and ``xhat`` out.

    Its inputs are the estimator's other than ``u`` (``F_m`` for ``paper``; ``x`` for ``analysis``
    and ``ideal``; ``ye``, ``u_prev``, ``x`` for a discrete one). An estimator that reads the
    present ``u`` (``paper``'s ``xhat = u - Fhat/k_c``) forms an algebraic loop with the law; it is
    solved here, exactly: ``xhat = (C_e z + D_w w + D_u C_l q) / (1 - D_u D_l)``.

    Raises
    ------
    DesignError
        When ``1 - D_u D_l = 0``: the linearized estimator loop has no unique solution
        (for ``paper``, ``k_c + k_x = 2 pi F_f2 cos(theta)/a``; see ``estimator_loop_well_posed``).
    """
    est = estimator_system(design, estimator, theta=theta, pade_order=pade_order, balanced=False)
    discrete = est.isdtime(strict=True)
    law = sampled_law_system(design, theta=theta, Ts=est.dt) if discrete else law_system(design, theta=theta)
    names = list(est.input_labels)
    iu = names.index("u") if "u" in names else None
    w = [i for i, n in enumerate(names) if n != "u"]
    Ae, Be, Ce, De = (np.asarray(M, dtype=float) for M in (est.A, est.B, est.C, est.D))
    Al, Bl, Cl, Dl = (np.asarray(M, dtype=float) for M in (law.A, law.B, law.C, law.D))
    ix = list(est.output_labels).index("xhat")
    Ce, De = Ce[ix:ix + 1], De[ix:ix + 1]
    Du = De[:, iu:iu + 1] if iu is not None else np.zeros((1, 1))
    Bu = Be[:, iu:iu + 1] if iu is not None else np.zeros((Ae.shape[0], 1))
    Dw, Bw = De[:, w], Be[:, w]
    gap = 1.0 - float(Du[0, 0] * Dl[0, 0])
    if abs(gap) <= 1e-12:
        raise DesignError("estimator", f"the linearized estimator loop xhat = u(xhat) - ... has no unique "
                                       f"solution at theta = {theta:g} rad (1 - D_u D_law = {gap:.3g})")
    ne = Ae.shape[0]
    # xhat = Hz z + Hq q + Hw w, u = Cl q + Dl xhat
    Hz, Hq, Hw = Ce / gap, Du @ Cl / gap, Dw / gap
    Uz, Uq, Uw = Dl @ Hz, Cl + Dl @ Hq, Dl @ Hw
    A = np.block([[Ae + Bu @ Uz, Bu @ Uq], [Bl @ Hz, Al + Bl @ Hq]])
    B = np.vstack([Bw + Bu @ Uw, Bl @ Hw])
    C = np.vstack([np.hstack([Uz, Uq]), np.hstack([Hz, Hq])])
    D = np.vstack([Uw, Hw])
    states = list(est.state_labels) + ["q"]
    assert A.shape == (ne + 1, ne + 1)
    return _finish(_control().ss(A, B, C, D, dt=est.dt if discrete else 0, states=states,
                                 inputs=[names[i] for i in w], outputs=["u_law", "xhat"], name="controller"),
                   balanced, np.concatenate([est.state_scale, [1.0]]))


def closed_loop_system(design: Design, estimator: Any = "paper", *, theta: float = 0.0,
                       theta_p: float | None = None, pade_order: int = 6, balanced: bool = True) -> Any:
    """The closed loop from ``control.interconnect``.

    Continuous estimators: inputs ``xi``, ``eta`` (only for estimators that read the force) and
    ``d_u``; outputs ``x``, ``v``, ``xhat``, ``u``, ``F_p``. Discrete estimators close over
    :func:`sampled_plant_system` (``dt = Ts``): input ``d_u``; outputs ``x``, ``v``, ``xhat``, ``u``.

    Examples
    --------
    >>> import control, numpy as np
    >>> from nanofb import PRESETS
    >>> from nanofb.analysis import closed_loop_system, error_realization
    >>> d = PRESETS["paper-feedback"]
    >>> cl = closed_loop_system(d, "analysis")
    >>> bool(np.allclose(np.sort_complex(cl.poles()), np.sort_complex(error_realization(d).poles())))
    True
    """
    ctl = _control()
    ctrl = controller_system(design, estimator, theta=theta, pade_order=pade_order, balanced=False)
    if ctrl.isdtime(strict=True):
        plant = sampled_plant_system(design, Ts=ctrl.dt, theta=theta, theta_p=theta_p, balanced=False)
        stage = ctl.summing_junction(inputs=["u_law", "d_u"], output="u", name="stage", dt=ctrl.dt)
        return _finish(ctl.interconnect([plant, ctrl, stage], inputs=["d_u"], outputs=["x", "v", "xhat", "u"],
                                        name="closed_loop"), balanced)
    plant = plant_system(design, theta=theta, theta_p=theta_p, balanced=False)
    stage = ctl.summing_junction(inputs=["u_law", "d_u"], output="u", name="stage")
    systems = [plant, ctrl, stage]
    inputs = ["xi", "d_u"]
    if "F_m" in ctrl.input_labels:
        systems.append(ctl.summing_junction(inputs=["F_p", "eta"], output="F_m", name="measurement"))
        inputs = ["xi", "eta", "d_u"]
    return _finish(ctl.interconnect(systems, inputs=inputs, outputs=["x", "v", "xhat", "u", "F_p"],
                                    name="closed_loop"), balanced)


def loop_transfer(design: Design, estimator: Any = "paper", *, theta: float = 0.0,
                  pade_order: int = 6, balanced: bool = True) -> Any:
    """Loop transfer ``L = -C P`` broken at the plant input, for ``control.margin`` and ``nyquist_plot``.

    ``P`` maps ``u`` to the measurement the controller reads (``F_m`` for ``paper``, ``x`` for
    ``analysis``/``ideal``) and ``C`` maps it back to ``u``; the closed loop is stable iff
    ``1 + L`` has no zeros in the right half-plane (``control.feedback(1, L)`` is the sensitivity).

    A discrete estimator (``direct``, ``kalman``, a ``LinearEstimator``) gives the *sampled* loop
    (``dt = Ts``): ``P`` is :func:`sampled_plant_system` (zero-order hold, integrate-and-dump reading)
    from ``u_k`` to every signal the controller reads (``ye``, ``u_prev``, ``x``), ``C`` the
    controller of :func:`controller_system`; its margins are those of the loop the instrument runs,
    at the frozen lattice phase ``theta``, and ``control.bode_plot``/``nyquist_plot`` draw it up to
    the Nyquist frequency ``pi/Ts``.

    Returns
    -------
    control.StateSpace
        Input ``u_in``, output ``u_out`` [nm], named ``"loop"``; balanced unless ``balanced=False``.
    """
    ctl = _control()
    full = controller_system(design, estimator, theta=theta, pade_order=pade_order, balanced=False)
    if full.isdtime(strict=True):
        plant = sampled_plant_system(design, Ts=full.dt, theta=theta, balanced=False)
        L = ctl.interconnect([plant, full], inputs=["u"], outputs=["u_law"], name="loop_open",
                             check_unused=False)  # v and xhat are not part of the loop
    else:
        C = full[0, :]
        plant = plant_system(design, theta=theta, balanced=False)
        (meas,) = C.input_labels
        P = plant[plant.output_labels.index("F_p" if meas == "F_m" else meas), plant.input_labels.index("u")]
        L = ctl.series(P, C)
    return _finish(ctl.ss(L.A, L.B, -np.asarray(L.C), -np.asarray(L.D), dt=L.dt, inputs=["u_in"],
                          outputs=["u_out"], name="loop"), balanced)
