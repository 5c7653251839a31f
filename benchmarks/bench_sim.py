"""Simulator performance, side by side in one run (issue 4). Results go to docs/benchmarks.md.

Sections (``--only`` selects some):

``throughput``  path-steps per second of the kernel, paper noise and weak noise.
``paper``       the paper's feedback experiment (20 paths, 20 s, paper noise, inertial):
                the first scheme (trapezoid chord) and today's at the default step (timed
                over 2 s, scaled) and at the fast setting (20 s); the error of sigma_x and
                of the mean tracking error against 4x, 8x, 16x finer runs on the same
                Brownian path; 1000 paths (scaled); the weak-noise experiment.
``wp``          work-precision on the paper-noise open loop: exponential, implicit and
                Euler kernels, a vectorized numpy Euler-Maruyama and diffrax (if
                installed), errors of sigma_x and of the mean tracking error against a
                fine reference, versus wall time; ratios at equal accuracy; a plot.
``ivp``         deterministic stick-slip: Radau (scipy) against the kernel at matched
                accuracy.

Run: ``python benchmarks/bench_sim.py [--only paper wp] [--quick]``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from dataclasses import replace

os.environ.setdefault("NANOFB_NO_PROGRESS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")
sys.path.insert(0, os.path.dirname(__file__))

import numpy as np  # noqa: E402

from nanofb import PRESETS, Initial  # noqa: E402
from nanofb.sim import StepControl, simulate  # noqa: E402

PN = PRESETS["paper-feedback"]
WN = PRESETS["weak-noise"]
OUT = {}


def _timed(fn):
    t0 = time.perf_counter()
    r = fn()
    return r, time.perf_counter() - t0


def throughput(quick: bool) -> None:
    simulate(PN, controller="paper", t_end=1e-3, n_paths=2, progress=False)  # load/compile
    rows = []
    for name, d, ctrl, T, P in (
        ("paper noise, paper controller", PN, "paper", 0.02 if quick else 0.1, 20),
        ("paper noise, 1000 paths", PN, "paper", 0.002 if quick else 0.01, 1000),
        ("weak noise, paper controller", WN, "paper", 2.0 if quick else 5.0, 20),
    ):
        r, w = _timed(
            lambda d=d, ctrl=ctrl, T=T, P=P: simulate(
                d, controller=ctrl, t_end=T, n_paths=P, seed=1, progress=False
            )
        )
        steps = float(r.ds.steps.sum() + r.ds.splits.sum())
        rows.append(
            {
                "case": name,
                "paths": P,
                "t_end_s": T,
                "dt_s": r.ds.attrs["dt"],
                "wall_s": w,
                "path_steps_per_s": steps / w,
                "accepted_steps_per_path_per_sim_s": float(r.ds.steps.mean()) / T,
            }
        )
        print(f"[throughput] {name}: {steps / w:.3g} path-steps/s ({w:.2f} s wall)")
    OUT["throughput"] = rows


def paper(quick: bool) -> None:
    """The paper's experiment: before (trapezoid chord), default step and fast setting, side by side."""
    fast = 1e-3 / 128  # the fast setting of docs/simulator.md
    default = 1e-3 / 1024  # default_dt for the paper's noise (9.8e-7 s)
    T = 2.0 if quick else 20.0
    T_scaled = 0.2 if quick else 2.0  # the two fine-step runs are timed over this and scaled to T
    simulate(PN, controller="paper", t_end=1e-3, n_paths=2, progress=False)
    simulate(PN, controller="paper", t_end=1e-3, n_paths=2, progress=False, scheme="exponential-trapezoid")
    keys = ("window_s", "mean_error_nm", "mean_error_se_nm", "sigma_x_nm", "sigma_x_se_nm",
            "sigma_v_nm_per_s")
    res = {"t_end_s": T, "runs": {}}
    for label, scheme, dt, horizon in (
        ("before: exponential-trapezoid, default step", "exponential-trapezoid", default, T_scaled),
        ("exponential, default step", "exponential", default, T_scaled),
        ("exponential, fast setting", "exponential", fast, T),
    ):
        r, w = _timed(lambda scheme=scheme, dt=dt, horizon=horizon: simulate(
            PN, controller="paper", t_end=horizon, n_paths=20, seed=1, progress=False,
            save_every=0.01 if horizon >= 1 else 1e-3, dt=dt, scheme=scheme))
        st = r.stationary()
        res["runs"][label] = {"scheme": scheme, "dt_s": dt, "horizon_s": horizon, "wall_s": w,
                              "wall_20_paths_T_s": w * T / horizon, "status": r.status_counts(),
                              "stationary": {k: st[k] for k in keys}}
        print(f"[paper] {label}: dt {dt:.3g} s, 20 paths x {horizon:g} s in {w:.1f} s -> "
              f"{w * T / horizon:.1f} s for {T:g} s; sigma_x {st['sigma_x_nm']:.2f} +- "
              f"{st['sigma_x_se_nm']:.2f} nm, mean error {st['mean_error_nm']:.3f} nm")
    # accuracy of the fast setting and of the default step: the same Brownian path, 4x and 16x finer
    Tc = 0.2 if quick else 1.0
    kw = dict(controller="paper", t_end=Tc, n_paths=20, seed=2, progress=False, brownian_dt=fast,
              save_every=1e-3)
    stats = {f: simulate(PN, dt=fast / f, **kw).stationary((Tc / 4, Tc)) for f in (1, 4, 8, 16)}
    ref = stats[16]
    res["accuracy"] = {
        "horizon_s": Tc,
        "sigma_x_ref_nm": ref["sigma_x_nm"],
        "mean_error_se_nm": ref["mean_error_se_nm"],
        "sigma_x_rel_err": {f"dt/{f}" if f > 1 else "dt": stats[f]["sigma_x_nm"] / ref["sigma_x_nm"] - 1
                            for f in (1, 4, 8)},
        "sigma_x_rel_err_fast_vs_4x": stats[1]["sigma_x_nm"] / stats[4]["sigma_x_nm"] - 1,
        "mean_error_abs_err_nm": {f"dt/{f}" if f > 1 else "dt":
                                  abs(stats[f]["mean_error_nm"] - ref["mean_error_nm"]) for f in (1, 4, 8)},
    }
    print(f"[paper] accuracy against dt/16 = {fast / 16:.3g} s (same Brownian path, 20 paths x {Tc:g} s): "
          + ", ".join(f"{k}: sigma_x {v:+.2%}" for k, v in res["accuracy"]["sigma_x_rel_err"].items())
          + f"; fast vs its 4x finer run: {res['accuracy']['sigma_x_rel_err_fast_vs_4x']:+.2%}")
    # 1000 paths at the fast setting: measured over a short horizon, scaled to 20 s
    Ts_ = 0.01 if quick else 0.05
    r1, w1 = _timed(lambda: simulate(PN, controller="paper", t_end=Ts_, n_paths=1000, seed=3, progress=False,
                                     dt=fast))
    res["1000_paths_20s_estimate_s"] = w1 * 20.0 / Ts_
    print(f"[paper] 1000 paths x 20 s at the fast setting: {res['1000_paths_20s_estimate_s']:.0f} s "
          f"(from {Ts_:g} s)")
    # the weak-noise experiment, the regime the paper's analysis assumes
    rw, ww = _timed(lambda: simulate(WN, controller="paper", t_end=T, n_paths=20, seed=1, progress=False))
    Tk = 0.5 if quick else 2.0
    rk, wk = _timed(lambda: simulate(WN, controller="paper", t_end=Tk, n_paths=1000, seed=1, progress=False,
                                     save_every=0.1))
    res["weak_noise"] = {
        "dt_s": rw.ds.attrs["dt"],
        "wall_20_paths_s": ww,
        "wall_1000_paths_20s_estimate_s": wk * 20.0 / Tk,
        "t_end_s": T,
        "sigma_x_nm": rw.stationary()["sigma_x_nm"],
    }
    print(f"[paper] weak noise: 20 paths x {T:g} s {ww:.1f} s, 1000 paths x 20 s {wk * 20 / Tk:.0f} s "
          f"(from {Tk:g} s)")
    OUT["paper"] = res


