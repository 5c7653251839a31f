"""Pole map of the linearized error system: nominal poles and frozen-time loci over the lattice phase.

The raw matrix mixes a velocity pole near ``-F_f1/(m v*)`` (-6.7e9 /s for the
paper) with integrator poles of order -0.1 /s; eigenvalues are taken of the
graded similarity of :mod:`nanofb.analysis` (``graded_scales``,
``scale_matrix``), which is exact in floating point and leaves the eigenvalues
unchanged, so every pole keeps its relative accuracy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .._params import Design
from ..analysis import scaled_eigvals
from ..html import result_html
from ..plot import PlotHandle
from ..symbolic import error_system

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = ["PoleMap", "pole_map"]


@dataclass(frozen=True)
class PoleMap:
    """Poles of one design (see :func:`pole_map`).

    Attributes
    ----------
    design : str
        Design name.
    nominal : ndarray
        ``(4,)`` complex poles [1/s] of the nominal error system, sorted by real part.
        They do not depend on the lattice phase.
    theta : ndarray or None
        ``(n,)`` controller phases [rad] of the frozen-time loci.
    frozen : ndarray or None
        ``(n, 4)`` poles of the design's signed uncertain plant frozen at each
        phase (``theta_p = theta + Dphi``); ``None`` without uncertainty.
    """

    _repr_html_ = result_html  # Jupyter: a table of the fields

    design: str
    nominal: np.ndarray
    theta: np.ndarray | None = None
    frozen: np.ndarray | None = None

    @property
    def max_real(self) -> float:
        """Largest real part [1/s] over the nominal poles and every frozen phase."""
        m = float(self.nominal.real.max())
        if self.frozen is not None:
            m = max(m, float(self.frozen.real.max()))
        return m

    @property
    def stable(self) -> bool:
        """Nominal poles, and every frozen-time pole when given, in the open left half-plane."""
        return self.max_real < 0

    @property
    def slowest(self) -> complex:
        """Nominal pole with the largest real part (it sets the settling time)."""
        return complex(self.nominal[np.argmax(self.nominal.real)])

    @property
    def all_poles(self) -> np.ndarray:
        """Nominal and (if any) frozen-time poles, flattened."""
        return self.nominal if self.frozen is None else np.concatenate([self.nominal, self.frozen.ravel()])

    def span(self) -> tuple[int, int]:
        """Decade exponents ``(lo, hi)`` that hold every pole modulus: ``10**lo <= |s| < 10**hi``."""
        mags = np.abs(self.all_poles)
        mags = mags[mags > 0]
        if not mags.size:
            return 0, 1
        return math.floor(math.log10(mags.min())), math.ceil(math.log10(mags.max())) + 1

    def title(self) -> str:
        """Axes title: the slowest nominal pole and the overall verdict."""
        slow = self.slowest
        verdict = "all stable" if self.stable else "UNSTABLE"
        return f"poles shown {verdict}; slowest nominal {slow.real:.3g}{slow.imag:+.3g}j /s"

    def plot(self, ax: Axes | None = None, *, span: tuple[int, int] | None = None) -> Any:
        """Poles in the complex plane on symmetric-log axes; returns a :class:`~nanofb.plot.PlotHandle`.

        Parameters
        ----------
        ax : matplotlib Axes, optional
        span : (int, int), optional
            Decade exponents of the axes (default :meth:`span`): linear within
            ``10**lo``, logarithmic out to ``+-10**hi``. The right half-plane
            (unstable) is shaded.

        Returns
        -------
        PlotHandle
            Layers ``"nominal"``, ``"frozen"`` (loci over the phase, with an
            uncertainty), ``"axis"`` (the stability boundary) and ``"title"``.
        """
        if ax is None:
            import matplotlib.pyplot as plt  # matplotlib is slow to import: only when drawing

            fig, ax = plt.subplots(figsize=(5.5, 4.2))
        else:
            fig = ax.figure
        h = PlotHandle(fig, ax)
        lo, hi = self.span() if span is None else span
        lin, big = 10.0**lo, 10.0**hi
        ax.axvspan(0.0, big, color="#fce8e6", lw=0, label="unstable half-plane")
        if self.frozen is not None:
            fr = self.frozen
            h.add("frozen", ax.plot(fr.real.ravel(), fr.imag.ravel(), ".", ms=3, color="tab:orange",
                                    label="uncertain plant, frozen phase"))
        color = "tab:green" if self.nominal.real.max() < 0 else "tab:red"
        h.add("nominal", ax.plot(self.nominal.real, self.nominal.imag, "x", ms=9, mew=2, color=color,
                                 ls="", label="nominal poles"))
        h.add("axis", ax.axvline(0.0, color="k", lw=1.0))
        ax.axhline(0.0, color="0.8", lw=0.8)
        ax.set_xscale("symlog", linthresh=lin)
        ax.set_yscale("symlog", linthresh=lin)
        step = max(1, math.ceil((hi - lo) / 4))
        decades = [10.0**k for k in range(hi, lo, -step)][::-1]  # none at 10**lo: it would crowd 0
        ticks = [-d for d in reversed(decades)] + [0.0] + decades
        labels = [f"{'-' if t < 0 else ''}1e{round(math.log10(abs(t)))}" if t else "0" for t in ticks]
        ax.set_xticks(ticks, labels, fontsize=7)
        ax.set_yticks(ticks, labels, fontsize=7)
        ax.minorticks_off()
        ax.set_xlim(-big, big)
        ax.set_ylim(-big, big)
        ax.set_xlabel("Re s [1/s] (symlog)")
        ax.set_ylabel("Im s [1/s] (symlog)")
        h.add("title", ax.set_title(self.title(), fontsize=10))
        ax.legend(fontsize=7, loc="upper left")
        ax.grid(alpha=0.3)
        return h


def _eig(A: np.ndarray, scale_from: np.ndarray) -> np.ndarray:
    ev = scaled_eigvals(A, scale_from)
    order = np.lexsort((ev.imag, ev.real), axis=-1)
    return np.take_along_axis(ev, order, axis=-1)


def pole_map(design: Design, *, n_theta: int = 48) -> PoleMap:
    """Poles of the linearized closed-loop error system of ``design``.

    Parameters
    ----------
    design : Design
    n_theta : int, optional
        Phases in ``[0, 2 pi)`` for the frozen-time loci of the uncertain plant
        (used only when the design has an uncertainty section; default 48).

    Returns
    -------
    PoleMap

    Examples
    --------
    >>> from nanofb import PRESETS
    >>> pole_map(PRESETS["paper-feedback"]).stable
    True
    """
    if not isinstance(design, Design):
        raise TypeError(f"design must be a Design, got {type(design).__name__}")
    if isinstance(n_theta, bool) or not isinstance(n_theta, int) or n_theta < 1:
        raise ValueError(f"n_theta must be a positive integer, got {n_theta!r}")
    values = design.values()
    nominal_A = error_system(False).A_numeric({**values, "theta": 0.0, "theta_p": 0.0})
    nominal = _eig(nominal_A, nominal_A)
    if design.uncertainty is None:
        return PoleMap(design.name, nominal)
    theta = np.linspace(0.0, 2.0 * math.pi, n_theta, endpoint=False)
    A = error_system(True).A_numeric({**values, "theta": theta, "theta_p": theta + values["Dphi"]})
    frozen = _eig(A, np.broadcast_to(nominal_A, A.shape))
    return PoleMap(design.name, nominal, theta, frozen)
