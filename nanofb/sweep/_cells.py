"""One sweep cell: an ensemble of one design, reduced to its metrics (a JSON-ready record).

A record read back from the cell store is trusted only after :func:`verify_record`: its
checksum (:func:`record_checksum`, a SHA-256 over the record's content, which holds the
fingerprint of the sweep's settings) and the schema of its values -- exactly the keys
:func:`run_cell` writes, each of its type, the metrics finite (or ``None``), standard errors,
``sigma_x`` and wall time not negative, the status counts known statuses summing to the
sweep's ``n_paths``, and a failure consistent with them.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import time
from collections.abc import Iterator
from typing import Any

import numba

from .._params import Design, DesignError
from ..sim import MIN_STATIONARY_PATHS, REASONS, simulate
from ..validate import STICK_SLIP_THRESHOLD, stick_slip

__all__ = ["METRICS", "STICK_SLIP_FLAGS", "run_cell", "failed_record", "record_checksum", "verify_record"]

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


#: Keys of every record :func:`run_cell` and :func:`failed_record` return.
RECORD_KEYS = frozenset({"index", "fingerprint", "failure", "status", "stick_slip", *METRICS})
#: Metrics that cannot be negative.
_NON_NEGATIVE = ("mean_error_se", "sigma_x", "sigma_x_se", "stick_slip_noise_floor", "wall_time")


def record_checksum(record: dict[str, Any]) -> str:
    """SHA-256 of the canonical JSON of ``record`` without its ``checksum`` key.

    The record holds the sweep's fingerprint, so the checksum covers the cell's
    values and the settings they were computed under.

    Raises
    ------
    ValueError
        A value JSON cannot hold exactly (NaN, infinity).
    """
    body = {k: v for k, v in record.items() if k != "checksum"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def verify_record(record: Any, index: int, fingerprint: str, n_paths: int) -> str:
    """Why a stored record cannot be used, or ``""`` when it can (see the module notes).

    Parameters
    ----------
    record : object
        As parsed from the cell's JSON file.
    index : int
        The cell the file belongs to.
    fingerprint : str
        Of the sweep's settings.
    n_paths : int
        Paths per cell of the sweep.

    Returns
    -------
    str
        One short reason (empty: the record is sound).
    """
    if not isinstance(record, dict):
        return "not a JSON object"
    if record.get("fingerprint") != fingerprint:
        return "written by a sweep with other settings"
    if record.get("index") != index or not _is_int(record.get("index")):
        return f"holds cell {record.get('index')!r}, not {index}"
    keys = set(record) - {"checksum"}
    if keys != RECORD_KEYS:
        missing, extra = sorted(RECORD_KEYS - keys), sorted(keys - RECORD_KEYS)
        return "keys differ: " + "; ".join(p for p in (f"missing {', '.join(missing)}" if missing else "",
                                                       f"unknown {', '.join(extra)}" if extra else "") if p)
    try:
        checksum = record_checksum(record)
    except ValueError:
        return "holds a NaN or infinite value"
    if record.get("checksum") != checksum:
        return "checksum does not match its content (edited or damaged)"
    for name in METRICS:
        value = record[name]
        if value is None:
            continue
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            return f"{name} is {value!r}, not a finite number"
        if name in _NON_NEGATIVE and value < 0:
            return f"{name} is negative ({value!r})"
    failure, status, flag = record["failure"], record["status"], record["stick_slip"]
    if not isinstance(failure, str):
        return "failure is not text"
    if not _is_int(flag) or flag not in STICK_SLIP_FLAGS:
        return f"stick_slip is {flag!r}, not one of {sorted(STICK_SLIP_FLAGS)}"
    if not isinstance(status, dict) or not all(k in REASONS.values() and _is_int(v) and v >= 0
                                               for k, v in status.items()):
        return "status is not a count of paths per known status"
    if status and sum(status.values()) != n_paths:
        return f"status counts sum to {sum(status.values())}, not the sweep's {n_paths} paths"
    if not failure:
        if status.get(REASONS[0], 0) < MIN_STATIONARY_PATHS:
            return "no failure recorded but too few paths reached t_end"
    elif flag != -2 or any(record[name] is not None for name in METRICS if name != "wall_time"):
        return "a failed cell holds metrics"
    return ""
