"""``sweep``: one ensemble per grid cell over one or two design keys, resumable, local or on Dask."""

from __future__ import annotations

import contextlib
import json
import math
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from .._config import open_progress_bar
from .._design_file import design_to_toml
from .._params import Design, DesignError
from .._version import __version__
from ..sim import (
    CONTROLLERS,
    FRICTION_LAWS,
    MODELS,
    SCHEMES,
    CompiledController,
    ControllerEntry,
    SimSettings,
)
from ..validate import STICK_SLIP_THRESHOLD
from ._axes import SweepAxis, parse_axis, with_value
from ._cells import failed_record, run_cell
from ._result import SweepResult, sweep_dataset
from ._store import CellStore, fingerprint

__all__ = ["sweep", "plan_cost"]

#: simulate() keywords a sweep fixes itself or that make no sense per cell.
_RESERVED = {"design", "controller", "n_paths", "t_end", "seed", "progress", "first_path", "scheduler",
             "chunk_paths"}
_SIM_OPTIONS = set(SimSettings.KEYWORDS) - _RESERVED
#: Reruns of a cell task that raised (not a design reason: those are recorded, never raised).
RETRIES = 2


def _stderr(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def _axis(value: Any, option: str) -> SweepAxis:
    if isinstance(value, SweepAxis):
        return value
    if isinstance(value, str):
        return parse_axis(value, option=option)
    raise TypeError(f"{option} must be a SweepAxis or 'KEY:MIN:MAX:N', got {type(value).__name__}")


def _controller_name(controller: Any) -> str:
    if isinstance(controller, str):
        if controller not in CONTROLLERS:
            known = ", ".join(CONTROLLERS)
            raise DesignError("controller", f"unknown controller {controller!r}; known: {known}")
        return controller
    if isinstance(controller, ControllerEntry | CompiledController):
        return controller.name
    if callable(controller):
        qual = getattr(controller, "__qualname__", repr(controller))
        return f"{getattr(controller, '__module__', '?')}.{qual}"
    raise TypeError("controller must be a name of nanofb.sim.CONTROLLERS, a ControllerEntry, "
                    "a CompiledController or a controller factory")


def plan_cost(designs: dict[int, Design], n_paths: int, t_end: float,
              options: dict[str, Any]) -> dict[str, Any]:
    """Cost of the cells ``designs``: base steps ``t_end/dt`` per path (refinement adds more) and samples.

    Each cell's step is that of its run (:meth:`nanofb.sim.SimSettings.resolve` with the sweep's
    options, friction law, model and scheme included); a cell whose settings do not resolve is left out
    (it fails with its reason when it runs).
    """
    steps, samples = [], []
    for d in designs.values():
        try:
            s = SimSettings.resolve(d, n_paths=n_paths, t_end=t_end, progress=False, **options)
        except DesignError:
            continue
        steps.append(t_end / s.dt)
        samples.append(t_end / s.Ts)
    if not steps:
        return {"cells": 0, "paths_per_cell": n_paths, "base_steps_per_path": [0, 0], "path_steps": 0,
                "samples_per_cell": [0, 0]}
    return {"cells": len(steps), "paths_per_cell": n_paths,
            "base_steps_per_path": [float(min(steps)), float(max(steps))],
            "path_steps": float(n_paths * sum(steps)),
            "samples_per_cell": [float(min(samples)), float(max(samples))]}


def _cost_line(cost: dict[str, Any], n_cells: int, reused: int) -> str:
    lo, hi = cost["base_steps_per_path"]
    steps = f"{lo:.3g}" if math.isclose(lo, hi) else f"{lo:.3g}-{hi:.3g}"
    text = (f"sweep: {n_cells} cells x {cost['paths_per_cell']} paths x {steps} base steps (t_end/dt); "
            f"to run: {cost['cells']} cells, {cost['path_steps']:.3g} path-steps")
    if reused:
        text += f" ({reused} cells already stored: resuming)"
    return text


def sweep(
    design: Design,
    *,
    x: SweepAxis | str,
    y: SweepAxis | str | None = None,
    controller: str | Callable[..., Any] = "paper",
    n_paths: int = 20,
    t_end: float = 1.0,
    seed: int = 0,
    window: tuple[float, float] | None = None,
    scheduler: Any = None,
    store: Any = None,
    progress: bool = True,
    verbose: bool = False,
    retries: int = RETRIES,
    **options: Any,
) -> SweepResult:
    """One ensemble per cell of a grid over one or two design keys.

    Every cell runs :func:`nanofb.sim.simulate` with the same seed (common random numbers: cells
    differ by the design only) and keeps its metrics (:data:`nanofb.sweep.METRICS`: mean tracking
    error, ``sigma_x`` and their standard errors, the stick-slip index, paths by status, wall time)
    or the design reason it has none.

    Parameters
    ----------
    design : Design
        Base design; each cell replaces the swept keys (:func:`nanofb.sweep.with_value`).
    x, y : SweepAxis or str
        Axes (``y`` optional), or ``"KEY:MIN:MAX:N"`` (linear; see :func:`parse_axis`).
    controller, n_paths, t_end, seed : as for :func:`nanofb.sim.simulate`
        ``n_paths >= 2`` (statistics need two paths).
    window : (float, float) or None
        Stationary window [s] of the metrics; default the second half of the run.
    scheduler : str, distributed.Client or None
        Run the cells as Dask tasks (``local``, ``local:N``, ``tcp://HOST:PORT`` or a Client; see
        :func:`nanofb.sim.simulate`); ``None``: one after another in this process.
    store : path or None
        Folder of the resumable cell store (:class:`nanofb.sweep.CellStore`): each finished cell is
        written there as it finishes, and cells already there with the same settings are reused.
    progress : bool
        One tqdm bar over cells (also off with ``NANOFB_NO_PROGRESS``).
    verbose : bool
        Print the cost estimate, resume state and Dask dashboard to stderr.
    retries : int
        Dask reruns of a cell task that raised (a dead worker's task is rerun by the scheduler).
    **options
        Other keywords of :func:`nanofb.sim.simulate` (``dt``, ``Ts``, ``model``, ``friction``,
        ``scheme``, ``save_every``, ``step``, ``brownian_dt``).

    Returns
    -------
    SweepResult
    """
    if not isinstance(design, Design):
        raise TypeError(f"design must be a Design, got {type(design).__name__}")
    unknown = set(options) - _SIM_OPTIONS
    if unknown:
        raise TypeError(f"sweep() got unexpected keyword arguments {sorted(unknown)}")
    axes = (_axis(x, "x"),) + (() if y is None else (_axis(y, "y"),))
    if len(axes) == 2 and axes[0].field == axes[1].field:
        raise DesignError("y", f"{axes[1].key} sets the same parameter as x ({axes[0].key})")
    name = _controller_name(controller)
    for key, reg in (("model", MODELS), ("friction", FRICTION_LAWS), ("scheme", SCHEMES)):
        if options.get(key) is not None and options[key] not in reg:
            raise DesignError(key, f"unknown {key} {options[key]!r}; known: {', '.join(reg)}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or not 0 <= seed < 2**63:
        raise DesignError("seed", f"must be an integer in [0, 2**63), got {seed!r}")
    if isinstance(n_paths, bool) or not isinstance(n_paths, int | np.integer) or n_paths < 2:
        raise DesignError("n_paths", f"a sweep cell needs an integer >= 2 paths, got {n_paths!r}")
    if isinstance(t_end, bool) or not isinstance(t_end, int | float) or not (
            math.isfinite(t_end) and t_end > 0):
        raise DesignError("t_end", f"must be a positive number of seconds, got {t_end!r}")
    if window is not None:
        window = (float(window[0]), float(window[1]))
        if not 0 <= window[0] < window[1] <= t_end:
            raise DesignError("window", f"need 0 <= T0 < T1 <= t_end = {t_end:g} s, got {window}")
    if scheduler is not None:
        from ..sim.dask_backend import parse_scheduler  # Dask is optional: only with a scheduler

        parse_scheduler(scheduler)
    echo = _stderr if verbose else None

    shape = tuple(len(a.values) for a in reversed(axes))
    n_cells = int(np.prod(shape))
    cells: dict[int, Design] = {}
    bad: dict[int, str] = {}
    for i in range(n_cells):
        idx = np.unravel_index(i, shape)[::-1]  # (ix, iy)
        try:
            d = design
            for a, k in zip(axes, idx, strict=True):
                d = with_value(d, a.key, a.values[k])
            cells[i] = d
        except DesignError as exc:
            bad[i] = str(exc)
    sim_opts = {"controller": controller, "n_paths": int(n_paths), "t_end": float(t_end), "seed": int(seed),
                **options}
    settings = {"design_toml": design_to_toml(design), "design_name": design.name,
                "axes": [a.to_dict() for a in axes], "controller": name, "n_paths": int(n_paths),
                "t_end": float(t_end), "seed": int(seed), "window": list(window) if window else None,
                "options": {k: repr(v) for k, v in sorted(options.items())},
                "nanofb_version": _version()}
    fp = fingerprint(settings)
    cs = CellStore(store, fp, settings) if store is not None else None
    records = cs.load(n_cells) if cs is not None else {}
    reused = len(records)
    todo = [i for i in range(n_cells) if i not in records and i not in bad]
    wall0 = time.perf_counter()
    with contextlib.ExitStack() as stack:
        client = None
        if scheduler is not None and todo:  # connect (exit 2 when unreachable) before any work
            from ..sim.dask_backend import connect  # Dask is optional: only with a scheduler

            client = stack.enter_context(connect(scheduler, echo=echo))
        for i in bad:  # cells whose design is invalid: recorded, never run
            if i not in records:
                records[i] = failed_record(i, fp, bad[i])
                if cs is not None:
                    cs.put(records[i])
        if echo is not None:
            echo(_cost_line(plan_cost({i: cells[i] for i in todo}, int(n_paths), float(t_end), options),
                            n_cells, reused))
        bar = open_progress_bar(total=n_cells, desc=f"sweep {name}", enabled=progress, unit="cell")
        stack.callback(bar.close)
        bar.update(n_cells - len(todo))

        def finish(rec: dict[str, Any]) -> None:
            records[int(rec["index"])] = rec
            if cs is not None:
                cs.put(rec)
            bar.update(1)

        try:
            if client is None:
                for i in todo:
                    finish(run_cell(i, cells[i], sim_opts, window, fp))
            else:
                _run_dask(client, todo, cells, sim_opts, window, fp, retries, finish)
        except Exception as exc:
            if cs is not None:
                exc.add_note(f"nanofb sweep: {len(records)} of {n_cells} cells are stored in {cs.dir}")
            raise
    wall = time.perf_counter() - wall0
    attrs = {"title": f"nanofb sweep of {design.name}", "nanofb_version": settings["nanofb_version"],
             "design_name": design.name, "design_toml": settings["design_toml"], "fingerprint": fp,
             "x_key": axes[0].key, "y_key": axes[1].key if len(axes) == 2 else "",
             "controller": name, "n_paths": int(n_paths), "t_end": float(t_end), "seed": int(seed),
             "window": "second half of the run" if window is None else np.array(window),
             "simulate_options": json.dumps(settings["options"], sort_keys=True),
             "stick_slip_threshold": STICK_SLIP_THRESHOLD,
             "seeding": "every cell uses the same seed (common random numbers)",
             "units_system": "nm, nN, s, kg (1 nN = 1 kg nm/s^2); swept keys in their 'design_file_unit' "
                             "(the same number)",
             "cost": json.dumps(plan_cost(cells, int(n_paths), float(t_end), options))}
    ds = sweep_dataset(axes, records, attrs)
    return SweepResult(ds, cells_run=len(todo), cells_reused=reused, wall_time_s=wall)


def _version() -> str:
    return __version__


def _run_dask(client: Any, todo: list[int], cells: dict[int, Design], sim_opts: dict[str, Any],
              window: Any, fp: str, retries: int, finish: Callable[[dict[str, Any]], None]) -> None:
    """Cells as Dask tasks, one core each; ``finish`` stores each as it completes."""
    import distributed  # Dask is optional: only with a scheduler

    futures = [client.submit(run_cell, i, cells[i], sim_opts, window, fp, 1,
                             key=f"nanofb-sweep-{fp[:12]}-{i:06d}", retries=retries) for i in todo]
    try:
        for fut in distributed.as_completed(futures):
            finish(fut.result())
    except BaseException:
        client.cancel(futures)
        raise
