"""The cost pre-flight against the real run, at the edges of the accepted ranges (issues 20, 22, 23).

For each case: the estimate :func:`nanofb.sim.simulation_cost` (``seconds``), the wall time of the
same :func:`nanofb.sim.simulate` call (forced past the limits, no progress bar, kernels compiled
beforehand), their ratio, and the refinement the kernel made (steps taken over base steps), which
no estimate made before the run knows. The target is a ratio within ``[1/3, 3]``.

On a shared machine the wall time measures the other users as much as the run: the script also
prints the process CPU time over the cores the run could use, ``cpu / min(threads, paths)``, which
is the wall time of the same run on an idle machine when the kernel's threads scale (``cpu ratio``).

Run: ``python benchmarks/bench_preflight.py [--only NAME ...] [--json FILE]``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import replace

os.environ.setdefault("NANOFB_NO_PROGRESS", "1")

import numba  # noqa: E402

from nanofb import PRESETS, load_design  # noqa: E402
from nanofb.sim import simulate, simulation_cost  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
FB = PRESETS["paper-feedback"]
WN = PRESETS["weak-noise"]
QUIET = load_design(os.path.join(HERE, "..", "examples", "weak-noise-quiet-design.toml"))


def _plant(d, **kw):
    return replace(d, plant=replace(d.plant, **kw))


def _ctrl(d, **kw):
    return replace(d, controller=replace(d.controller, **kw))


#: (name, design, simulate keywords): the presets, the validated example, and edge values.
CASES = [
    ("paper-feedback paper (hot tip)", FB, dict(controller="paper", t_end=0.05, n_paths=20)),
    ("paper-feedback linear friction", FB,
     dict(controller="paper", t_end=0.5, n_paths=20, friction="linear")),
    ("paper-feedback noise-free", _plant(FB, D_xi=0.0), dict(controller="paper", t_end=0.5, n_paths=4)),
    ("paper-feedback k_c = 1e6 N/m", _plant(FB, k_c=1e6), dict(controller="paper", t_end=0.002, n_paths=4)),
    ("paper-feedback k_c = 1e-3 N/m", _plant(FB, k_c=1e-3), dict(controller="paper", t_end=0.2, n_paths=4)),
    ("paper-feedback F_f2 = 1e3 nN", _plant(FB, F_f2=1e3), dict(controller="paper", t_end=0.005, n_paths=4)),
    ("paper-feedback python controller", FB,
     dict(controller="paper", t_end=0.05, n_paths=4, controller_impl="python")),
    ("paper-open-loop-stickslip", PRESETS["paper-open-loop-stickslip"],
     dict(controller="open-loop", t_end=0.5, n_paths=4)),
    ("weak-noise paper", WN, dict(controller="paper", t_end=1.0, n_paths=20)),
    ("weak-noise D_xi = 1e-6", _plant(WN, D_xi=1e-6), dict(controller="paper", t_end=0.2, n_paths=4)),
    ("weak-noise Ts = 1e-6 s", _ctrl(WN, Ts=1e-6), dict(controller="paper", t_end=0.02, n_paths=4)),
    ("weak-noise-quiet example (kalman)", QUIET, dict(t_end=0.1, n_paths=8)),
    ("weak-noise-quiet example k_c = 1e6", _plant(QUIET, k_c=1e6), dict(t_end=0.002, n_paths=8)),
]


def measure(name, design, kw) -> dict:
    est = simulation_cost(design, **kw)
    t0, c0 = time.perf_counter(), time.process_time()
    res = simulate(design, **kw, progress=False, force=True)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    idle = cpu / max(1, min(numba.get_num_threads(), kw["n_paths"]))
    steps = float(res.ds["steps"].sum())
    return {"case": name, "estimate_s": est.seconds, "actual_s": wall, "ratio": est.seconds / wall,
            "cpu_per_core_s": idle, "cpu_ratio": est.seconds / idle,
            "refinement": steps / est.base_steps, "dt": est.dt, "status": res.status_counts()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", default=None, help="cases whose name contains one of these")
    ap.add_argument("--json", default=None, help="write the rows to this JSON file")
    args = ap.parse_args(argv)
    simulate(WN, controller="paper", t_end=0.01, n_paths=2, progress=False)  # compile/load the kernels
    simulate(QUIET, t_end=0.001, n_paths=2, progress=False)
    rows = []
    print(f"{'case':40s} {'estimate':>9s} {'wall':>9s} {'ratio':>6s} {'cpu/core':>9s} {'ratio':>6s} "
          f"{'refine':>7s}  status", flush=True)
    for name, design, kw in CASES:
        if args.only and not any(o in name for o in args.only):
            continue
        r = measure(name, design, kw)
        rows.append(r)
        flag = "" if 1 / 3 <= r["cpu_ratio"] <= 3 else "  <-- outside 3x"
        print(f"{name:40s} {r['estimate_s']:9.3g} {r['actual_s']:9.3g} {r['ratio']:6.2f} "
              f"{r['cpu_per_core_s']:9.3g} {r['cpu_ratio']:6.2f} {r['refinement']:7.3g}  {r['status']}{flag}",
              flush=True)
    for key in ("ratio", "cpu_ratio"):
        inside = sum(1 / 3 <= r[key] <= 3 for r in rows)
        print(f"{key}: {inside} of {len(rows)} cases within a factor 3", flush=True)
    if args.json:
        from nanofb._io import atomic_write_text

        atomic_write_text(args.json, json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
