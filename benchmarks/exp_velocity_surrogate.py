"""Can a Markov velocity surrogate replace the resolved tip at D_xi = 1e-4 (issue 15)? Measured: no.

The stick-slip plant at ``D_xi = 1e-4 nN^2 s`` is the one point of the issue-15 grid where the step
choice misses its cost target: the velocity decorrelates in ``tau_v = 2.6e-7 s`` while the tip
relaxes in its lattice well in ``6.1e-7 s``, so neither the averaged step (``tau_v -> 0``) nor a step
above ``tau_v`` is right. The cheapest model that keeps a finite ``tau_v`` replaces the nonlinear
friction by an Ornstein-Uhlenbeck velocity whose mean, variance and correlation time at every
instant are those of the velocity law at the present external force (``nanofb.sim._noise_average``):

    dv = -(v - mu(F)) / tau_v(F) dt + sqrt(2 var(F) / tau_v(F)) dW,   dx = v dt,

``F = k_c (v* t - x) - F_f2 sin(2 pi x / a)``. If its sigma_x matched the resolved tip, a step
limited by the position (not by ``tau_v``) would follow. This script runs both side by side: the
resolved tip (``nanofb.sim.simulate`` at the default ``hot`` step) and the surrogate at a step of
``tau_v / 10`` (small, so that the model error is measured, not a step error), same preset, same
start (steady sliding), the same statistic (sigma_x over the second half of 0.01 s).

Result (2026-12-22, 2 cores, 79 s): resolved 0.682 +- 0.018 nm (256 paths), surrogate 5.55 nm (1000
paths), 8.1 times too large: the law
at the instantaneous force is wrong where the force passes 15-25 nN on the lattice flank, where the
law's own relaxation time (1.5e-6 .. 1.8e-4 s) exceeds the time the tip spends there, and the
surrogate tip runs hot. Run: ``python benchmarks/exp_velocity_surrogate.py [--paths 256 1000]``.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from dataclasses import replace

import numba
import numpy as np

os.environ.setdefault("NANOFB_NO_PROGRESS", "1")
sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from nanofb import PRESETS, Initial  # noqa: E402
from nanofb.sim import simulate  # noqa: E402
from nanofb.sim._noise_average import velocity_law  # noqa: E402
from nanofb.sim._step_choice import choose_step, operating_force  # noqa: E402

D_XI, T_END, TS = 1e-4, 0.01, 2.5e-4


@numba.njit(parallel=True, cache=False)
def _surrogate(P, T, h, x0, v0, kc, F2, a, vs, MU, VAR, TAU, F_lo, dF, seed, nsave):
    n = int(round(T / h))
    every = n // nsave
    out = np.zeros((P, nsave + 1))
    for ip in numba.prange(P):
        np.random.seed(seed + ip)  # one stream per path, whatever the thread count
        x, v = x0, v0
        out[ip, 0] = x
        for k in range(n):
            t = k * h
            F = kc * (vs * (t + 0.5 * h) - x) - F2 * math.sin(2 * math.pi * x / a)
            s = min(max((F - F_lo) / dF, 0.0), MU.size - 1.001)
            i = int(s)
            fr = s - i
            mu = MU[i] * (1 - fr) + MU[i + 1] * fr
            var = VAR[i] * (1 - fr) + VAR[i + 1] * fr
            tau = TAU[i] * (1 - fr) + TAU[i + 1] * fr
            e = math.exp(-h / tau)
            vn = mu + (v - mu) * e + math.sqrt(var * (1 - e * e)) * np.random.standard_normal()
            x += 0.5 * (v + vn) * h
            v = vn
            if (k + 1) % every == 0:
                out[ip, (k + 1) // every] = x - vs * (k + 1) * h  # tracking error, as simulate stores
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--paths", type=int, nargs=2, default=(256, 1000), help="resolved, surrogate")
    args = ap.parse_args()
    d = PRESETS["paper-open-loop-stickslip"]
    d = replace(d, plant=replace(d.plant, D_xi=D_XI))
    d = replace(d, initial=Initial(x0=-operating_force(d) / d.plant.k_c))
    p, vs = d.true_plant(), d.motion.v_star
    ch = choose_step(d, TS, t_end=T_END, n_paths=args.paths[0], feedback=False, threads=None)
    print(ch.line())
    t0 = time.perf_counter()
    r = simulate(d, controller="open-loop", t_end=T_END, n_paths=args.paths[0], seed=11, Ts=TS,
                 save_every=TS, progress=False)
    st = r.stationary((T_END / 2, T_END))
    print(f"resolved tip  ({args.paths[0]} paths, dt {ch.dt:.3g} s): sigma_x {st['sigma_x_nm']:.3g} +- "
          f"{st['sigma_x_se_nm']:.2g} nm ({time.perf_counter() - t0:.0f} s)")
    Fg = np.linspace(-80.0, 80.0, 8001)
    laws = [velocity_law(float(F), D_xi=p.D_xi, m=p.m, F_f0=p.F_f0, F_f1=p.F_f1, v_1=p.v_1) for F in Fg]
    MU, VAR, TAU = (np.array([w[k] for w in laws]) for k in ("mu", "var", "tau_v"))
    h = ch.timescale("velocity") / 10
    t0 = time.perf_counter()
    e = _surrogate(args.paths[1], T_END, h, d.initial.x0, vs, p.k_c, p.F_f2, p.a, vs, MU, VAR, TAU,
                   Fg[0], Fg[1] - Fg[0], 1, 40)
    w = np.linspace(0, T_END, 41) >= T_END / 2 - 1e-12
    s = math.sqrt(e[:, w].var(axis=0, ddof=1).mean())
    print(f"OU surrogate ({args.paths[1]} paths, h {h:.3g} s): sigma_x {s:.3g} nm "
          f"({time.perf_counter() - t0:.0f} s); ratio surrogate/resolved {s / st['sigma_x_nm']:.2f}")


if __name__ == "__main__":
    main()
