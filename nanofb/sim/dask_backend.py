"""Ensembles on Dask: the paths split into chunks that run as ``distributed`` tasks.

Imported only when a scheduler is asked for (``simulate(..., scheduler=...)``, ``nanofb simulate
--scheduler``, ``nanofb sweep --scheduler``); Dask is the optional extra ``nanofb[dask]``. A public
module of :mod:`nanofb.sim` (not re-exported, since importing it imports ``distributed``), so that
:mod:`nanofb.sweep` and :mod:`nanofb.cli` import it by name, inside the functions that need it.

The cost pre-flight (with its pilot run, which measures the step refinement) is made once, in
the caller, for the largest chunk, before any task is submitted (``preflight``); each task calls
the in-process run without it (``run``, :func:`nanofb.sim._ensemble.simulate_chunk`) with
``first_path``: the
counter-based random numbers are keyed by the global path index, so the merged ensemble is bit
for bit the one-process run, whatever the chunk size or the number of workers. What travels to a
worker is the :class:`~nanofb.Design` (a frozen dataclass) and the keyword arguments, serialized by
``distributed`` (pickle, for task transport only); what comes back is each chunk's
:class:`xarray.Dataset`. No cache or output file is ever a pickle.
"""

from __future__ import annotations

import contextlib
import importlib.util
import logging
import math
import os
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import numba
import numpy as np
import xarray as xr

try:  # the point of this module; an optional dependency
    import distributed
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise ImportError("a Dask scheduler needs dask[distributed]: pip install 'nanofb[dask]'") from exc

from .._config import open_progress_bar
from .._params import DesignError
from ._result import SimResult

__all__ = ["CONNECT_TIMEOUT_S", "WORKERS_TIMEOUT_S", "RETRIES", "SCHEMES", "parse_scheduler", "connect",
           "simulate_distributed", "worker_threads", "one_thread"]

#: Seconds to wait for a scheduler at an address before giving up.
CONNECT_TIMEOUT_S = 5.0
#: Seconds to wait for the first worker of a scheduler that has none before giving up.
WORKERS_TIMEOUT_S = 30.0
#: Address schemes of a scheduler another process can reach (``inproc://`` lives inside one process).
SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")
_OVERSUBSCRIBE = ":oversubscribe"
#: Reruns of a task that raised (a worker that dies is rerun by the scheduler anyway, up to
#: ``distributed.scheduler.allowed-failures`` times).
RETRIES = 2

_SPEC_HELP = "local, local:N, a scheduler address such as tcp://HOST:8786, or a distributed.Client"


def _cores() -> int:
    return os.cpu_count() or 1


def parse_scheduler(scheduler: Any) -> tuple[str, Any]:
    """Check a scheduler spec without connecting.

    Returns ``("client", client)``, ``("local", n_workers or None)`` or ``("address", text)``.

    ``local:N`` with N above this machine's cores is refused (``local:999`` once started 96
    processes, 2.5 GB, in a minute) unless written ``local:N:oversubscribe``. An address needs a
    scheme of :data:`SCHEMES` and a host: ``http://`` (a dashboard), ``inproc://`` (one process
    only) and unknown schemes are refused.

    Raises
    ------
    DesignError
        Key ``scheduler``, for a spec of none of these forms.
    """
    if isinstance(scheduler, distributed.Client):
        return "client", scheduler
    if not isinstance(scheduler, str):
        raise DesignError("scheduler", f"expected {_SPEC_HELP}; got {type(scheduler).__name__}")
    text = scheduler.strip()
    if text == "local":
        return "local", None
    if text.startswith("local:"):
        over = text.endswith(_OVERSUBSCRIBE)
        n = text[6:len(text) - len(_OVERSUBSCRIBE)] if over else text[6:]
        if not n.isdigit() or int(n) < 1 or len(n) > 6:
            raise DesignError("scheduler", f"local:N needs a positive integer N, got {scheduler!r}")
        if int(n) > _cores() and not over:
            raise DesignError("scheduler", f"local:{int(n)} starts {int(n)} worker processes on a machine "
                              f"with {_cores()} cores; write local:{int(n)}{_OVERSUBSCRIBE} to start "
                              "them anyway")
        return "local", int(n)
    if "://" in text:
        scheme, rest = text.split("://", 1)
        if scheme.lower() in ("http", "https"):
            raise DesignError("scheduler", f"{scheduler!r} is a web address (the dashboard?); a scheduler "
                              "listens at tcp://HOST:PORT (default port 8786)")
        if scheme == "inproc":
            raise DesignError("scheduler", f"{scheduler!r}: an inproc:// scheduler lives inside one Python "
                              "process; pass its distributed.Client, or use tcp://HOST:PORT")
        if scheme not in SCHEMES:
            raise DesignError("scheduler", f"unknown address scheme {scheme!r} in {scheduler!r}; known: "
                              f"{', '.join(s + '://' for s in SCHEMES)}")
        host = rest.rsplit(":", 1)[0] if ":" in rest else rest
        if not host or any(c.isspace() or c in "/?#@" for c in rest):
            raise DesignError("scheduler", f"{scheduler!r} names no host (expected {scheme}://HOST:PORT)")
        return "address", text
    raise DesignError("scheduler", f"expected {_SPEC_HELP}; got {scheduler!r}")