def _stats(x, t, vs, window):
    sel = (t >= window[0]) & (t <= window[1])
    e = x[:, sel] - vs * t[None, sel]
    return float(np.sqrt(e.var(axis=0, ddof=1).mean())), float(e.mean())


def wp(quick: bool) -> None:
    """Work-precision by each method's own step halving on a fixed Brownian path.

    Independent runs of different codes cannot share noise, and their sampling
    error (~2 % on sigma_x here) would hide the discretization error. So each
    method's bias at step h is measured against its own finest run on the same
    Brownian path (kernel: ``brownian_dt``; numpy: increments summed from the
    finest step; diffrax: ``VirtualBrownianTree``), and the finest runs of all
    methods are checked to agree within sampling error. diffrax wall times are
    those of ``UnsafeBrownianPath`` at the same step (the tree only serves the
    accuracy measurement).
    """
    from bench_sim_baselines import diffrax_available, diffrax_run, numpy_em

    T, out_dt, P = (0.0064, 6.4e-5, 8) if quick else (0.0256, 6.4e-5, 16)
    window = (T / 4, T)
    t = np.arange(int(round(T / out_dt)) + 1) * out_dt
    vs = PN.motion.v_star
    methods = {}

    def kernel(scheme, dts):
        for dt in (dts[0], dts[-1]):  # load both the serial and the parallel kernel before timing
            simulate(
                PN,
                controller="open-loop",
                t_end=out_dt,
                n_paths=P,
                dt=dt,
                Ts=out_dt,
                progress=False,
                scheme=scheme,
            )
        runs = []
        for dt in dts:
            r, w = _timed(
                lambda dt=dt: simulate(
                    PN,
                    controller="open-loop",
                    t_end=T,
                    n_paths=P,
                    seed=7,
                    dt=dt,
                    Ts=out_dt,
                    save_every=out_dt,
                    progress=False,
                    scheme=scheme,
                    step=StepControl(max_level=0),
                    brownian_dt=dts[0],
                )
            )
            runs.append((dt, r.ds.x.values if r.success else None, w))
        methods[f"kernel {scheme}"] = runs

    kernel("exponential", [1.6e-5, 8e-6, 4e-6, 2e-6, 1e-6, 5e-7, 2.5e-7])
    kernel("exponential-trapezoid", [1.6e-5, 8e-6, 4e-6, 2e-6, 1e-6, 5e-7, 2.5e-7])
    kernel("exponential-bridge", [1.6e-5, 8e-6, 4e-6, 2e-6, 1e-6, 5e-7, 2.5e-7])
    kernel("implicit", [1e-6, 5e-7, 2.5e-7, 1.25e-7, 6.25e-8, 3.125e-8])
    kernel("euler", [6.25e-8, 3.125e-8, 1.5625e-8, 7.8125e-9])
    em = []
    for dt in [8e-8, 4e-8, 2e-8]:
        x, w = _timed(
            lambda dt=dt: numpy_em(PN, t_end=T, dt=dt, n_paths=P, seed=7, out_every=out_dt, fine_dt=2e-8)
        )
        em.append((dt, x, w))
    methods["numpy Euler-Maruyama"] = em
    if diffrax_available():
        for solver, dts in (("Heun", [4e-7, 2e-7, 1e-7, 5e-8]), ("ShARK", [4e-7, 2e-7, 1e-7])):
            runs = []
            for dt in dts:
                run, keys = diffrax_run(
                    PN, t_end=T, dt=dt, n_paths=P, seed=7, out_every=out_dt, solver=solver
                )
                np.asarray(run(keys))
                _, w = _timed(lambda run=run, keys=keys: np.asarray(run(keys)))
                run_t, keys_t = diffrax_run(
                    PN,
                    t_end=T,
                    dt=dt,
                    n_paths=P,
                    seed=7,
                    out_every=out_dt,
                    solver=solver,
                    tree_tol=dts[-1] / 4,
                )
                runs.append((dt, np.asarray(run_t(keys_t)), w))
            methods[f"diffrax {solver}"] = runs
        for dt in [4e-8, 2e-8]:  # Euler-Maruyama again: timed only (its bias is the numpy one)
            run, keys = diffrax_run(PN, t_end=T, dt=dt, n_paths=P, seed=7, out_every=out_dt, solver="Euler")
            np.asarray(run(keys))
            _, w = _timed(lambda run=run, keys=keys: np.asarray(run(keys)))
            OUT.setdefault("diffrax_euler_timing", []).append({"dt_s": dt, "wall_s": w})
    rows, finest = [], {}
    for name, runs in methods.items():
        ref = runs[-1][1]
        if ref is None:
            continue
        s_ref, m_ref = _stats(ref, t, vs, window)
        finest[name] = {"dt_s": runs[-1][0], "sigma_x_nm": s_ref, "mean_err_nm": m_ref}
        for dt, x, w in runs[:-1]:
            ok = x is not None and bool(np.all(np.isfinite(x)))
            s, mval = _stats(x, t, vs, window) if ok else (np.nan, np.nan)
            rows.append(
                {
                    "method": name,
                    "dt_s": dt,
                    "wall_s": w,
                    "ok": ok,
                    "sigma_x_rel_err": abs(s / s_ref - 1) if ok else None,
                    "mean_err_abs_nm": abs(mval - m_ref) if ok else None,
                }
            )
            print(
                f"[wp] {name:22s} dt {dt:.2e}: wall {w:7.2f} s, sigma_x bias "
                f"{rows[-1]['sigma_x_rel_err'] if ok else float('nan'):.3%}"
            )
    ratios = {}
    for target in (0.05, 0.02, 0.01):
        tw = {}
        for name in methods:
            rr = sorted([r for r in rows if r["method"] == name and r["ok"]], key=lambda r: r["wall_s"])
            hit = [r["wall_s"] for r in rr if r["sigma_x_rel_err"] <= target]
            tw[name] = hit[0] if hit else None
        base = tw.get("kernel exponential")
        ratios[f"{target:.0%}"] = {k: (v / base if (v and base) else None) for k, v in tw.items()}
    OUT["wp"] = {
        "T_s": T,
        "paths": P,
        "finest": finest,
        "rows": rows,
        "time_ratio_at_equal_sigma_x_error": ratios,
    }
    print(json.dumps(ratios, indent=1))
    _plot_wp(rows)


