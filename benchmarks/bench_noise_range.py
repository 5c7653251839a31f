"""Cost and accuracy of the default step across the noise range (issue 15). Results: docs/benchmarks.md.

Sections (``--only`` selects some):

``before``  the kernel and ``default_dt`` of git revision ``--rev`` (the code before issue 15) on
            short runs: the chosen step and accepted steps, splits and unresolved steps per path
            and simulated second, and the wall time; runs whose base steps exceed a budget are cut
            to a shorter ``t_end`` (one sample, ``Ts = t_end``) and scaled. Also the refinement at
            ``dt = Ts/10`` with each criterion switched off in turn (which one fires).
``map``     the default step and the wall time per path and simulated second on a half-decade grid
            of ``D_xi`` (open loop, both presets): where between the decades the cost peaks.
``wp``      work-precision of today's kernel: for each ``D_xi``, open loop on both presets and the
            ``paper`` controller on ``paper-feedback``, step halving on one Brownian path (same
            ``brownian_dt`` and seed) until sigma_x changes by less than ``--conv``; the error of
            sigma_x and of the mean tracking error against the finest run, the wall time and the
            path-steps per path and simulated second, the cost at 2 % accuracy and its ratio to the
            larger of the two end costs (weak noise, the paper's noise), side by side.

Open-loop runs start in steady sliding (``x0 = -F*/k_c``, ``F*`` the operating force of
``nanofb.sim._step_choice.operating_force``); statistics over the second half of each run.

Run: ``python benchmarks/bench_noise_range.py [--only before map wp] [--quick] [--json out.json]``.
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
sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))


import numba  # noqa: E402

import nanofb.sim._ensemble as ens  # noqa: E402
from nanofb import PRESETS, Initial  # noqa: E402
from nanofb.sim import StepControl, simulate  # noqa: E402
from nanofb.sim._step_choice import choose_step, operating_force  # noqa: E402

NOISES = (1e-12, 1e-10, 1e-8, 1e-6, 1e-4, 1e-2)
CASES = (("stickslip open loop", "paper-open-loop-stickslip", "open-loop"),
         ("smooth open loop", "paper-open-loop-smooth", "open-loop"),
         ("paper controller", "paper-feedback", "paper"))
OUT: dict = {}


def design(preset: str, D: float, controller: str):
    d = PRESETS[preset]
    d = replace(d, plant=replace(d.plant, D_xi=D))
    if controller == "open-loop":
        d = replace(d, initial=Initial(x0=-operating_force(d) / d.plant.k_c))
    return d


def old_default_dt(d, Ts: float) -> float:
    """``default_dt`` before issue 15 (nanofb/sim/_ensemble.py at ed8c90b), verbatim."""
    p, vs = d.true_plant(), d.motion.v_star
    dt = Ts / 10.0
    if p.D_xi >= 0.1 * 2.0 * p.F_f1 * p.m * vs:
        vn = p.D_xi / (2.0 * p.m * max(p.F_f0, p.F_f1))
        Fc = max(p.F_f0 + p.F_f1 * math.log(max(vn / p.v_1, 1.0)), p.F_f1)
        tau = p.D_xi / (Fc * Fc)
        k = max(0, math.ceil(math.log2(Ts / (tau / 8.0))))
        dt = min(dt, Ts / 2.0**k)
    return dt


def _run(d, ctrl, **kw):
    t0 = time.perf_counter()
    r = simulate(d, controller=ctrl, progress=False, **kw)
    return r, time.perf_counter() - t0


def _counts(r, T):
    P = r.ds.sizes["path"]
    return {k: float(r.ds[k].sum()) / P / T for k in ("steps", "splits", "unresolved")}


def before(quick: bool, rev: str) -> None:
    """The code before issue 15: its step, counters and wall time, and which criterion refines."""
    from benchmarks import _baseline_kernel

    old = _baseline_kernel.load(rev)
    real = (ens.advance, ens.advance_serial)
    budget = 2e6 if quick else 2e7  # base steps per path
    rows = []
    ens.advance, ens.advance_serial = old._kernel.advance, old._kernel.advance_serial
    try:
        for label, preset, ctrl in CASES:
            for D in (0.0, *NOISES):
                d = design(preset, D, ctrl)
                Ts = d.controller.sample_period
                dt = old_default_dt(d, Ts)
                T, Tsr, c = 1e-2, Ts, ctrl
                if T / dt > budget:  # one sample of a shorter run (open loop: Ts is free there)
                    T = Tsr = dt * 2 ** math.floor(math.log2(budget))
                    c = "open-loop"
                _run(d, c, t_end=Tsr, n_paths=2, dt=dt, Ts=Tsr, seed=9)  # compile / warm
                r, w = _run(d, c, t_end=T, n_paths=2, dt=dt, Ts=Tsr, seed=1)
                row = {"case": label, "D_xi": D, "dt_s": dt, "t_end_s": T, "Ts_s": Tsr, "controller": c,
                       "wall_per_path_per_s": w / 2 / T, **_counts(r, T)}
                rows.append(row)
                print(f"[before] {label:20s} D {D:7.0e}: dt {dt:.3g} s, {row['steps']:.3g} steps + "
                      f"{row['splits']:.3g} splits ({row['unresolved']:.3g} unresolved) /path/s, "
                      f"{row['wall_per_path_per_s']:.3g} s wall /path/s (t_end {T:.3g} s, {c})", flush=True)
        # which criterion refines at dt = Ts/10: switch each off in turn (old kernel)
        crit = []
        for D in (1e-10, 1e-8, 1e-6):
            d = design("paper-open-loop-stickslip", D, "open-loop")
            for off, step in (("none", StepControl()), ("noise_lin", StepControl(noise_lin=1e30)),
                              ("tol_v", StepControl(tol_v=1e30)), ("tol_x", StepControl(tol_x=1e30))):
                T = 2e-3
                r, w = _run(d, "open-loop", t_end=T, n_paths=2, dt=1e-4, step=step, seed=1)
                crit.append({"D_xi": D, "switched_off": off, **_counts(r, T),
                             "wall_per_path_per_s": w / 2 / T})
                print(f"[before] dt 1e-4, D {D:.0e}, {off:9s} off: {crit[-1]['splits']:.3g} splits /path/s")
    finally:
        ens.advance, ens.advance_serial = real
    after = []  # today's kernel and default step on the same short runs
    for label, preset, ctrl in CASES:
        for D in (0.0, *NOISES):
            d = design(preset, D, ctrl)
            T = 0.1
            _run(d, ctrl, t_end=d.controller.sample_period, n_paths=2, seed=9)
            r, w = _run(d, ctrl, t_end=T, n_paths=2, seed=1)
            after.append({"case": label, "D_xi": D, "dt_s": r.ds.attrs["dt"], "t_end_s": T,
                          "regime": r.ds.attrs["dt_regime"], "wall_per_path_per_s": w / 2 / T,
                          **_counts(r, T)})
            a = after[-1]
            print(f"[after]  {label:20s} D {D:7.0e}: {a['regime']:14s} dt {a['dt_s']:.3g} s, "
                  f"{a['steps']:.3g} steps + {a['splits']:.3g} splits "
                  f"({a['unresolved']:.3g} unresolved) /path/s, "
                  f"{a['wall_per_path_per_s']:.3g} s wall /path/s", flush=True)
    OUT["before"] = {"rev": rev, "rows": rows, "criteria_at_Ts_over_10": crit, "after": after}


def cost_map(quick: bool) -> None:
    """Default step and wall time per path and simulated second on a half-decade grid of ``D_xi``.

    The grid of the target (decades) misses the worst point: just above the averaging boundary
    (``tau_v <= separation * position``) the ``hot`` step resolves the shortest ``tau_v``.
    """
    rows = []
    grid = [10.0 ** (e / 2) for e in range(-12, -3)]  # 1e-6 .. 1e-2
    for label, preset, _ in CASES[:2]:
        for D in grid:
            d = design(preset, D, "open-loop")
            Ts = 2.5e-4
            ch = choose_step(d, Ts)
            T = min(0.05, 2e5 * ch.dt) / (4 if quick else 1)
            T = Ts * max(1, round(T / Ts))
            _run(d, "open-loop", t_end=Ts, n_paths=2, seed=9, Ts=Ts)  # compile / warm
            r, w = _run(d, "open-loop", t_end=T, n_paths=2, seed=1, Ts=Ts)
            c = _counts(r, T)
            sep = ch.timescale("velocity") / ch.timescale("position")
            rows.append({"case": label, "D_xi": D, "regime": ch.regime, "dt_s": ch.dt,
                         "tau_v_over_position": sep, "t_end_s": T, "wall_per_path_per_s": w / 2 / T,
                         "threads": numba.get_num_threads(), **c})
            print(f"[map] {label:20s} D {D:7.1e}: {ch.regime:14s} tau_v/position {sep:6.3g} "
                  f"dt {ch.dt:.3g} s, {c['steps'] + c['splits']:.3g} path-steps/s, "
                  f"{w / 2 / T:.3g} s wall /path/s", flush=True)
    OUT["map"] = rows


def _var_per_path(r, window):
    t = r.ds.time.values
    e = r.ds.x.values[:, (t >= window[0] - 1e-12) & (t <= window[1] + 1e-12)]
    return ((e - e.mean(axis=0)) ** 2).mean(axis=1) * e.shape[0] / (e.shape[0] - 1)


def _stats(r, window):
    st = r.stationary(window)
    return st["sigma_x_nm"], st["mean_error_nm"], st["sigma_x_se_nm"], st["mean_error_se_nm"]


def wp_case(label, preset, ctrl, D, quick, conv, budget_s=300.0):
    d = design(preset, D, ctrl)
    Ts = d.controller.sample_period
    hot = choose_step(d, Ts).regime == "hot"
    if hot and ctrl == "open-loop":  # finer outputs for the short hot runs (Ts/4: the same default dt)
        Ts /= 4
    ch = choose_step(d, Ts)
    T = 0.01 if hot and D < 1e-3 else (0.025 if hot or D >= 1e-4 else 0.25)
    P = 32 if hot and D < 1e-3 else 16
    if quick:
        T, P = T / 2.5, P // 2
    # halving stays above 16 tau_v where the kernel averages (its limit is the averaged model; that
    # model's error against the resolved tip is measured separately, docs/simulator.md)
    floor = 16 * ch.timescale("velocity") if ch.averaging else 0.0
    # two coarser steps than the default (Ts/n), the default, then halving until sigma_x settles
    dts = [ch.dt * 4, ch.dt * 2, ch.dt] if hot else [Ts / 5, ch.dt]
    kw = dict(t_end=T, n_paths=P, seed=3, brownian_dt=dts[0], save_every=Ts, Ts=Ts)
    _run(d, ctrl, t_end=kw["Ts"], n_paths=P, dt=dts[-1], seed=9, Ts=kw["Ts"])  # compile / warm
    runs, last, pv = [], None, []
    converged = False
    while True:
        dt = dts[len(runs)] if len(runs) < len(dts) else runs[-1]["dt_s"] / 2
        if dt < floor:
            break
        r, w = _run(d, ctrl, dt=dt, **kw)
        s, me, _, _ = _stats(r, (T / 2, T))
        pv.append(_var_per_path(r, (T / 2, T)))
        runs.append({"dt_s": dt, "sigma_x_nm": s, "mean_error_nm": me, "wall_s": w,
                     "wall_per_path_per_s": w / P / T, "ok": r.n_ok, **_counts(r, T)})
        last = r
        print(f"[wp] {label:18s} D {D:.0e} dt {dt:.3g}: sigma_x {s:.5g} nm, mean err {me:+.4g} nm, "
              f"{runs[-1]['steps'] + runs[-1]['splits']:.3g} path-steps/s, {w:.2f} s", flush=True)
        if dt < ch.dt * 0.99:
            dd = pv[-1] - pv[-2]
            se = dd.std(ddof=1) / math.sqrt(P) / pv[-1].mean() / 2
            converged = abs(s / runs[-2]["sigma_x_nm"] - 1) < max(conv, 2 * se)
        if converged or len(runs) >= 12 or 2 * w > budget_s:
            break
    ref = runs[-1]
    _, _, sse, mse = _stats(last, (T / 2, T))
    for x, c in zip(runs, pv, strict=True):
        dd = c - pv[-1]
        x["sigma_x_rel_err_se"] = float(dd.std(ddof=1) / math.sqrt(P) / pv[-1].mean() / 2)
    for x in runs:
        x["sigma_x_rel_err"] = x["sigma_x_nm"] / ref["sigma_x_nm"] - 1
        x["mean_error_err_nm"] = x["mean_error_nm"] - ref["mean_error_nm"]
    at2 = [x for x in runs[:-1] if abs(x["sigma_x_rel_err"]) <= 0.02]
    cheapest = min(at2, key=lambda x: x["wall_per_path_per_s"]) if at2 else ref
    default = next(x for x in runs if x["dt_s"] == ch.dt)
    return {"case": label, "D_xi": D, "regime": ch.regime, "default_dt_s": ch.dt, "t_end_s": T, "paths": P,
            "converged": bool(converged),
            "sigma_x_ref_nm": ref["sigma_x_nm"], "sigma_x_se_nm": sse, "mean_error_se_nm": mse,
            "runs": runs, "default": default, "at_2pct": cheapest}


def wp(quick: bool, conv: float) -> None:
    res = []
    for label, preset, ctrl in CASES:
        for D in NOISES:
            res.append(wp_case(label, preset, ctrl, D, quick, conv))
    print("\ncase                 D_xi    regime          default dt  err@dflt (s.e.)     dt@2%      "
          "wall/path/s  path-steps/s  ratio(wall)  ratio(steps)  converged")
    for label, _, _ in CASES:
        rows = [x for x in res if x["case"] == label]
        ends = [rows[0]["at_2pct"], rows[-1]["at_2pct"]]
        wend = max(e["wall_per_path_per_s"] for e in ends)
        send = max(e["steps"] + e["splits"] for e in ends)
        for x in rows:
            c = x["at_2pct"]
            x["ratio_wall"] = c["wall_per_path_per_s"] / wend
            x["ratio_path_steps"] = (c["steps"] + c["splits"]) / send
            print(f"{label:20s} {x['D_xi']:.0e}  {x['regime']:15s} {x['default_dt_s']:.3g}  "
                  f"{x['default']['sigma_x_rel_err']:+7.2%} ({x['default']['sigma_x_rel_err_se']:.2%})  "
                  f"{c['dt_s']:.3g}  "
                  f"{c['wall_per_path_per_s']:11.3g}  "
                  f"{c['steps'] + c['splits']:12.3g}  {x['ratio_wall']:11.2f}  "
                  f"{x['ratio_path_steps']:12.2f}  {x['converged']}")
    OUT["wp"] = res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", default=["before", "wp"])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--rev", default="ed8c90b", help="git revision of the 'before' kernel")
    ap.add_argument("--conv", type=float, default=0.003, help="relative sigma_x change that ends halving")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    OUT["machine"] = {"cpus": os.cpu_count(), "numba_threads": numba.get_num_threads(),
                      "load_before": os.getloadavg()[0]}
    if "before" in args.only:
        before(args.quick, args.rev)
    if "map" in args.only:
        cost_map(args.quick)
    if "wp" in args.only:
        wp(args.quick, args.conv)
    OUT["machine"]["load_after"] = os.getloadavg()[0]
    if args.json:
        tmp = args.json + ".tmp"
        with open(tmp, "w") as f:
            json.dump(OUT, f, indent=1, default=float)
        os.replace(tmp, args.json)


if __name__ == "__main__":
    main()