def _dashboard_address() -> str:
    """``:8787`` when that port is free, else any free port (no warning about a busy port)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind(("127.0.0.1", 8787))
        except OSError:
            return ":0"
    return ":8787"


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    """Worker processes started here inherit an ignored SIGINT: a Ctrl-C reaches the whole process
    group, and the workers must leave it to this process (they end when it closes them or dies)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def _stderr(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


@contextlib.contextmanager
def connect(scheduler: Any, *, echo: Callable[[str], None] | None = _stderr) -> Iterator[distributed.Client]:
    """A client for ``scheduler`` (see :func:`parse_scheduler`), closed on exit unless it was given.

    ``local`` / ``local:N`` start a :class:`distributed.LocalCluster` of N worker processes (default
    one per core) with one thread each, and ``echo`` its dashboard address; an address connects to a
    running scheduler within :data:`CONNECT_TIMEOUT_S`.

    Raises
    ------
    DesignError
        Key ``scheduler``: a bad spec or an unreachable scheduler.
    """
    kind, arg = parse_scheduler(scheduler)
    if kind == "client":
        yield arg
        return
    if kind == "local":
        n = arg or os.cpu_count() or 1
        with _sigint_ignored():
            cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                               dashboard_address=_dashboard_address(),
                                               silence_logs=logging.ERROR)
        try:
            if echo is not None:
                link = cluster.dashboard_link
                note = "" if importlib.util.find_spec("bokeh") else " (serving it needs bokeh>=3.1)"
                echo(f"dask: local cluster of {n} worker processes at {cluster.scheduler_address}; "
                     f"dashboard {link}{note}")
            with distributed.Client(cluster) as client:
                yield client
        finally:
            cluster.close()
        return
    try:
        client = distributed.Client(arg, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as exc:
        raise DesignError("scheduler", f"cannot connect to {arg} ({' '.join(str(exc).split())})") from None
    try:
        try:
            client.wait_for_workers(1, timeout=WORKERS_TIMEOUT_S)
        except (TimeoutError, OSError) as exc:  # distributed raises TimeoutError (asyncio's on 3.11)
            raise DesignError("scheduler", f"the scheduler at {arg} has no workers: none joined within "
                              f"{WORKERS_TIMEOUT_S:g} s (start one: dask worker {arg})") from exc
        yield client
    finally:
        client.close()


def worker_threads(client: distributed.Client) -> int:
    """Total worker threads of the cluster (at least 1)."""
    return max(1, sum(int(n) for n in client.nthreads().values()))


@contextlib.contextmanager
def one_thread() -> Iterator[None]:
    """Run the numba kernels of this thread on one core: on a worker, a task is one core."""
    n0 = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        yield
    finally:
        numba.set_num_threads(n0)


def run_chunk(run: Callable[..., SimResult], design: Any, options: dict[str, Any], first_path: int,
              n_paths: int) -> xr.Dataset:
    """Task body: paths ``first_path .. first_path + n_paths - 1`` of the ensemble, by ``run``."""
    with one_thread():
        res = run(design, **options, n_paths=n_paths, first_path=first_path, progress=False)
    return res.ds


def _chunks(first: int, n_paths: int, size: int) -> list[tuple[int, int]]:
    return [(first + s, min(size, n_paths - s)) for s in range(0, n_paths, size)]


def merge_chunks(parts: list[xr.Dataset], *, first_path: int, wall_time_s: float) -> xr.Dataset:
    """Concatenate chunk datasets along ``path``: per-path data and diagnostics in path order,
    the run settings of the first chunk, and the whole run's ``n_paths``, ``first_path`` and wall time.

    The step choice's estimates add up over the chunks: ``dt_est_path_steps`` is the whole run's, and
    ``dt_est_cost_s`` the estimated CPU time of all chunks (each on one thread)."""
    ds = xr.concat(parts, dim="path", data_vars="minimal", coords="minimal", compat="equals",
                   join="exact", combine_attrs="override")
    for name in ds.data_vars:
        if "path" in ds[name].dims and ds[name].dtype.kind == "U":
            ds[name] = ds[name].astype(np.result_type(*(p[name].dtype for p in parts)))
    ds.attrs = {**parts[0].attrs, "n_paths": int(ds.sizes["path"]), "first_path": int(first_path),
                "wall_time_s": float(wall_time_s)}
    for key in ("dt_est_path_steps", "dt_est_cost_s"):
        if key in ds.attrs:
            ds.attrs[key] = float(sum(p.attrs[key] for p in parts))
    return ds


def simulate_distributed(design: Any, *, scheduler: Any, run: Callable[..., SimResult],
                         preflight: Callable[[int], None] | None = None, chunk_paths: int | None = None,
                         n_paths: int = 20, first_path: int = 0, progress: bool = True,
                         **options: Any) -> SimResult:
    """:func:`~nanofb.sim.simulate` with the paths split into chunks run as Dask tasks.

    Parameters
    ----------
    design : Design
    scheduler : str or distributed.Client
        See :func:`connect`.
    run : callable
        The in-process simulator each task calls: ``simulate``'s chunk body, without the pre-flight
        (``simulate`` passes it, so that this module does not import the simulator); or
        :func:`nanofb.sim.simulate` itself, when each chunk is to make its own pre-flight.
    preflight : callable or None
        Called once, in this process, with the paths of the largest chunk, before any task is
        submitted (the cost check and its pilot run); it raises to refuse the run.
    chunk_paths : int or None
        Paths per task; default ``ceil(n_paths / worker threads)``, one chunk per core.
    n_paths, first_path, progress, **options
        As for :func:`~nanofb.sim.simulate` (``progress``: one bar over paths, on this machine).

    Returns
    -------
    SimResult
        Bit-identical to ``simulate(design, n_paths=n_paths, first_path=first_path, **options)``,
        except ``wall_time_s`` (the whole distributed run's).
    """
    for key, val, low in (("n_paths", n_paths, 1), ("first_path", first_path, 0),
                          ("chunk_paths", 1 if chunk_paths is None else chunk_paths, 1)):
        if isinstance(val, bool) or not isinstance(val, int | np.integer) or val < low:
            raise DesignError(key, f"must be an integer >= {low}, got {val!r}")
    n_paths, first_path = int(n_paths), int(first_path)
    ctrl = options.get("controller", "paper")
    name = ctrl if isinstance(ctrl, str) else getattr(ctrl, "__name__", type(ctrl).__name__)
    with connect(scheduler) as client:
        size = int(chunk_paths) if chunk_paths is not None else math.ceil(n_paths / worker_threads(client))
        wall0 = time.perf_counter()
        if preflight is not None:
            preflight(min(size, n_paths))
        futures = {client.submit(run_chunk, run, design, options, f, n, pure=False, retries=RETRIES): f
                   for f, n in _chunks(first_path, n_paths, size)}
        bar = open_progress_bar(total=n_paths, desc=f"simulate {name} on dask", enabled=progress, unit="path")
        parts: dict[int, xr.Dataset] = {}
        try:
            for fut in distributed.as_completed(list(futures)):
                ds = fut.result()  # a chunk's DesignError is raised here
                parts[futures[fut]] = ds
                bar.update(ds.sizes["path"])
        except BaseException:
            client.cancel(list(futures))
            raise
        finally:
            bar.close()
        wall = time.perf_counter() - wall0
    return SimResult(merge_chunks([parts[f] for f in sorted(parts)], first_path=first_path, wall_time_s=wall))