def _plot_wp(rows):
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    methods = sorted({r["method"] for r in rows})
    for mth in methods:
        rr = [r for r in rows if r["method"] == mth and r["ok"]]
        if not rr:
            continue
        w = [r["wall_s"] for r in rr]
        axes[0].loglog(w, [max(r["sigma_x_rel_err"], 1e-4) for r in rr], "o-", label=mth)
        axes[1].loglog(w, [max(r["mean_err_abs_nm"], 1e-3) for r in rr], "o-", label=mth)
    axes[0].set_ylabel("relative error of sigma_x")
    axes[1].set_ylabel("error of mean tracking error [nm]")
    for ax in axes:
        ax.set_xlabel("wall time [s]")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize="small")
    fig.suptitle("paper noise, open loop, 16 paths x 25.6 ms: bias against each method's own finest step")
    fig.tight_layout()
    path = os.path.join(os.path.dirname(__file__), "..", "docs", "img", "bench_sim_work_precision.png")
    os.makedirs(os.path.dirname(path), exist_ok=True)
    fig.savefig(path, dpi=110)
    print(f"[wp] wrote {path}")


def ivp(quick: bool) -> None:
    from scipy.integrate import solve_ivp

    p = replace(PN.plant, D_xi=0.0, D_eta=0.0)
    vr = 2 * p.v_1 * math.exp(-p.F_f0 / p.F_f1)
    x0 = -22.0
    d = replace(
        PRESETS["paper-open-loop-stickslip"],
        plant=p,
        initial=Initial(x0=x0, v0=float(vr * math.sinh(-x0 / p.F_f1))),
    )
    T, dto = 0.3, 1e-4
    tt = np.linspace(0, T, int(round(T / dto)) + 1)

    def rhs(t, y):
        f = (
            p.k_c * (3.0 * t - y[0])
            - p.F_f1 * np.arcsinh(y[1] / vr)
            - p.F_f2 * np.sin(2 * np.pi * y[0] / p.a)
        )
        return [y[1], f / p.m]

    def jac(t, y):
        return [
            [0, 1],
            [
                (-p.k_c - p.F_f2 * 2 * np.pi / p.a * np.cos(2 * np.pi * y[0] / p.a)) / p.m,
                -p.F_f1 / np.sqrt(y[1] ** 2 + vr * vr) / p.m,
            ],
        ]

    rows = []

    def metrics(x):
        F = 3.0 * tt - x
        h = len(tt) // 2
        F_ref = 3.0 * tt - ref.y[0]
        vm = (x[-1] - x[h]) / (tt[-1] - tt[h])
        vref = (ref.y[0][-1] - ref.y[0][h]) / (tt[-1] - tt[h])
        slips = np.where(np.diff(F) < -0.1)[0]
        slips_ref = np.where(np.diff(F_ref) < -0.1)[0]
        dslip = (
            int(np.max(np.abs(slips - slips_ref))) if len(slips) == len(slips_ref) else f"{len(slips)} slips"
        )
        return {
            "force_extrema_err_nN": float(
                max(abs(F.max() - F_ref.max()), abs(F[h:].min() - F_ref[h:].min()))
            ),
            "mean_velocity_rel_err": float(abs(vm / vref - 1)),
            "slip_time_err_outputs": dslip,
        }

    ref = solve_ivp(
        rhs, (0, T), [x0, d.v0], method="Radau", rtol=1e-11, atol=[1e-13, 1e-10], jac=jac, t_eval=tt
    )
    for rtol in [1e-8] if quick else [1e-4, 1e-5, 1e-6, 1e-7, 1e-8]:
        s, w = _timed(
            lambda rtol=rtol: solve_ivp(
                rhs,
                (0, T),
                [x0, d.v0],
                method="Radau",
                rtol=rtol,
                atol=[rtol * 1e-3, rtol],
                jac=jac,
                t_eval=tt,
            )
        )
        rows.append({"method": "scipy Radau", "rtol": rtol, "wall_s": w, **metrics(s.y[0])})
    simulate(d, controller="open-loop", t_end=dto, n_paths=1, Ts=dto, progress=False)
    for tol in (1e-2, 3e-3, 1e-3, 3e-4, 1e-4):
        r, w = _timed(
            lambda tol=tol: simulate(
                d,
                controller="open-loop",
                t_end=T,
                n_paths=1,
                Ts=dto,
                save_every=dto,
                progress=False,
                step=StepControl(tol_x=tol, tol_v=2 * tol),
            )
        )
        rows.append({"method": "kernel exponential", "tol_x": tol, "wall_s": w, **metrics(r.ds.x.values[0])})
    for row in rows:
        print(f"[ivp] {row}")
    OUT["ivp"] = rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", default=["throughput", "paper", "wp", "ivp"])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", default=None, help="write all results to this file")
    args = ap.parse_args()
    import numba

    OUT["machine"] = {"cpus": os.cpu_count(), "numba_threads": numba.get_num_threads()}
    for name in args.only:
        globals()[name](args.quick)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(OUT, f, indent=1)


if __name__ == "__main__":
    main()
