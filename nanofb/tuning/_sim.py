"""Simulations behind the tuner: a short deterministic run and a small noisy ensemble."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from .._params import Design, DesignError
from ..html import result_html
from ..plot import PlotHandle
from ..sim import simulate

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from ..sim import SimResult

__all__ = ["ShortSim", "short_sim", "noisy_ensemble", "deterministic"]


def deterministic(design: Design, *, offset: float = 0.0) -> Design:
    """``design`` without thermal and measurement noise, started ``offset`` [nm] off ``x*(0)``."""
    plant = design.plant.noise_free()
    initial = replace(design.initial, x0=design.initial.x0 + float(offset))
    return replace(design, plant=plant, initial=initial)


@dataclass(frozen=True)
class ShortSim:
    """A single noise-free path (see :func:`short_sim`).

    Attributes
    ----------
    result : SimResult
        The simulator's result (one path).
    offset : float
        Initial displacement from ``x*(0)`` [nm].
    controller : str
    """

    _repr_html_ = result_html  # Jupyter: a table of the fields

    result: SimResult
    offset: float
    controller: str

    @property
    def time(self) -> np.ndarray:
        """Output times [s]."""
        return self.result.ds["time"].values

    @property
    def error(self) -> np.ndarray:
        """Tracking error ``x - x*`` [nm] of the path (NaN after a failure)."""
        ds = self.result.ds
        return ds["x"].values[0] - ds["x_star"].values

    @property
    def ok(self) -> bool:
        """The path reached ``t_end``."""
        return bool(self.result.success)

    @property
    def status(self) -> str:
        """The path's status (``"ok"`` or the failure reason)."""
        return str(self.result.ds["status"].values[0])

    def plot(self, ax: Axes | None = None) -> Any:
        """Tracking error against time; returns a :class:`~nanofb.plot.PlotHandle` (layer ``"error"``)."""
        if ax is None:
            import matplotlib.pyplot as plt  # matplotlib is slow to import: only when drawing

            fig, ax = plt.subplots(figsize=(5.5, 3.2))
        else:
            fig = ax.figure
        h = PlotHandle(fig, ax)
        h.add("error", ax.plot(self.time, self.error, color="tab:blue", lw=1.2, label="x - x*"))
        ax.axhline(0.0, color="0.5", lw=0.8)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("tracking error x - x* [nm]")
        state = "" if self.ok else f" - path stopped: {self.status}"
        ax.set_title(f"noise-free run, {self.controller} controller, start {self.offset:.3g} nm off{state}",
                     fontsize=9)
        ax.grid(alpha=0.3)
        return h


def short_sim(
    design: Design,
    *,
    t_end: float = 1.0,
    controller: str | None = None,
    offset: float | None = None,
    Ts: float | None = None,
    dt: float | None = None,
    friction: str | None = None,
    model: str = "inertial",
) -> ShortSim:
    """Short noise-free run of the nonlinear plant under the sampled-data controller.

    The thermal and measurement noise are switched off (``D_xi = D_eta = 0``),
    so the run is deterministic, and the tip starts ``offset`` off the desired
    position so that the transient shows what the gains do.

    Parameters
    ----------
    design : Design
        The tuned design (its true plant is integrated when it has an uncertainty).
    t_end : float, optional
        Duration [s] (default 1 s, a multiple of the controller period).
    controller : str, optional
        A key of :data:`nanofb.sim.CONTROLLERS` (default the design's own
        ``controller.estimator``, the one ``nanofb validate`` runs).
    offset : float, optional
        Initial displacement [nm] added to ``design.initial.x0`` (default ``a/4``).
    Ts, dt : float, optional
        Controller period and base step [s] (simulator defaults ``T/100``, ``Ts/10``).
    friction, model : str, optional
        Passed to :func:`nanofb.sim.simulate` (``friction`` default the design's ``[plant] friction``).

    Returns
    -------
    ShortSim

    Raises
    ------
    DesignError
        For an unusable setting (the simulator's message).
    """
    if not isinstance(design, Design):
        raise TypeError(f"design must be a Design, got {type(design).__name__}")
    off = design.plant.a / 4.0 if offset is None else float(offset)
    if not np.isfinite(off):
        raise DesignError("offset", f"must be finite, got {offset!r}")
    det = deterministic(design, offset=off)
    controller = design.controller.estimator if controller is None else controller
    res = simulate(det, controller=controller, t_end=t_end, n_paths=1, seed=0, Ts=Ts, dt=dt,
                   friction=friction, model=model, progress=False)
    return ShortSim(res, off, controller)


def noisy_ensemble(
    design: Design,
    *,
    n_paths: int = 8,
    t_end: float = 1.0,
    seed: int = 0,
    controller: str | None = None,
    progress: bool = True,
) -> SimResult:
    """A small seeded ensemble with the design's own noise (the tuner's button).

    Parameters
    ----------
    design : Design
    n_paths : int, optional
    t_end : float, optional
        Duration [s].
    seed : int, optional
    controller : str, optional
        A key of :data:`nanofb.sim.CONTROLLERS` (default the design's ``controller.estimator``).
    progress : bool, optional
        tqdm progress bar (also off when ``NANOFB_NO_PROGRESS`` is set).

    Returns
    -------
    SimResult
    """
    controller = design.controller.estimator if controller is None else controller
    return simulate(design, controller=controller, t_end=t_end, n_paths=n_paths, seed=seed,
                    progress=progress)
