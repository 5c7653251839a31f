"""Region benchmarks (issue 3): prints each time, its target and the ratio.

* nominal region from the closed-form Routh-Hurwitz conditions, 1000 x 1000 (target < 1 s);
* eigenvalue-verified region, 300 x 300, batched numpy eigenvalues of the scaled matrices (target < 2 s),
  beside a Python loop building one ``control.ss`` per point from the same matrices and calling
  ``control.poles`` (ratio printed);
* Floquet region of the paper's uncertain realization, 100 x 100 (target < 60 s).

Run: ``python benchmarks/bench_region.py [--loop-points N]`` (the loop runs on all 90 000 points unless
``--loop-points`` limits it, in which case its time is scaled up and marked as extrapolated).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np


def _timed(fn, repeat: int = 1) -> tuple[float, object]:
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--loop-points", type=int, default=None, help="points for the control.poles loop")
    args = parser.parse_args()
    os.environ.setdefault("NANOFB_NO_PROGRESS", "1")

    import control

    from nanofb import PRESETS
    from nanofb.analysis._floquet import floquet_spectral_radius
    from nanofb.analysis._stability_region import _nominal
    from nanofb.analysis._statespace import graded_scales, scale_matrix
    from nanofb.symbolic import error_system

    d = PRESETS["paper-feedback"]
    v = d.values()
    es = error_system(False)
    error_system(True)  # derive both systems before timing
    rows = []

    # 1. closed form, 1000 x 1000
    X, Y = np.meshgrid(np.linspace(0, 1000, 1000), np.geomspace(1e-2, 1e12, 1000))

    def closed() -> np.ndarray:
        H = es.hurwitz_numeric({**v, "k_x": X, "k_I": Y, "theta": 0.0})
        return np.all(H > 0, axis=-1) & (v["gamma_ft"] > 0)

    closed()
    t, mask = _timed(closed, repeat=3)
    rows.append(("nominal closed form 1000x1000", t, 1.0, f"{mask.mean():.3f} stable"))

    # 2. eigenvalues, 300 x 300, batched vs a python-control loop
    X3, Y3 = np.meshgrid(np.linspace(0, 1000, 300), np.geomspace(1e-2, 1e12, 300))
    grid = {**v, "k_x": X3, "k_I": Y3}
    t_b, (hur, eig, _) = _timed(lambda: _nominal(grid, X3, Y3), repeat=3)
    rows.append(("eigenvalues 300x300, batched", t_b, 2.0, f"agree with Routh: {np.mean(hur == eig):.4f}"))
    n_all = X3.size
    n_loop = n_all if args.loop_points is None else min(args.loop_points, n_all)
    idx = np.linspace(0, n_all - 1, n_loop).astype(int)
    kx, kI = X3.ravel()[idx], Y3.ravel()[idx]

    # the same scaled matrices, one StateSpace and one control.poles call per point
    A = es.A_numeric({**v, "k_x": kx, "k_I": kI, "theta": 0.0})
    As = scale_matrix(A, graded_scales(A))
    B, C, D = np.zeros((4, 1)), np.zeros((1, 4)), np.zeros((1, 1))

    def loop() -> np.ndarray:
        out = np.empty(n_loop)
        for i in range(n_loop):
            out[i] = control.poles(control.ss(As[i], B, C, D)).real.max()
        return out

    t_l, ref = _timed(loop)
    t_l_all = t_l * n_all / n_loop
    same = np.mean((ref < 0) == eig.ravel()[idx])
    note = "" if n_loop == n_all else f" (extrapolated from {n_loop} points)"
    rows.append((f"control.poles loop 300x300{note}", t_l_all, None, f"same verdicts: {same:.4f}"))

    # 3. Floquet, 100 x 100, the paper's uncertain realization
    du = PRESETS["paper-uncertain"]
    Xf, Yf = np.meshgrid(np.linspace(0, 120, 100), np.geomspace(1e-2, 1e12, 100))
    t_f, rad = _timed(lambda: floquet_spectral_radius(du, k_x=Xf, k_I=Yf, n_sub=32, progress=False))
    rows.append(("Floquet 100x100 (cf4, 32 steps)", t_f, 60.0, f"{np.mean(rad < 1):.3f} stable"))

    print(f"{'benchmark':48s} {'time [s]':>9s} {'target':>7s} {'time/target':>11s}  note")
    for name, t, target, note in rows:
        tgt = f"{target:7.1f}" if target else "      -"
        ratio = f"{t / target:11.3f}" if target else "          -"
        print(f"{name:48s} {t:9.3f} {tgt} {ratio}  {note}")
    print(f"batched eigenvalues are {t_l_all / t_b:.0f}x faster than the control.poles loop")


if __name__ == "__main__":
    main()
