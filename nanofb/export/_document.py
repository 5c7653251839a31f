"""The exported sampled controller as a versioned JSON document (schema ``nanofb.controller``, version 1).

The document holds every number the simulator's compiled controller uses, taken from the same
setup functions (:func:`nanofb.sim.law_params`, :class:`nanofb.sim.PaperEstimator`,
:class:`nanofb.estimators.Direct`, :class:`nanofb.estimators.Kalman`), so a faithful
implementation of its ``algorithm`` reproduces the kernel's commands bit for bit
(``docs/export.md``). Units are nanofb's internal ones, stated in the document: length nm, force
nN, time s (1 nN = 1 kg nm/s^2; a stiffness in nN/nm is the same number in N/m).
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from .._design_file import design_to_toml
from .._params import Design, DesignError, resolve_Ts
from .._version import __version__
from ..estimators import Direct, Kalman
from ..sim import (
    CONTROLLERS,
    LP_A,
    LP_F2,
    LP_FMEAN,
    LP_K,
    LP_KC,
    LP_KI,
    LP_KX,
    LP_TS,
    LP_VS,
    ControllerEntry,
    PaperEstimator,
    design_controller,
    law_params,
    root_constants,
)

__all__ = ["SCHEMA", "SCHEMA_VERSION", "EXPORTABLE", "controller_document", "check_document", "linear_part"]

SCHEMA = "nanofb.controller"
SCHEMA_VERSION = 1
#: Estimators (registry keys) that can leave nanofb: the realizable ones.
EXPORTABLE = ("paper", "paper-zoh", "direct", "kalman")

_UNITS = {"length": "nm", "force": "nN", "time": "s", "stiffness": "nN/nm (= N/m)",
          "integral_gain": "nN/(nm s) (= N/(m s))"}


def _entry(design: Design, controller: str | ControllerEntry | None) -> ControllerEntry:
    if controller is None:
        return design_controller(**design.controller.choice())
    if isinstance(controller, str):
        if controller not in CONTROLLERS:
            raise DesignError("controller", f"unknown controller {controller!r}; exportable: "
                              f"{', '.join(EXPORTABLE)}")
        return CONTROLLERS[controller]
    if isinstance(controller, ControllerEntry):
        return controller
    raise TypeError(f"controller must be a name or a ControllerEntry, got {type(controller).__name__}")


def controller_document(design: Design, *, controller: str | ControllerEntry | None = None,
                        Ts: float | None = None) -> dict[str, Any]:
    """The complete sampled controller of ``design`` as a JSON-ready dict (schema version 1).

    Parameters
    ----------
    design : Design
        The design; its controller choice (``controller.estimator``, ``controller.feedforward``,
        ``controller.lowpass_tau``, ``controller.kalman_*``) unless ``controller`` is given.
    controller : str, ControllerEntry or None
        A registry key of :data:`EXPORTABLE` or an entry with options
        (:func:`nanofb.sim.controller_factory`); default the design's.
    Ts : float or None
        Sample period [s]; default the design's (``controller.Ts``, else ``T/100``).

    Returns
    -------
    dict
        The document: ``schema``, ``schema_version``, ``estimator``, ``sample_period``,
        ``units``, ``inputs``, ``outputs``, ``reference``, ``law``, ``estimator_parameters``,
        ``initial``, ``state``, ``algorithm``, ``design_toml`` (the design, for provenance;
        ``docs/export.md`` describes every key).

    Raises
    ------
    DesignError
        ``controller``: an estimator that is not realizable (``ideal``, ``analysis``,
        ``open-loop``) or unknown; ``controller.T``: a window that is not a multiple of ``Ts``.
    """
    entry = _entry(design, controller)
    base = entry.name.split("(", 1)[0]
    if base not in EXPORTABLE:
        raise DesignError("controller", f"controller {entry.name!r} cannot be exported (it reads the true "
                          f"position or is not a feedback law); exportable: {', '.join(EXPORTABLE)}")
    opts = entry.kwargs
    ff = bool(opts.pop("feedforward", True))
    Ts = resolve_Ts(design, Ts)
    if not (math.isfinite(Ts) and Ts > 0):
        raise DesignError("Ts", f"must be a positive number of seconds, got {Ts!r}")
    lp = law_params(design, Ts=Ts, feedforward=ff)
    xhat0 = design.initial.x0 + design.initial.dxhat0
    law = {"k_c": lp[LP_KC], "k_x": lp[LP_KX], "k_I": lp[LP_KI], "F_mean": lp[LP_FMEAN], "F_ff": lp[LP_F2],
           "a": lp[LP_A], "v_star": lp[LP_VS], "Ts": lp[LP_TS], "K": lp[LP_K], "feedforward": ff}
    est: dict[str, Any]
    state: list[str] = ["u_prev", "q", "e_prev", "xhat"]
    if base in ("paper", "paper-zoh"):
        if opts:
            raise DesignError("controller", f"the paper estimator takes no options, got {sorted(opts)}")
        w = PaperEstimator(design, Ts=Ts, n_paths=1)
        b, y1, lmin = root_constants(lp[LP_K], lp[LP_F2], lp[LP_A])
        est = {"rule": "solve" if base == "paper" else "zoh", "N": int(w.N), "r": w.r, "rN": w.rN,
               "gain": w.gain, "power_sum": float(w.powers.sum()), "powers": w.powers.tolist(),
               "k_c": design.plant.k_c, "root_b": float(b), "root_y1": float(y1), "root_lmin": float(lmin),
               "dc_gain": w.dc_gain}
        state += ["S"] + [f"buf[{i}]" for i in range(w.N)]
    elif base == "direct":
        coef = Direct(**opts).coefficients(design, Ts=Ts)
        est = {"tau": opts.get("tau"), "beta": coef.beta, "k_c": coef.k_c, "v_star": coef.v_star}
        state += ["d"]
    else:
        coef = Kalman(**opts).coefficients(design, Ts=Ts)
        n = coef.n_states
        est = {"n": n, "options": {k: v for k, v in opts.items()}, "Phi": np.asarray(coef.Phi).tolist(),
               "Gamma": np.asarray(coef.Gamma).tolist(), "Ramp": np.asarray(coef.Ramp).tolist(),
               "L": np.asarray(coef.L).tolist(), "k_c": coef.k_c, "F_mean": coef.F_mean, "F_f2": coef.F_f2,
               "a": coef.a, "v_star": coef.v_star, "Ts": coef.Ts,
               "states": ["e = x - x*", "w = v - v*", "s = integral of e over the sample", "d"][:n]}
        state += [f"z[{i}]" for i in range(n)]
    doc: dict[str, Any] = {
        "schema": SCHEMA,
        "schema_version": SCHEMA_VERSION,
        "generator": f"nanofb {__version__}",
        "design": design.name,
        "estimator": base,
        "controller": entry.name,
        "sample_period": {"value": Ts, "unit": "s"},
        "units": dict(_UNITS),
        "inputs": [
            {"name": "F_m", "unit": "nN", "scale": "1 nN = 1e-9 N",
             "meaning": "measured lateral force of the interval (t_{k-1}, t_k]: its mean "
                        "(integrate-and-dump), sampled at t_k"},
            {"name": "k", "unit": "1",
             "meaning": "sample index, counted by the controller: t_k = k Ts, k = 1, 2, ..."},
        ],
        "outputs": [{"name": "u", "unit": "nm", "scale": "1 nm = 1e-9 m",
                     "meaning": "stage command, held over [t_k, t_{k+1}) (zero-order hold); "
                                "u_0 before the first sample"}],
        "reference": {"x_star": "v_star * t_k", "v_star": lp[LP_VS], "unit": "nm/s"},
        "law": law,
        "estimator_parameters": est,
        "initial": {"xhat0": xhat0, "meaning": "initial estimate [nm] (design: x0 + dxhat0); "
                    "u_0, q = 0, e_prev = xhat0 follow from it"},
        "state": state,
        "algorithm": _ALGORITHM[base],
        "design_toml": design_to_toml(design),
    }
    return _plain(doc)


_LAW = [
    "law_start(xhat0): q = 0; e_prev = xhat0; u = (F_mean + F_ff sin(2 pi xhat0 / a) - k_x xhat0) / k_c",
    "law(t, xhat): e = xhat - v_star t; q = q + 0.5 Ts (e_prev + e); e_prev = e; "
    "u = v_star t + (F_mean + F_ff sin(2 pi xhat / a) - k_x e - k_I q) / k_c",
]
_WINDOW = [
    "init: xhat = xhat0; u_prev = law_start(xhat0); f0 = k_c (u_prev - xhat0); buf[0..N-1] = f0; "
    "S = f0 power_sum",
    "each sample: k = k + 1; t = k Ts; i = k mod N; old = buf[i]; buf[i] = F_m",
    "  if i == 0: S = sum_{j=0}^{N-1} powers[j] buf[(i - j) mod N] (in order j = 0, 1, ...) "
    "else S = r S + F_m - rN old",
    "  Fhat = gain S",
]
_ALGORITHM = {
    "paper": _LAW + _WINDOW + [
        "  rhs = K v_star t + F_mean - k_I (q + 0.5 Ts e_prev) - Fhat",
        "  xhat = the root of K y - F_ff sin(2 pi y / a) = rhs nearest the previous xhat "
        "(nanofb.sim._loop.nearest_root with root_b, root_y1, root_lmin; the C export ports it)",
        "  u = law(t, xhat); u_prev = u",
    ],
    "paper-zoh": _LAW + _WINDOW + ["  xhat = u_prev - Fhat / k_c; u = law(t, xhat); u_prev = u"],
    "direct": _LAW + [
        "init: d = xhat0; u_prev = law_start(xhat0)",
        "each sample: k = k + 1; t = k Ts; y = u_prev - F_m / k_c; xs = v_star t",
        "  beta == 0: d = y - xs; xhat = y;   else: d = beta d + (1 - beta) (y - xs); xhat = xs + d",
        "  u = law(t, xhat); u_prev = u",
    ],
    "kalman": _LAW + [
        "init: z = (xhat0, 0, 0[, 0]); u_prev = law_start(xhat0)",
        "each sample: k = k + 1; t = k Ts; y = u_prev - F_m / k_c; vT = v_star Ts; xs = v_star t; "
        "xs_prev = xs - vT",
        "  ph = (2 pi / a) (xs_prev + z[0]); f0 = k_c (u_prev - xs_prev) - F_mean - F_f2 sin(ph); "
        "f1 = -(k_c + (2 pi / a) F_f2 cos(ph)) v_star",
        "  zp[i] = sum_j Phi[i][j] z[j] (in order) + Gamma[i] f0 + Ramp[i] f1",
        "  innov = (y - xs + 0.5 vT) - zp[2] / Ts; z = zp + L innov; xhat = xs + z[0]",
        "  u = law(t, xhat); u_prev = u",
    ],
}


def _plain(obj: Any) -> Any:
    """Python floats/ints/lists only (numpy scalars converted), so ``json`` writes exact reprs."""
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    return obj


def check_document(doc: Any, where: str = "document") -> dict[str, Any]:
    """Check a loaded document's schema and version; return it (``DesignError`` naming ``where``)."""
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
        raise DesignError(where, f"is not a {SCHEMA} document (no 'schema': {SCHEMA!r})")
    if doc.get("schema_version") != SCHEMA_VERSION:
        raise DesignError(where, f"schema_version {doc.get('schema_version')!r} is not supported "
                          f"(this nanofb reads {SCHEMA_VERSION})")
    if doc.get("estimator") not in EXPORTABLE:
        raise DesignError(where, f"unknown estimator {doc.get('estimator')!r}")
    return doc


def linear_part(doc: dict[str, Any]) -> dict[str, Any]:
    """The document with every lattice term removed: ``F_ff = 0`` in the law, ``F_f2 = 0`` in ``kalman``.

    This is the controller that :func:`~nanofb.export.load_statespace` realizes exactly as a linear
    system (the C of this document is its reference arithmetic).
    """
    doc = check_document(doc)
    out = json.loads(json.dumps(doc))
    out["law"]["F_ff"] = 0.0
    out["law"]["feedforward"] = False
    est = out["estimator_parameters"]
    if out["estimator"] == "kalman":
        est["F_f2"] = 0.0
    if out["estimator"] == "paper":
        b, y1, lmin = root_constants(float(out["law"]["K"]), 0.0, float(out["law"]["a"]))
        est["root_b"], est["root_y1"], est["root_lmin"] = float(b), float(y1), float(lmin)
    out["controller"] = f"{doc['controller']} linear part"
    return out
