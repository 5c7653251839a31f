"""The sampled loop when the plant settles within one sample: the hot-tip limit.

The paper's analysis is in continuous time and assumes the friction is linear about ``v*``: the
tip then relaxes towards its spring anchor with the time constant ``(F_f1/v*)/k_c`` (0.33 s for
the paper), far slower than a sample, and a sampled controller behaves like the continuous one.
With the paper's thermal noise the velocity is not in that range (``weak_noise_velocity`` fails
by 3e7): the tip is hot (``|v| ~ 5e6 nm/s``), friction acts like a Coulomb force whose mean
response to a mean velocity is tiny, and the tip settles onto its anchor within ~1e-5 s, far
faster than ``Ts = 1e-3 s``. The sampled loop is then a map from sample to sample.

For an estimator that passes the measured position through (``ideal``: ``xhat = x``; ``analysis``
after its transient), with the paper's law ``u_k = x*_k + (F_mean + F_f2 sin(2 pi xhat_k/a) -
k_x e_k - k_I q_k)/k_c`` and the trapezoidal integral ``q_k = q_{k-1} + Ts (e_{k-1} + e_k)/2``,
the settled plant ``x_{k+1} = u_k - F_hot/k_c + w_k`` gives, with ``g = k_x/k_c``,
``h = k_I/k_c`` and ``r_k = q_{k-1} + Ts e_{k-1}/2``::

    e_{k+1} = -(g + h Ts/2) e_k - h r_k + c + w_k,    r_{k+1} = r_k + Ts e_k,

where ``c`` collects the constant feed-forward terms and ``w_k`` the settling noise together with
the lattice feed-forward ``F_f2 sin(2 pi x_k/a)/k_c``, bounded and nearly white for a hot tip that
crosses many lattice periods per sample. Characteristic polynomial
``z^2 + (g - 1 + h Ts/2) z + h Ts/2 - g``: for ``h Ts << 1`` the
eigenvalues are ``~ -g`` and ``~ 1 - h Ts/(1 + g)``, so the loop diverges, growing by ``k_x/k_c``
per sample, as soon as ``k_x > k_c`` (paper: 5). The force-based ``paper`` estimator is not
covered: its ``xhat`` comes from the filtered force, which the settled tip holds at ``F_hot``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .._params import Design, resolve_Ts
from ..estimators import settled_map
from ..html import result_html
from ..plot import PlotHandle

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = ["SettledLoopMap", "settled_loop_map"]


@dataclass(frozen=True)
class SettledLoopMap:
    """Sample-to-sample map of the tracking error when the plant settles within a sample.

    Attributes
    ----------
    matrix : ndarray
        ``(1, 1)`` (``k_I = 0``: state ``e``) or ``(2, 2)`` (state ``(e, r)``) map.
    noise_input : ndarray
        Column through which the settling noise ``w_k`` enters.
    eigenvalues : ndarray
    spectral_radius : float
        Largest ``|z|``; the error grows by this factor per sample when > 1.
    Ts : float
        Sample period [s].
    design_name : str
    """

    _repr_html_ = result_html  # Jupyter: a table of the fields

    matrix: np.ndarray
    noise_input: np.ndarray
    eigenvalues: np.ndarray
    spectral_radius: float
    Ts: float
    design_name: str

    @property
    def stable(self) -> bool:
        """``spectral_radius < 1``."""
        return bool(self.spectral_radius < 1.0)

    def error_variance_gain(self) -> float:
        """Stationary ``Var(e_k) / Var(w_k)`` (discrete Lyapunov); ``inf`` if unstable."""
        if not self.stable:
            return float("inf")
        import control  # python-control takes ~2 s to import: only here

        B = self.noise_input.reshape(-1, 1)
        P = control.dlyap(self.matrix, B @ B.T)
        return float(P[0, 0])

    def plot(self, ax: Axes | None = None) -> PlotHandle:
        """Eigenvalues against the unit circle; returns a :class:`~nanofb.plot.PlotHandle`.

        Layers ``"unit_circle"`` and ``"eigenvalues"``.
        """
        import matplotlib.pyplot as plt  # matplotlib is slow to import: only when drawing

        if ax is None:
            _, ax = plt.subplots(figsize=(4.2, 4.2))
        handle = PlotHandle(ax.figure, ax)
        phi = np.linspace(0.0, 2.0 * np.pi, 361)
        handle.add("unit_circle", ax.plot(np.cos(phi), np.sin(phi), color="0.6", lw=1, label="|z| = 1"))
        z = self.eigenvalues
        color = "C3" if not self.stable else "C0"
        label = f"settled-loop eigenvalues (radius {self.spectral_radius:.3g})"
        handle.add("eigenvalues", ax.plot(z.real, z.imag, "x", ms=9, mew=2, color=color, label=label))
        lim = max(1.2, 1.1 * self.spectral_radius)
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_aspect("equal")
        ax.set_xlabel("Re z")
        ax.set_ylabel("Im z")
        ax.set_title(f"{self.design_name}: sampled loop, settled plant, Ts = {self.Ts:g} s")
        ax.legend(loc="lower left", fontsize=8)
        return handle


def settled_loop_map(design: Design, *, Ts: float | None = None) -> SettledLoopMap:
    """The sampled loop of a position-passing estimator with a plant that settles within a sample.

    Valid in the hot-tip regime (strong thermal noise, see the module docstring), where the
    simulator confirms it (``tests/test_sim_sampled_data.py``): growth by ``k_x/k_c`` per sample,
    and the ratio of stationary error variances of two stable gains.

    Parameters
    ----------
    design : Design
        Nominal gains and ``k_c`` (the controller's values) are used.
    Ts : float or None
        Sample period [s]; default ``design.controller.sample_period``.

    Returns
    -------
    SettledLoopMap
    """
    Ts = resolve_Ts(design, Ts)
    if not Ts > 0:
        raise ValueError(f"Ts must be > 0, got {Ts}")
    A, B = settled_map(design, Ts)
    eig = np.linalg.eigvals(A)
    return SettledLoopMap(
        matrix=A, noise_input=B, eigenvalues=eig, spectral_radius=float(np.max(np.abs(eig))),
        Ts=Ts, design_name=design.name,
    )
