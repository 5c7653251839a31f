"""Latency of the gain tuner's callbacks (issue 6: the analysis parts must answer in under a second).

Drives :class:`nanofb.tuning.GainTuner` without a browser, exactly as the
widgets do (setting slider and box values), and reports for each kind of
change the time of the analysis parts (``check``, ``poles``, ``region``) and
of the noise-free run, median and worst over repeats, and the ratio to the
one-second budget. Also: a region cache hit (marker blitted) against a miss
(region recomputed and redrawn), side by side.

Run: ``python benchmarks/bench_tuning.py [--repeats N] [--grid N]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault("NANOFB_NO_PROGRESS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

BUDGET_S = 1.0


def _changes(tuner):
    """A function ``repeats -> [(label, action)]``; each action sets one widget to a new value."""
    import itertools

    kx = itertools.cycle([3.0, 8.0, 20.0, 60.0])
    ki = itertools.cycle([0.3, 3.0, 30.0, 300.0])
    T = itertools.cycle([0.02, 0.05, 0.2, 0.1])
    g = (1.0 + 0.01 * i for i in itertools.count(1))  # new values: the region cache must miss
    dk = (0.1 + 0.001 * i for i in itertools.count(1))

    def make(repeats: int) -> list:
        out = []
        for _ in range(repeats):
            out.append(("k_x (cache hit)", lambda: setattr(tuner.sliders["k_x"], "value", next(kx))))
            out.append(("k_I (cache hit)", lambda: setattr(tuner.sliders["k_I"], "value", next(ki))))
            out.append(("T (cache hit)", lambda: setattr(tuner.sliders["T"], "value", next(T))))
            out.append(("gamma_ft (miss)", lambda: setattr(tuner.sliders["gamma_ft"], "value", next(g))))
            out.append(("uncertainty Dk_c (miss)", lambda: setattr(tuner.box["Dk_c"], "value", next(dk))))
        return out

    return make


def _measure(tuner, action) -> dict:
    """Run one change; the parts' times of the update it triggered (it must trigger one)."""
    from nanofb.tuning import ANALYSIS_PARTS

    tuner.timings = {}
    t = time.perf_counter()
    action()
    wall = time.perf_counter() - t
    if not tuner.timings:
        raise RuntimeError("the change did not trigger an update")
    parts = {k: tuner.timings[k] for k in ANALYSIS_PARTS}
    return {"wall": wall, "analysis": sum(parts.values()), **parts}


def run(repeats: int, grid_n: int) -> dict:
    from nanofb.tuning import GainTuner, RegionGrid, short_sim

    t0 = time.perf_counter()
    tuner = GainTuner("paper-uncertain", grid=RegionGrid(n=grid_n), live_sim=False, progress=False)
    cold = time.perf_counter() - t0
    changes = _changes(tuner)
    # warm every code path once (lambdify caches, numba kernels, fonts)
    for _, action in changes(1):
        action()
    short_sim(tuner.design, t_end=tuner.sim_t_end)

    rows: dict[str, list[dict]] = {}
    for label, action in changes(repeats):
        rows.setdefault(label, []).append(_measure(tuner, action))
    # preset switches and the nominal design
    for name in ["paper-feedback", "paper-uncertain"] * repeats:
        sample = _measure(tuner, lambda name=name: setattr(tuner.preset, "value", name))
        rows.setdefault(f"preset -> {name}", []).append(sample)
    sims = []
    for _ in range(repeats):
        t = time.perf_counter()
        short_sim(tuner.design, t_end=tuner.sim_t_end)
        sims.append(time.perf_counter() - t)
    return {"cold_start_s": cold, "rows": rows, "sim_s": sims, "sim_t_end": tuner.sim_t_end, "grid_n": grid_n,
            "redraws": tuner.region_view.redraws, "blits": tuner.region_view.blits}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--grid", type=int, default=41, help="region points per axis (the tuner default)")
    args = parser.parse_args()
    res = run(args.repeats, args.grid)
    load = os.getloadavg()[0]
    print(f"GainTuner on paper-uncertain, region grid {res['grid_n']}x{res['grid_n']}, "
          f"{args.repeats} repeats per change, {os.cpu_count()} CPUs, load average {load:.1f} at the end")
    print(f"cold start (imports, symbolic derivation, first draw): {res['cold_start_s']:.2f} s")
    cols = ("check", "poles", "region", "analysis", "worst", "/budget")
    head = f"{'change (median s)':28s} " + " ".join(f"{c:>9s}" for c in cols)
    print(head)
    print("-" * len(head))
    worst_all = 0.0
    for label, samples in res["rows"].items():
        med = {k: statistics.median(s[k] for s in samples) for k in ("check", "poles", "region", "analysis")}
        worst = max(s["analysis"] for s in samples)
        worst_all = max(worst_all, worst)
        print(f"{label:28s} {med['check']:9.3f} {med['poles']:9.3f} {med['region']:9.3f} "
              f"{med['analysis']:9.3f} {worst:9.3f} {worst / BUDGET_S:9.2f}")
    hit = [s["region"] for k, v in res["rows"].items() if "hit" in k for s in v]
    miss = [s["region"] for k, v in res["rows"].items() if "miss" in k or "preset" in k for s in v]
    h, m = statistics.median(hit), statistics.median(miss)
    print(f"region panel: cache hit (blit) {h * 1e3:.1f} ms, miss (recompute + redraw) {m * 1e3:.1f} ms, "
          f"ratio {m / h:.0f}x ({res['blits']} blits, {res['redraws']} redraws)")
    print(f"noise-free run ({res['sim_t_end']:g} s of motion, not an analysis part): "
          f"median {statistics.median(res['sim_s']):.3f} s")
    verdict = "within" if worst_all < BUDGET_S else "OVER"
    print(f"worst analysis update {worst_all:.3f} s: {verdict} the {BUDGET_S:g} s budget")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
