"""A Dask ``simulate``: the cost pre-flight's pilot once in the caller against once per chunk.

``paper-feedback`` (``Ts/dt = 1024``: every chunk is costly enough to be piloted), ``paper``
controller, ``--paths`` paths in ``--chunks`` chunks on a ``LocalCluster`` of 2 worker processes
(one thread each, warmed up: imports and numba caches loaded; this process too, since the
pilot now runs here). Alternating, ``--repeat`` times each, in one run:

* before: every chunk makes its own pre-flight, pilot included (``simulate_distributed`` with
  ``run=simulate`` and no ``preflight``: what ``simulate(scheduler=...)`` did);
* after: ``simulate(..., scheduler=client)``, one pre-flight here before the chunks are submitted.

Prints the best wall time of each, the ratio before / after, the pilot runs counted (here and on
the workers, ``nanofb.sim._ensemble.PILOT_RUNS``) and whether the two ensembles are bit-identical.

Run: ``flock /tmp/nanofb-bench.lock python benchmarks/bench_dask_pilot.py [--paths 8 --chunks 8]``.
"""

from __future__ import annotations

import argparse
import logging
import os
import time

os.environ.setdefault("NANOFB_NO_PROGRESS", "1")

import distributed  # noqa: E402
import numpy as np  # noqa: E402

from nanofb import PRESETS  # noqa: E402
from nanofb.sim import _ensemble, simulate  # noqa: E402
from nanofb.sim.dask_backend import simulate_distributed  # noqa: E402

PN = PRESETS["paper-feedback"]


def _warm() -> int:
    """Import the simulator and load the kernels of the run and of its pilot (open loop)."""
    simulate(PN, controller="paper", t_end=1e-3, n_paths=2, progress=False)
    simulate(PN, controller="open-loop", t_end=1e-3, n_paths=2, progress=False)
    return os.getpid()


def _pilots(client: distributed.Client) -> int:
    """Pilot runs so far, in this process and on every worker."""
    return _ensemble.PILOT_RUNS + sum(client.run(lambda: _ensemble.PILOT_RUNS).values())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--paths", type=int, default=8)
    ap.add_argument("--chunks", type=int, default=8)
    ap.add_argument("--t-end", type=float, default=0.1)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    kw = dict(controller="paper", t_end=args.t_end, n_paths=args.paths, seed=0, progress=False)
    chunk = -(-args.paths // args.chunks)
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=":0", silence_logs=logging.ERROR)
    runs = {"before": lambda c: simulate_distributed(PN, scheduler=c, run=simulate, chunk_paths=chunk, **kw),
            "after": lambda c: simulate(PN, **kw, scheduler=c, chunk_paths=chunk)}
    best = dict.fromkeys(runs, float("inf"))
    pilots, out = dict.fromkeys(runs, 0), {}
    with cluster, distributed.Client(cluster) as client:
        _warm()
        client.run(_warm)
        for _ in range(args.repeat):
            for name, fn in runs.items():
                p0, t0 = _pilots(client), time.perf_counter()
                out[name] = fn(client)
                best[name] = min(best[name], time.perf_counter() - t0)
                pilots[name] = _pilots(client) - p0
    same = all(np.array_equal(out["before"].ds[v].values, out["after"].ds[v].values, equal_nan=True)
               for v in ("x", "v", "u", "steps"))
    print(f"paper-feedback, paper, {args.paths} paths x {args.t_end:g} s in {-(-args.paths // chunk)} chunks "
          f"of {chunk}, 2 worker processes, best of {args.repeat}")
    for name in runs:
        print(f"{name:<7} {best[name]:7.3f} s wall   pilot runs per call: {pilots[name]}")
    print(f"ratio before / after: {best['before'] / best['after']:.2f}   bit-identical: {same}")


if __name__ == "__main__":
    main()
