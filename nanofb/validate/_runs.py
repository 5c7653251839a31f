"""The simulation runs of a validation or a reproduction: their settings, and a cache of results."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .._config import progress_enabled
from .._inputs import InputError
from .._params import Design
from ..sim import MIN_STATIONARY_PATHS, RunCost, SimResult, SimSettings, check_cost, simulate, simulation_cost

__all__ = ["RunSettings", "Runner", "output_interval"]


@dataclass(frozen=True)
class RunSettings:
    """Size of the ensembles.

    Parameters
    ----------
    n_paths : int
        Paths per ensemble (the paper averages 20).
    t_end : float
        Duration of each run [s].
    seed : int
        Seed of every ensemble (each run uses ``seed`` with its own path streams).
    save_every : float or None
        Output interval [s]; default a multiple of the controller period
        ``T/100`` close to an eighth of the stick-slip window ``a/(4 v*)``.
    progress : bool
        Show progress bars (also off when ``NANOFB_NO_PROGRESS`` is set).
    scheduler : optional
        A Dask scheduler for the ensembles (``simulate(scheduler=...)``); default local threads.
    force : bool
        Run even when the cost pre-flight finds the runs absurdly long or large
        (:func:`nanofb.sim.check_cost`).

    Raises
    ------
    InputError
        Naming the field (``n_paths``, ``t_end``, ``seed``).
    """

    n_paths: int = 20
    t_end: float = 5.0
    seed: int = 0
    save_every: float | None = None
    progress: bool = True
    force: bool = False
    scheduler: Any = None

    def __post_init__(self) -> None:
        if (isinstance(self.n_paths, bool) or not isinstance(self.n_paths, int)
                or self.n_paths < MIN_STATIONARY_PATHS):
            raise InputError("n_paths", f"need an integer >= {MIN_STATIONARY_PATHS} (the standard error of "
                             f"sigma_x needs {MIN_STATIONARY_PATHS} paths), got {self.n_paths!r}")
        if not self.t_end > 0:
            raise InputError("t_end", f"must be > 0, got {self.t_end!r}")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise InputError("seed", f"must be a non-negative integer, got {self.seed!r}")

    @classmethod
    def for_mode(cls, *, quick: bool, seed: int = 0, progress: bool = True,
                 force: bool = False) -> RunSettings:
        """Default (the paper's 20 paths, 5 s each) or quick (6 paths, 3 s).

        The paper's runs last 20 s; at the converged step of the paper's noise
        level that takes about 10 minutes on 2 cores, so the default stops at
        5 s (60 lattice periods; note the integrator's time constant
        ``(k_c+k_x)/k_I`` = 6 s is longer, so the slow integral mode has not
        settled) and ``--t-end 20`` reproduces the full duration.
        """
        if quick:
            return cls(n_paths=6, t_end=3.0, seed=seed, progress=progress, force=force)
        return cls(seed=seed, progress=progress, force=force)


def output_interval(design: Design, t_end: float) -> float:
    """A multiple of the default controller period ``T/100`` resolving the stick-slip window.

    About an eighth of ``a/(4 v*)`` (a quarter lattice period), and no finer
    than ``t_end / 20000``; the largest such multiple that divides ``t_end``.
    """
    Ts = design.controller.sample_period
    target = max(design.true_plant().a / (32.0 * design.motion.v_star), t_end / 20000.0)
    n_samples = max(1, round(t_end / Ts))
    stride = max(1, int(target // Ts))
    while n_samples % stride:  # the interval must divide t_end
        stride -= 1
    return Ts * stride


class Runner:
    """Runs ensembles with one :class:`RunSettings` and caches them.

    A result is cached under every argument that changes it: the design (its
    values and its name, which the result records), the controller, the number
    of paths, the duration, the seed and the output interval. Asking again with
    the same arguments returns the same result object; any other argument runs
    a new ensemble.
    """

    def __init__(self, settings: RunSettings):
        self.settings = settings
        self._cache: dict[tuple[Any, ...], SimResult] = {}
        self.log: list[dict[str, Any]] = []

    @property
    def progress(self) -> bool:
        """Whether the runs show progress bars (the settings, unless the environment turns them off)."""
        return progress_enabled(self.settings.progress)

    def key(self, design: Design, controller: str, *, n_paths: int | None = None, t_end: float | None = None,
            save_every: float | None = None) -> tuple[Any, ...]:
        """The cache key of a run: every argument, defaults resolved, that changes its result."""
        s = self.settings
        t_end = s.t_end if t_end is None else t_end
        if save_every is None:
            save_every = s.save_every if s.save_every is not None else output_interval(design, t_end)
        n_paths = s.n_paths if n_paths is None else n_paths
        return (design, controller, int(n_paths), float(t_end), int(s.seed), float(save_every))

    def sim_settings(self, design: Design, controller: str, *, n_paths: int | None = None,
                     t_end: float | None = None, save_every: float | None = None) -> SimSettings:
        """The :class:`~nanofb.sim.SimSettings` of :meth:`run` with these arguments (what its cost and
        its run both read)."""
        _, _, n_paths, t_end, seed, save_every = self.key(design, controller, n_paths=n_paths, t_end=t_end,
                                                          save_every=save_every)
        return SimSettings.resolve(design, controller=controller, t_end=t_end, n_paths=n_paths, seed=seed,
                                   save_every=save_every, progress=self.progress, force=self.settings.force,
                                   scheduler=self.settings.scheduler)

    def cost(self, design: Design, controller: str, *, n_paths: int | None = None, t_end: float | None = None,
             save_every: float | None = None) -> RunCost:
        """Estimated cost of :meth:`run` with these arguments (:func:`nanofb.sim.simulation_cost` of its
        :meth:`sim_settings`: the estimate ``simulate`` checks)."""
        return simulation_cost(design, self.sim_settings(design, controller, n_paths=n_paths, t_end=t_end,
                                                         save_every=save_every))

    def preflight(self, label: str, plan: list[tuple[Design, str]]) -> RunCost:
        """Refuse the planned runs together when their cost is absurd (unless ``settings.force``).

        Parameters
        ----------
        label : str
            Names the whole job (``"validate paper-uncertain"``).
        plan : list of (Design, controller)
            The runs about to be made with the settings' sizes.

        Raises
        ------
        CostError
            See :func:`nanofb.sim.check_cost`.
        """
        costs = [self.cost(d, c) for d, c in plan]
        total = sum(costs[1:], costs[0]).relabel(f"{label} ({len(plan)} runs)") if costs else None
        if total is not None:
            check_cost(total, force=self.settings.force, progress=self.progress)
        return total

    def run(
        self,
        design: Design,
        controller: str,
        *,
        n_paths: int | None = None,
        t_end: float | None = None,
        save_every: float | None = None,
    ) -> SimResult:
        """Simulate ``design`` under ``controller`` (cached by :meth:`key`); ``None`` means the settings'."""
        key = self.key(design, controller, n_paths=n_paths, t_end=t_end, save_every=save_every)
        if key in self._cache:
            return self._cache[key]
        settings = self.sim_settings(design, controller, n_paths=n_paths, t_end=t_end, save_every=save_every)
        # a diverging path overflows in the Python estimators (slow path) before the kernel marks it
        # diverged: the divergence is what the run reports (status, no_divergence), not a warning
        with np.errstate(over="ignore", invalid="ignore"):
            res = simulate(design, settings)
        self._cache[key] = res
        self.log.append({"design": design.name, "controller": getattr(controller, "name", controller),
                         **res.summary()})
        return res
