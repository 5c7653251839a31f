"""Monte Carlo cross-check of the exact robust set: eigenvalues of sampled frozen systems."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._params import Design
from ..html import result_html
from ..symbolic import box_half_widths, error_system, resolve_phase
from ._statespace import scaled_eigvals

__all__ = ["MonteCarloRobust", "monte_carlo_robust"]


@dataclass(frozen=True)
class MonteCarloRobust:
    """Monte Carlo check of robust stability: eigenvalues of sampled frozen systems.

    Attributes
    ----------
    max_real : ndarray
        Largest eigenvalue real part over the samples [1/s], batch shape of the gains.
    stable : ndarray
        ``max_real < 0``.
    n_samples : int
    seed : int
    phase : str
    """

    _repr_html_ = result_html  # Jupyter: a table of the fields

    max_real: np.ndarray
    stable: np.ndarray
    n_samples: int
    seed: int
    phase: str


def monte_carlo_robust(
    design: Design, *, n_samples: int = 500, seed: int = 0, phase: str = "auto", **gains: Any
) -> MonteCarloRobust:
    """Sample the box and the phases uniformly; eigenvalues of the scaled frozen matrices.

    Parameters
    ----------
    design : Design
        With an uncertainty section.
    n_samples : int, optional
    seed : int, optional
    phase : {"auto", "locked", "independent"}, optional
    **gains : array_like
        ``k_x``, ``k_I``, ``T``, ``gamma_ft`` overrides (broadcast together).

    Returns
    -------
    MonteCarloRobust
    """
    if design.uncertainty is None:
        raise ValueError("monte_carlo_robust needs a design with an uncertainty section")
    phase = resolve_phase(design, phase)
    rng = np.random.default_rng(seed)
    half = box_half_widths(design)
    values = design.values()
    values.update({k: np.asarray(v, dtype=float) for k, v in gains.items()})
    batch = np.broadcast_shapes(*(np.shape(values[k]) for k in ("k_x", "k_I", "T", "gamma_ft")))
    n = int(np.prod(batch, dtype=int))
    g = {k: np.broadcast_to(values[k], batch).reshape(-1, 1) for k in ("k_x", "k_I", "T", "gamma_ft")}
    samples = {k: rng.uniform(-h, h, n_samples) for k, h in half.items()}
    theta = rng.uniform(0.0, 2 * math.pi, n_samples)
    if phase == "locked":
        theta_p = theta + samples["Dphi"]
    else:
        theta_p = rng.uniform(0.0, 2 * math.pi, n_samples)
    es_u, es_n = error_system(True), error_system(False)
    out = np.empty(n)
    step = max(1, 200_000 // n_samples)
    for start in range(0, n, step):
        sl = slice(start, min(n, start + step))
        vals = {**values, **{k: v[sl] for k, v in g.items()}, **samples, "theta": theta, "theta_p": theta_p}
        A = es_u.A_numeric(vals)
        ev = scaled_eigvals(A, es_n.A_numeric({**vals, "theta": 0.0}))
        out[sl] = ev.real.max(axis=(-1, -2))
    out = out.reshape(batch)
    return MonteCarloRobust(out, out < 0, n_samples, seed, phase)
