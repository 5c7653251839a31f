"""The linear part of an exported controller as a python-control discrete ``StateSpace``.

The linear part is the exported law with every lattice term removed (the law's feed-forward
``F_ff sin(2 pi xhat/a)`` and, for ``kalman``, the filter's known lattice input), i.e. the
controller of a design with ``controller.feedforward = false`` on a lattice of amplitude 0. It is
affine in the measured force and the reference (the mean friction ``F_mean`` and the ramp's
``v* Ts`` enter as constants), so its state carries a constant ``one`` (``A`` entry 1, initial
value 1) and the system is exactly linear: inputs ``F_m`` [nN] and ``x_star`` [nm] at sample
``k``, output ``u`` [nm], ``dt = Ts``. State, before sample ``k``: ``u_prev`` [nm], ``q``
[nm s], ``e_prev`` [nm], the estimator's states, ``one``. For the ``paper`` window the
measurement history ``F_hist[j] = F_m,k-j`` (``j = 1 .. N-1``) replaces the ring buffer (the
same sum, computed directly).
"""

from __future__ import annotations

import json
import os
from typing import Any

import numpy as np

from .._params import DesignError
from ._document import check_document

__all__ = ["linear_matrices", "load_statespace"]


def linear_matrices(doc: dict[str, Any]) -> dict[str, Any]:
    """``A, B, C, D``, state names, initial state ``x0`` and command ``u0`` of the linear part.

    Parameters
    ----------
    doc : dict
        A ``nanofb.controller`` document (:func:`~nanofb.export.controller_document`).

    Returns
    -------
    dict
        ``A (n, n)``, ``B (n, 2)``, ``C (1, n)``, ``D (1, 2)``, ``states`` (names), ``x0`` (the
        state when the first measurement arrives), ``u0`` (the command held before it), ``Ts``.
    """
    doc = check_document(doc)
    law, est, base = doc["law"], doc["estimator_parameters"], doc["estimator"]
    kc, kx, kI, Fmean, Ts, K = (float(law[k]) for k in ("k_c", "k_x", "k_I", "F_mean", "Ts", "K"))
    xhat0 = float(doc["initial"]["xhat0"])
    if base in ("paper", "paper-zoh"):
        N = int(est["N"])
        extra = [f"F_hist[{j}]" for j in range(1, N)]
    elif base == "direct":
        extra = ["d"] if float(est["beta"]) != 0.0 else []
    else:
        extra = ["z_e", "z_w", "z_s", "z_d"][:int(est["n"])]
    states = ["u_prev", "q", "e_prev", *extra, "one"]
    nz = len(states)
    width = nz + 2

    def var(i: int) -> np.ndarray:
        r = np.zeros(width)
        r[i] = 1.0
        return r

    U, Q, EP, ONE, F, XS = var(0), var(1), var(2), var(nz - 1), var(nz), var(nz + 1)
    X = [var(3 + i) for i in range(len(extra))]
    y = U - F / kc
    new_extra: list[np.ndarray] = []
    u0 = (Fmean - kx * xhat0) / kc  # law_start without the lattice term
    init_extra: list[float] = []
    if base in ("paper", "paper-zoh"):
        p = [float(v) for v in est["powers"]]
        Fhat = float(est["gain"]) * (F + sum((p[j] * X[j - 1] for j in range(1, N)), np.zeros(width)))
        if base == "paper":
            rhs = K * XS + Fmean * ONE - kI * (Q + 0.5 * Ts * EP) - Fhat
            xhat = rhs / K
        else:
            xhat = U - Fhat / kc
        new_extra = [F] + X[:-1]
        init_extra = [kc * (u0 - xhat0)] * (N - 1)
    elif base == "direct":
        beta = float(est["beta"])
        if beta == 0.0:
            xhat = y
        else:
            d = beta * X[0] + (1.0 - beta) * (y - XS)
            new_extra, xhat = [d], XS + d
            init_extra = [xhat0]
    else:
        n = int(est["n"])
        Phi, Gam, Ramp, L = (np.asarray(est[k], dtype=float) for k in ("Phi", "Gamma", "Ramp", "L"))
        kkc, kFm, kvs, kTs = (float(est[k]) for k in ("k_c", "F_mean", "v_star", "Ts"))
        vT = kvs * kTs
        xs_prev = XS - vT * ONE
        f0 = kkc * (U - xs_prev) - kFm * ONE
        f1 = -kkc * kvs * ONE
        zp = [sum((Phi[i, j] * X[j] for j in range(n)), np.zeros(width)) + Gam[i] * f0 + Ramp[i] * f1
              for i in range(n)]
        innov = (y - XS + 0.5 * vT * ONE) - zp[2] / kTs
        new_extra = [zp[i] + L[i] * innov for i in range(n)]
        xhat = XS + new_extra[0]
        init_extra = [xhat0] + [0.0] * (n - 1)
    e = xhat - XS
    q = Q + 0.5 * Ts * (EP + e)
    u = XS + (Fmean * ONE - kx * e - kI * q) / kc
    rows = np.array([u, q, e, *new_extra, ONE])
    x0 = np.array([u0, 0.0, xhat0, *init_extra, 1.0])
    return {"A": rows[:, :nz], "B": rows[:, nz:], "C": u[None, :nz], "D": u[None, nz:], "states": states,
            "x0": x0, "u0": u0, "Ts": float(doc["sample_period"]["value"])}


def load_statespace(path: str | os.PathLike[str], *, initial: bool = False):
    """Load an exported controller (JSON) as a python-control discrete ``StateSpace`` (its linear part).

    Parameters
    ----------
    path : str or path-like
        A file written by ``nanofb export --format json`` (or ``python-control``).
    initial : bool
        Also return the initial state and command.

    Returns
    -------
    control.StateSpace or tuple
        ``StateSpace(A, B, C, D, dt=Ts)`` with inputs ``F_m`` [nN], ``x_star`` [nm], output ``u``
        [nm] (see the module docstring); with ``initial=True``, ``(sys, x0, u0)``: the state when
        the first measurement arrives and the command held before it. ``simulate(controller=
        nanofb.sim.statespace_controller(sys, x0=x0, u0=u0))`` runs it.

    Raises
    ------
    DesignError
        The file is not valid JSON or not a ``nanofb.controller`` document of a known version.
    """
    import control  # heavy (1.5 s): only when a system is asked for

    where = os.fspath(path)
    try:
        with open(where, encoding="utf-8") as fh:
            doc = json.load(fh)
    except json.JSONDecodeError as exc:
        raise DesignError(where, f"is not JSON ({exc.msg}, line {exc.lineno})") from None
    except OSError as exc:
        raise DesignError(where, f"cannot be read ({exc.strerror or exc})") from None
    m = linear_matrices(check_document(doc, where))
    sys_ = control.ss(m["A"], m["B"], m["C"], m["D"], m["Ts"], inputs=["F_m", "x_star"], outputs=["u"],
                      states=m["states"], name=f"{doc['estimator']}_linear")
    return (sys_, m["x0"], m["u0"]) if initial else sys_
