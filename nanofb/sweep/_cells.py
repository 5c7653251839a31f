"""One sweep cell: an ensemble of one design, reduced to its metrics (a JSON-ready record)."""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Iterator
from typing import Any

import numba

from .._params import Design, DesignError
from ..sim import MIN_STATIONARY_PATHS, REASONS, simulate
from ..validate import STICK_SLIP_THRESHOLD, stick_slip

__all__ = ["METRICS", "STICK_SLIP_FLAGS", "run_cell", "failed_record"]

#: Float metrics of a cell: name -> (unit, description).
METRICS: dict[str, tuple[str, str]] = {
    "mean_error": ("nm", "mean tracking error: ensemble-and-time mean of x - x* over the window"),
    "mean_error_se": ("nm", "standard error of mean_error (spread of the per-path time means)"),
    "sigma_x": ("nm", "stationary standard deviation of x over the window"),
    "sigma_x_se": ("nm", "standard error of sigma_x"),
    "stick_slip_index": ("1", "max windowed velocity of the mean path / v* (nanofb.report.stick_slip); "
                              f"stick-slip when > {STICK_SLIP_THRESHOLD:g}"),
    "stick_slip_noise_floor": ("1", "standard error of the mean path's windowed velocity / v*"),
    "wall_time": ("s", "wall time of the cell's task (simulation and metrics)"),
}
#: Codes of the ``stick_slip`` verdict.
STICK_SLIP_FLAGS = {-2: "not_evaluated", -1: "undecided", 0: "absent", 1: "present"}


@contextlib.contextmanager
def _threads(n: int | None) -> Iterator[None]:
    if n is None:
        yield
        return
    n0 = numba.get_num_threads()
    numba.set_num_threads(n)
    try:
        yield
    finally:
        numba.set_num_threads(n0)


def _blank(index: int, fingerprint: str) -> dict[str, Any]:
    rec: dict[str, Any] = {"index": int(index), "fingerprint": fingerprint, "failure": "",
                           "status": {}, "stick_slip": -2}
    rec.update({name: None for name in METRICS})
    return rec


def failed_record(index: int, fingerprint: str, reason: str, wall_time: float = 0.0) -> dict[str, Any]:
    """Record of a cell that failed for a design reason (no metrics)."""
    rec = _blank(index, fingerprint)
    rec["failure"] = reason
    rec["wall_time"] = float(wall_time)
    return rec


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def run_cell(index: int, design: Design, options: dict[str, Any], window: tuple[float, float] | None,
             fingerprint: str, threads: int | None = None) -> dict[str, Any]:
    """Simulate one cell and reduce it to its record.

    A design problem (a :class:`DesignError` of the simulator, fewer than two paths reaching
    ``t_end``) is a recorded failure, not an exception, so that it is neither retried nor lost.

    Parameters
    ----------
    index : int
        Flat cell index.
    design : Design
        The cell's design.
    options : dict
        Keywords of :func:`nanofb.sim.simulate` (controller, n_paths, t_end, seed, ...).
    window : (float, float) or None
        Stationary window [s]; default the second half of the run.
    fingerprint : str
        Of the sweep's settings, stored in the record.
    threads : int or None
        numba threads for the kernel (1 on a Dask worker: a task is one core).

    Returns
    -------
    dict
        JSON-ready: ``index``, ``fingerprint``, ``failure`` (``""`` when none), ``status``
        (paths per status), every metric of :data:`METRICS` (``None`` when undefined) and the
        ``stick_slip`` code of :data:`STICK_SLIP_FLAGS`.
    """
    t0 = time.perf_counter()
    try:
        with _threads(threads):
            res = simulate(design, **options, progress=False)
    except DesignError as exc:
        return failed_record(index, fingerprint, str(exc), time.perf_counter() - t0)
    rec = _blank(index, fingerprint)
    rec["status"] = res.status_counts()
    n = int(res.ds.sizes["path"])
    if res.n_ok < MIN_STATIONARY_PATHS:
        lost = ", ".join(f"{k} {v}" for k, v in sorted(rec["status"].items()) if k != REASONS[0])
        rec["failure"] = f"{res.n_ok} of {n} paths reached t_end ({lost}): no statistics"
    else:
        st = res.stationary(window)
        rec["mean_error"] = _finite(st["mean_error_nm"])
        rec["mean_error_se"] = _finite(st["mean_error_se_nm"])
        rec["sigma_x"] = _finite(st["sigma_x_nm"])
        rec["sigma_x_se"] = _finite(st["sigma_x_se_nm"])
        try:
            ss = stick_slip(res, design, window=window)
        except ValueError:  # window shorter than the criterion's a/(4 v*): left undefined
            pass
        else:
            rec["stick_slip_index"] = _finite(ss.index)
            rec["stick_slip_noise_floor"] = _finite(ss.noise_floor)
            rec["stick_slip"] = -1 if ss.present is None else int(ss.present)
    rec["wall_time"] = time.perf_counter() - t0
    return rec
