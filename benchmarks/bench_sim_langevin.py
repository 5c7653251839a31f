"""Langevin schemes at large gamma*dt, side by side in one run (issue 4). Results: docs/benchmarks.md.

The tip with friction linearized at ``v*`` and ideal feedback without integral
action: ``m dv = (-K x - c v) dt + sigma dW`` with the paper's ``m``,
``K = k_c + k_x = 6 N/m``, ``c = F_f1/v*`` (``gamma = 6.7e9 1/s``,
``omega0 = 3.5e5 1/s``, position relaxation time ``c/K = 0.056 s``).

``law``     for gamma*dt in {1, 1e2, 1e4, 1e6}: ``Var x / exact``, ``Var v / exact``
            and integrated autocorrelation time of ``x`` / exact (``c/K``) of the
            reference schemes of ``nanofb.sim._langevin_ref``, from each scheme's exact
            law (its affine recursion, extracted from its own step: no sampling error),
            or its spectral radius where it is unstable.
``time``    wall time per path-step of the numpy reference schemes (1000 paths) and of the
            kernel (``scheme="exponential"``, ``friction="linear"``, ``ideal`` controller).
``kernel``  Monte Carlo statistics of the kernel against the exact law of the sampled loop
            (zero-order hold at ``Ts = 1.5e-4 s``), with standard errors from the spread of
            the per-path estimates. Positions only where a run covers many relaxation
            times (gamma*dt >= 1e4); the velocity variance at every gamma*dt.

Run: ``python benchmarks/bench_sim_langevin.py [--only law time kernel] [--quick] [--json out.json]``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from dataclasses import replace

os.environ.setdefault("NANOFB_NO_PROGRESS", "1")

import numpy as np  # noqa: E402

from nanofb import PRESETS  # noqa: E402
from nanofb.sim import StepControl, simulate  # noqa: E402
from nanofb.sim._langevin_ref import LANGEVIN_SCHEMES, Oscillator, run_scheme, scheme_law, zoh_loop_law  # noqa: E402

WN = PRESETS["weak-noise"]
DESIGN = replace(WN, plant=replace(WN.plant, F_f2=0.0, D_eta=0.0)).with_gains(k_I=0.0)
OSC = Oscillator.from_design(DESIGN)
TAU = OSC.relaxation_time
GH = (1.0, 1e2, 1e4, 1e6)
TS = 1.5e-4
OUT: dict = {}


def _fmt(x: float) -> str:
    return f"{x:.4g}" if 1e-3 <= abs(x) < 1e4 else f"{x:.2e}"


def law() -> None:
    print("\n## exact law of each scheme: Var x / exact, Var v / exact, tau_int / exact")
    print("| scheme | " + " | ".join(f"gamma h = {g:g}" for g in GH) + " |")
    print("|---|" + "---|" * len(GH))
    rows = {}
    for name in LANGEVIN_SCHEMES:
        cells = []
        for gh in GH:
            L = scheme_law(name, OSC, gh / OSC.gamma)
            if L.stable:
                r = (float(L.P[0, 0]), float(L.P[1, 1]), L.tau_int() / TAU)
                cells.append(" / ".join(_fmt(v) for v in r))
            else:
                r = ("unstable", L.spectral_radius)
                cells.append(f"unstable (rho = {_fmt(L.spectral_radius)})")
            rows[f"{name}@{gh:g}"] = r
        print(f"| {name} | " + " | ".join(cells) + " |")
    print(f"(h omega0 = 2, the Verlet-type stability limit, is gamma h = {2 * OSC.gamma / OSC.omega0:.3g})")
    OUT["law"] = rows


def _kernel(gh: float, n_paths: int, n_samples: int, every: int, *, controller: str = "ideal", seed: int = 3):
    """Kernel run at gamma h = gh: ``Ts = TS`` for gh >= 1e4, else ``Ts = 100 dt``."""
    dt = gh / OSC.gamma
    n_sub = max(1, min(100, round(TS / dt)))
    dt = TS / n_sub if n_sub * dt > 0.5 * TS else dt
    Ts = n_sub * dt
    res = simulate(DESIGN, controller=controller, friction="linear", t_end=n_samples * Ts, n_paths=n_paths,
                   seed=seed, Ts=Ts, dt=dt, save_every=every * Ts, progress=False,
                   step=StepControl(max_level=0))
    return res, res.ds.attrs["wall_time_s"] / int(res.ds.steps.values.sum())


def timing(quick: bool) -> None:
    print("\n## wall time per path-step [ns]")
    n_steps = 500 if quick else 2000
    print("| scheme | " + " | ".join(f"gamma h = {g:g}" for g in GH) + " |")
    print("|---|" + "---|" * len(GH))
    rows = {}
    for name in LANGEVIN_SCHEMES:
        cells = []
        for gh in GH:
            t0 = time.perf_counter()
            run_scheme(name, OSC, gh / OSC.gamma, n_steps=n_steps, n_paths=1000, seed=1, every=n_steps)
            w = (time.perf_counter() - t0) / (n_steps * 1000)
            rows[f"{name}@{gh:g}"] = w
            cells.append(f"{w * 1e9:.0f}")
        print(f"| numpy {name} (1000 paths) | " + " | ".join(cells) + " |")
    _kernel(1e6, 2, 10, 1, controller="open-loop")  # compile / load the cache
    cells = []
    for gh in GH:
        n_sub = max(1, min(100, round(TS / (gh / OSC.gamma))))
        _, w = _kernel(gh, 100, 50000 // n_sub, 10000 // n_sub, controller="open-loop")  # 5e4 steps per path
        rows[f"kernel@{gh:g}"] = w
        cells.append(f"{w * 1e9:.0f}")
    print("| kernel exponential (100 paths, 2 threads, open loop) | " + " | ".join(cells) + " |")
    OUT["time_s_per_path_step"] = rows


def _per_path(a: np.ndarray) -> tuple[float, float]:
    return float(a.mean()), float(a.std(ddof=1) / math.sqrt(len(a)))


def kernel(quick: bool) -> None:
    print("\n## kernel exponential (Monte Carlo) / exact law of the sampled loop, +- standard error")
    law_zoh = zoh_loop_law(replace(OSC, K=DESIGN.plant.k_c), DESIGN.controller.k_x, TS)
    print(f"(the hold changes Var x by {law_zoh.P[0, 0] - 1:+.2e} against the continuous loop)")
    print("| gamma h | paths x window | Var x / exact | Var v / exact | C_x(c/K) / exact | wall |")
    print("|---|---|---|---|---|---|")
    rows = {}
    every = 37  # 0.1 relaxation times
    for gh in reversed(GH):
        t0 = time.perf_counter()
        if gh >= 1e4:
            P = (60 if quick else 200) if gh > 1e4 else (20 if quick else 100)
            res, _ = _kernel(gh, P, every * (70 if quick else 130), every)
            sel = res.ds.time.values >= 0.2
        else:  # positions relax in 3.7e6 (gamma h = 1e2) or 3.7e8 steps: the velocity only
            P = 200
            res, _ = _kernel(gh, P, 200, 1)  # 2e4 steps, outputs every 100 steps
            sel = res.ds.time.values >= 0.05 * res.ds.time.values[-1]
        wall = time.perf_counter() - t0
        n = P
        V = res.ds.v.values[:, sel]
        V = (V - V.mean(axis=0)) * math.sqrt(n / (n - 1))
        vv = _per_path((V**2).mean(axis=1) / OSC.var_v)
        row = {"paths": P, "window_s": float(res.ds.time.values[sel][-1] - res.ds.time.values[sel][0]),
               "var_v": vv, "wall_s": wall}
        cells = ["n/a", f"{vv[0]:.4f} +- {vv[1]:.4f}", "n/a"]
        if gh >= 1e4:
            e = res.ds.x.values[:, sel] - res.ds.x_star.values[sel]
            X = (e - e.mean(axis=0)) * math.sqrt(n / (n - 1))
            vx = _per_path((X**2).mean(axis=1) / OSC.var_x)
            k = 10  # 10 outputs = 370 Ts = 1.0 relaxation time
            c = _per_path((X[:, :-k] * X[:, k:]).mean(axis=1) / OSC.var_x)
            vx_ex = law_zoh.P[0, 0]
            c_ex = law_zoh.autocorrelation([every * k])[0]
            row.update(var_x=(vx[0] / vx_ex, vx[1] / vx_ex), c_tau=(c[0] / c_ex, c[1] / c_ex))
            cells = [f"{vx[0] / vx_ex:.3f} +- {vx[1] / vx_ex:.3f}", cells[1],
                     f"{c[0] / c_ex:.3f} +- {c[1] / c_ex:.3f}"]
        rows[f"{gh:g}"] = row
        print(f"| {gh:g} | {P} x {row['window_s']:.3g} s | " + " | ".join(cells) + f" | {wall:.1f} s |")
    OUT["kernel"] = rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", default=["law", "time", "kernel"])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", default=None, help="write all results to this file")
    a = ap.parse_args()
    print(f"gamma = {OSC.gamma:.3g} 1/s, omega0 = {OSC.omega0:.3g} 1/s, c/K = {TAU:.3g} s")
    if "law" in a.only:
        law()
    if "time" in a.only:
        timing(a.quick)
    if "kernel" in a.only:
        kernel(a.quick)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(OUT, f, indent=1, default=str)


if __name__ == "__main__":
    main()
