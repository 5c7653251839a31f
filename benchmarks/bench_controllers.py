"""Controllers in the kernel against the Python slow path, side by side in one run (issue 10 A).

Sections (``--only`` selects some):

``cost``        per-sample controller cost per path: each built-in's compiled ``step`` (``direct``
                and ``kalman`` also with a low-pass, ``tau = 1 ms``, and a disturbance state) called in
                a compiled loop (through a first-class function value, as the kernel calls it;
                ``paper-zoh`` is left out: its loop diverges),
                against its Python reference ``SampledController.sample`` on 20 paths. Both are fed
                the same synthetic measurements (a hot tip: ``x = v* t + 37 nm N(0,1)``,
                ``F_m = k_c (u_prev - x) + eta``), so the loop's root search works as in a run.
``experiment``  the paper experiment: 20 paths x 0.1 s, paper noise, ``paper`` controller, the
                same base step ``dt = 1e-6 s`` at every ``Ts`` (1e-3 ... 1e-6 s), against the plant
                alone (``open-loop``) and a null controller (``u = v* t_k`` held, compiled: the
                driver's own per-sample cost), best of ``--repeat`` interleaved rounds; and the
                Python slow path (once).

Run: ``flock /tmp/nanofb-bench.lock python benchmarks/bench_controllers.py [--only cost] [--quick]``.
Results go to docs/benchmarks.md ("Controllers in the kernel").
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time

os.environ.setdefault("NANOFB_NO_PROGRESS", "1")

import numba  # noqa: E402
import numpy as np  # noqa: E402
from numba import njit, types  # noqa: E402

from nanofb import PRESETS  # noqa: E402
from nanofb.sim import CONTROLLERS, CompiledController, Measurement, controller_factory, simulate  # noqa: E402
from nanofb.sim._kcontrol import STEP_TYPE  # noqa: E402

PN = PRESETS["paper-feedback"]
OUT: dict = {}


@njit(types.float64(STEP_TYPE, types.float64[::1], types.float64[::1], types.float64, types.float64,
                   types.float64[:, ::1], types.float64, types.float64))
def _drive_step(step, state, params, u0, Ts, z, kc, sig_eta):
    """Call ``step`` for ``z.size`` samples on the synthetic hot-tip measurements."""
    u = u0
    acc = 0.0
    for i in range(z.shape[0]):
        k = i + 1
        t = k * Ts
        x = 3.0 * t + 37.0 * z[i, 0]
        u, xhat = step(k, t, kc * (u - x) + sig_eta * z[i, 1], x, u, state, params)
        acc += xhat
    return acc


def _best(fn, repeat: int, clock=time.perf_counter) -> float:
    best = math.inf
    for _ in range(repeat):
        t0 = clock()
        fn()
        best = min(best, clock() - t0)
    return best


def _null_setup(design, *, Ts):
    return np.array([design.motion.v_star]), 0


@njit(cache=True)
def _null_init(x0, state, params):
    return 0.0, math.nan


@njit(cache=True)
def _null_step(k, t, F_m, x, u_prev, state, params):
    return params[0] * t, math.nan


NULL = CompiledController(setup=_null_setup, init=_null_init, step=_null_step, name="null (u = v* t_k held)")


def cost(quick: bool, repeat: int) -> None:
    Ts, P = 1e-5, 20
    n = 2000 if quick else 20000
    kc, sig_eta = PN.plant.k_c, math.sqrt(PN.plant.D_eta / Ts)
    rng = np.random.default_rng(0)
    rows = []
    print(f"\nper-sample controller cost per path (CPU time), Ts = {Ts:g} s, synthetic hot-tip measurements")
    print(f"{'controller':12} {'compiled ns':>12} {'Python ns':>10} {'Python/compiled':>16}")
    entries = {**{k: CONTROLLERS[k] for k in ("paper", "analysis", "ideal", "direct")},
               "direct(tau)": controller_factory("direct", tau=1e-3),
               "kalman": CONTROLLERS["kalman"], "kalman(dist)": controller_factory("kalman", disturbance=1.0),
               "null": None}  # paper-zoh: its loop diverges, nothing to time
    for name, entry in entries.items():
        cc = NULL if entry is None else entry.compiled
        cc.compile()
        params, n_state = cc.make(PN, Ts=Ts) if entry is None else entry.compiled_setup(PN, Ts=Ts)
        z = rng.standard_normal((n, 2))

        def compiled(cc=cc, params=params, n_state=n_state, z=z):
            for _ in range(P):
                state = np.zeros(n_state)
                u0, _ = cc.init(0.0, state, params)
                _drive_step(cc.step, state, params, u0, Ts, z, kc, sig_eta)

        t_c = _best(compiled, repeat, time.process_time) / (P * n)  # one thread: CPU time, robust to load

        if name == "null":  # the harness and the function-pointer call alone
            rows.append({"controller": name, "compiled_ns": t_c * 1e9})
            print(f"{'null':12} {t_c * 1e9:12.0f} {'-':>10} {'-':>16}   (u = v* t_k: harness and call)")
            continue
        n_py = max(200, n // 10)  # the Python reference on the first n_py samples

        def python(entry=entry, z=z[:n_py]):
            ctrl = entry.python_controller(PN, Ts=Ts, n_paths=P)
            u = ctrl.start(np.zeros(P))
            for i in range(z.shape[0]):
                k = i + 1
                x = np.full(P, 3.0 * k * Ts + 37.0 * z[i, 0])
                u = ctrl.sample(Measurement(k, k * Ts, kc * (u - x) + sig_eta * z[i, 1], x))

        python(z=z[:5])  # compile what the reference calls (nearest_roots)
        t_p = _best(python, max(1, repeat // 2), time.process_time) / (P * n_py)
        rows.append({"controller": name, "compiled_ns": t_c * 1e9, "python_ns": t_p * 1e9,
                     "ratio": t_p / t_c})
        print(f"{name:12} {t_c * 1e9:12.0f} {t_p * 1e9:10.0f} {t_p / t_c:16.0f}")
    OUT["cost"] = {"Ts": Ts, "paths_python": P, "rows": rows}


def experiment(quick: bool, repeat: int) -> None:
    T, P, dt = (0.02 if quick else 0.1), 20, 1e-6
    kw = dict(t_end=T, n_paths=P, dt=dt, seed=1, save_every=1e-3, progress=False)
    for c in ("paper", "open-loop", NULL):  # load the kernels
        simulate(PN, controller=c, **{**kw, "t_end": 2e-3, "Ts": 1e-3})
    simulate(PN, controller="paper", controller_impl="python", **{**kw, "t_end": 2e-3, "Ts": 1e-3})
    TS = (1e-3, 1e-4, 1e-5, 1e-6)
    ctrls = {"open-loop": "open-loop", "null": NULL, "paper": "paper"}
    # rounds over every (Ts, controller): a burst of load on the shared machine hits all cases alike
    # (wall, CPU seconds of this process, all threads: the CPU time is what the run costs, and on a
    # shared machine it varies far less than the wall time)
    best = {(Ts, c): math.inf for Ts in TS for c in ctrls}
    cpu = dict(best)
    for _ in range(repeat):
        for Ts in TS:
            for name, c in ctrls.items():
                t0, c0 = time.perf_counter(), time.process_time()
                simulate(PN, controller=c, Ts=Ts, **kw)
                best[Ts, name] = min(best[Ts, name], time.perf_counter() - t0)
                cpu[Ts, name] = min(cpu[Ts, name], time.process_time() - c0)
    rows = []
    print(f"\npaper experiment: {P} paths x {T:g} s, paper noise, dt = {dt:g} s, "
          f"{numba.get_num_threads()} threads, best of {repeat} rounds")
    head = ("Ts [s]", "open-loop", "null", "paper", "paper/1e-3", "paper/open", "Python", "Python/paper",
            "state MB")
    print("{:>8} {:>10} {:>8} {:>8} {:>11} {:>11} {:>8} {:>13} {:>9}".format(*head))
    for Ts in TS:
        run = {name: best[Ts, name] for name in ctrls}
        py_T = T if Ts >= 1e-5 or not quick else T / 10  # the Python slow path (once), scaled from py_T
        py = _best(lambda Ts=Ts, py_T=py_T: simulate(PN, controller="paper", controller_impl="python", Ts=Ts,
                                                     **{**kw, "t_end": py_T}), 1) * (T / py_T)
        state_mb = P * CONTROLLERS["paper"].compiled.make(PN, Ts=Ts)[1] * 8 / 1e6  # the window's ring buffers
        row = {"Ts": Ts, **run, "python": py, "paper_over_1e-3": run["paper"] / best[TS[0], "paper"],
               "paper_over_open": run["paper"] / run["open-loop"], "python_over_paper": py / run["paper"],
               "state_MB": state_mb}
        rows.append(row)
        print(f"{Ts:8.0e} {run['open-loop']:10.2f} {run['null']:8.2f} {run['paper']:8.2f} "
              f"{row['paper_over_1e-3']:11.2f} {row['paper_over_open']:11.2f} {py:8.1f} "
              f"{row['python_over_paper']:13.1f} {state_mb:9.1f}")
    print(f"CPU seconds (all threads), best of {repeat}:")
    print("{:>8} {:>10} {:>8} {:>8} {:>11} {:>11}".format(*head[:6]))
    for row in rows:
        Ts = row["Ts"]
        c = {name: cpu[Ts, name] for name in ctrls}
        row["cpu"] = c
        row["cpu_paper_over_1e-3"] = c["paper"] / cpu[TS[0], "paper"]
        row["cpu_paper_over_open"] = c["paper"] / c["open-loop"]
        print(f"{Ts:8.0e} {c['open-loop']:10.2f} {c['null']:8.2f} {c['paper']:8.2f} "
              f"{row['cpu_paper_over_1e-3']:11.2f} {row['cpu_paper_over_open']:11.2f}")
    OUT["experiment"] = {"t_end": T, "paths": P, "dt": dt, "threads": numba.get_num_threads(), "rows": rows,
                         "targets": {"Ts=1e-5 / Ts=1e-3": "<= 1.3", "Ts=1e-6 / Ts=1e-3": "<= 2"}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", choices=["cost", "experiment"], default=["cost", "experiment"])
    ap.add_argument("--quick", action="store_true", help="shorter runs (a smoke test, not for the docs)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", metavar="FILE", help="also write the results as JSON")
    args = ap.parse_args()
    print(f"numba {numba.__version__}, {numba.get_num_threads()} threads, "
          f"load average {os.getloadavg()[0]:.1f}")
    if "cost" in args.only:
        cost(args.quick, args.repeat)
    if "experiment" in args.only:
        experiment(args.quick, args.repeat)
    if args.json:
        tmp = args.json + ".tmp"
        with open(tmp, "w") as f:
            json.dump(OUT, f, indent=1)
        os.replace(tmp, args.json)


if __name__ == "__main__":
    main()
