"""The kernel's own speed (issue 10 C): today's kernel against a frozen earlier one, side by side.

The whole package of the baseline revision (default: the last commit before the speed work) is
exported with ``git archive`` into a temporary folder and run in child processes beside the working
tree, interleaved round by round, so both kernels see the same machine load. Each child compiles
first (a short warm-up run), then times:

``experiment``  the paper experiment: preset ``paper-feedback``, ``paper`` controller, 20 paths x
                ``--t-end`` (20 s), seed 1, scheme ``--scheme`` at ``--dt``; wall and CPU seconds of
                the old and the new kernel at the same setting (``--step-option KEY=VALUE`` adds the
                new kernel with those ``StepControl`` options); sigma_x of the 20 s run (second
                half) with its standard error, which catches a rare excursion that the 1 s
                accuracy runs can miss (``max_level=0``: one path in 20 left the ramp by 17 um).
``accuracy``    sigma_x over the window ``(T/4, T]`` of 20 paths x 1 s (seeds 2, 3, ...) at ``--dt`` on a
                fixed Brownian path (``brownian_dt = --dt``), against the converged reference on
                the same Brownian path: the *baseline* kernel at ``--ref-dt`` (default
                ``1e-3/2048 s``, so the reference does not come from the code under test); the new
                kernel's own run at that step is compared with it too. Errors carry the jackknife
                standard error over the paired paths (``--seeds`` x 20 paths).

Run: ``flock /tmp/nanofb-bench.lock python benchmarks/bench_kernel_speed.py [--quick]``.
Results go to docs/benchmarks.md ("The kernel's own speed").
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
#: The last commit before the speed work of issue 10 C (compiled direct/kalman on top of main).
BASELINE = "0f578e9"

CHILD = r"""
import json, os, sys, time
os.environ.setdefault("NANOFB_NO_PROGRESS", "1")
import numba
from nanofb import PRESETS
from nanofb.sim import StepControl, simulate
cfg = json.loads(sys.argv[1])
PN = PRESETS["paper-feedback"]
kw = dict(controller="paper", progress=False, scheme=cfg["scheme"])
if cfg["step"]:
    kw["step"] = StepControl(**cfg["step"])
simulate(PN, t_end=2e-3, n_paths=2, dt=cfg["dt"], **kw)  # compile (or load the cache)
import nanofb
out = {"threads": numba.get_num_threads(), "nanofb": nanofb.__file__}
if cfg["what"] == "experiment":
    t0, c0 = time.perf_counter(), time.process_time()
    r = simulate(PN, t_end=cfg["t_end"], n_paths=20, seed=1, dt=cfg["dt"], save_every=0.01, **kw)
    out.update(wall=time.perf_counter() - t0, cpu=time.process_time() - c0,
               steps=int(r.ds.steps.values.sum()), splits=int(r.ds.splits.values.sum()),
               status=r.status_counts(), sigma_x=r.stationary()["sigma_x_nm"],
               sigma_x_se=r.stationary()["sigma_x_se_nm"])
else:
    T = cfg["t_acc"]
    r = simulate(PN, t_end=T, n_paths=cfg["paths"], seed=cfg["seed"], dt=cfg["dt"], brownian_dt=cfg["bdt"],
                 save_every=1e-3, **kw)
    t = r.ds.time.values
    sel = t >= T / 4 - 1e-12
    out.update(sigma_x=r.stationary((T / 4, T))["sigma_x_nm"], status=r.status_counts(),
               x=r.ds.x.values[:, sel].tolist())
print("RESULT " + json.dumps(out))
"""


def _export(rev: str) -> Path:
    """The package at ``rev`` in a temporary folder (``git archive``); returns the folder."""
    base = Path(tempfile.mkdtemp(prefix=f"nanofb-{rev}-"))
    arch = subprocess.run(["git", "archive", rev, "nanofb"], cwd=ROOT, check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(base)], input=arch, check=True)
    return base


def _child(path: Path, cfg: dict) -> dict:
    env = {**os.environ, "PYTHONPATH": str(path)}
    # cwd = the kernel's folder: ``python -c`` puts the cwd first on sys.path, before PYTHONPATH
    run = subprocess.run([sys.executable, "-c", CHILD, json.dumps(cfg)], env=env, capture_output=True,
                         text=True, timeout=3600, check=False, cwd=path)
    lines = [ln for ln in run.stdout.splitlines() if ln.startswith("RESULT ")]
    if run.returncode != 0 or not lines:
        raise SystemExit(f"child ({path}) failed:\n{run.stderr[-3000:]}")
    out = json.loads(lines[-1][7:])
    if not Path(out["nanofb"]).resolve().is_relative_to(Path(path).resolve()):
        raise SystemExit(f"child for {path} imported nanofb from {out['nanofb']}")
    return out


def sigma_ratio(x: np.ndarray, ref: np.ndarray) -> tuple[float, float]:
    """``sigma_x(x)/sigma_x(ref) - 1`` (ensemble variance over paths, averaged over time, as
    ``SimResult.stationary``) and its jackknife standard error over the paired paths."""
    def err(keep):
        return math.sqrt(x[keep].var(axis=0, ddof=1).mean() / ref[keep].var(axis=0, ddof=1).mean()) - 1.0

    P = x.shape[0]
    full = err(np.arange(P))
    loo = np.array([err(np.delete(np.arange(P), i)) for i in range(P)])
    return full, math.sqrt((P - 1) / P * ((loo - loo.mean()) ** 2).sum())


def main() -> None:
    """Parse the options, run both kernels, print the tables (the exported package is removed)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default=BASELINE, help=f"git revision of the old kernel ({BASELINE})")
    ap.add_argument("--ref-dt", type=float, default=1e-3 / 2048, help="step of the converged reference [s]")
    ap.add_argument("--dt", type=float, default=1e-3 / 128, help="base step [s] (default the fast setting)")
    ap.add_argument("--scheme", default="exponential")
    ap.add_argument("--t-end", type=float, default=20.0)
    ap.add_argument("--repeat", type=int, default=2, help="interleaved rounds of the experiment (best of)")
    ap.add_argument("--seeds", type=int, default=2, help="seeds (x 20 paths) of the accuracy runs")
    ap.add_argument("--step-option", nargs="*", default=[], metavar="KEY=VALUE",
                    help="also run the new kernel with these StepControl options (e.g. max_level=0)")
    ap.add_argument("--skip-experiment", action="store_true", help="accuracy only")
    ap.add_argument("--quick", action="store_true", help="2 s experiment, 0.25 s accuracy run (smoke test)")
    ap.add_argument("--json", metavar="FILE", help="also write the results as JSON")
    args = ap.parse_args()
    t_end = 2.0 if args.quick else args.t_end
    t_acc = 0.25 if args.quick else 1.0
    old = _export(args.baseline)
    try:
        _run(args, old, t_end, t_acc)
    finally:
        shutil.rmtree(old, ignore_errors=True)


def _run(args: argparse.Namespace, old: Path, t_end: float, t_acc: float) -> None:
    # (kernel, step options): both kernels at the same setting; --step-option adds the new one at another
    kernels = {"old": (old, {}), "new": (ROOT, {})}
    if args.step_option:
        opts = {k: float(v) if "." in v or "e" in v else int(v) for k, v in
                (kv.split("=", 1) for kv in args.step_option)}
        kernels["new, " + ", ".join(args.step_option)] = (ROOT, opts)
    print(f"old kernel: {args.baseline} (exported to {old}); new: working tree {ROOT}; "
          f"load average {os.getloadavg()[0]:.1f}")
    exp = {"scheme": args.scheme, "dt": args.dt, "t_end": t_end, "what": "experiment"}
    best: dict[str, dict] = {}
    for rnd in range(0 if args.skip_experiment else args.repeat):
        for name, (path, step) in kernels.items():
            r = _child(path, {**exp, "step": step})
            print(f"  round {rnd + 1} {name}: wall {r['wall']:.2f} s, CPU {r['cpu']:.2f} s, "
                  f"sigma_x {r['sigma_x']:.2f} +- {r['sigma_x_se']:.2f} nm (second half), "
                  f"{(r['steps'] + r['splits']) / (20 * t_end / args.dt):.3f} evaluations per base step, "
                  f"{r['status']}", flush=True)
            if name not in best or r["wall"] < best[name]["wall"]:
                best[name] = {**r, "cpu_best": min(r["cpu"], best.get(name, {}).get("cpu_best", math.inf))}
            else:
                best[name]["cpu_best"] = min(best[name]["cpu_best"], r["cpu"])
    # accuracy: seeds x 20 paths on fixed Brownian paths, paired with the old kernel at --ref-dt
    xs: dict[str, list] = {"ref": [], "ref_new": [], **{name: [] for name in kernels}}
    for seed in range(2, 2 + args.seeds):
        acc = {"what": "accuracy", "scheme": args.scheme, "bdt": args.dt, "t_acc": t_acc, "paths": 20,
               "seed": seed}
        runs = [("ref", old, args.ref_dt, {}), ("ref_new", ROOT, args.ref_dt, {})]
        runs += [(name, path, args.dt, step) for name, (path, step) in kernels.items()]
        for key, path, dt, step in runs:
            xs[key].append(np.array(_child(path, {**acc, "dt": dt, "step": step})["x"]))
    X = {k: np.concatenate(v) for k, v in xs.items()}
    errs = {k: sigma_ratio(X[k], X["ref"]) for k in (*kernels, "ref_new")}
    ref = math.sqrt(X["ref"].var(axis=0, ddof=1).mean())
    print(f"\npaper experiment: 20 paths x {t_end:g} s, scheme {args.scheme}, dt {args.dt:.4g} s, "
          f"best of {args.repeat}; sigma_x error: {args.seeds} x 20 paths x {t_acc:g} s, window (T/4, T]")
    head = ("kernel", "wall [s]", "CPU [s]", "ns/step CPU", "sigma_x err (jackknife se)")
    print("{:18} {:>9} {:>8} {:>12} {:>27}".format(*head))
    for name in kernels:
        b = best.get(name, {"wall": math.nan, "cpu_best": math.nan, "steps": 1})
        e, se = errs[name]
        print(f"{name:18} {b['wall']:9.2f} {b['cpu_best']:8.2f} {b['cpu_best'] / b['steps'] * 1e9:12.0f} "
              f"{e:+18.2%} +- {se:.2%}")
    ratio_w = {k: best[k]["wall"] / best["old"]["wall"] for k in kernels} if best else {}
    ratio_c = {k: best[k]["cpu_best"] / best["old"]["cpu_best"] for k in kernels} if best else {}
    for k in list(kernels)[1:]:
        if best:
            print(f"{k} / old: wall {ratio_w[k]:.3f}, CPU {ratio_c[k]:.3f}")
    print(f"sigma_x reference (old kernel, dt "
          f"{args.ref_dt:.3g} s, same Brownian paths) {ref:.3f} nm; new kernel at that dt against it: "
          f"{errs['ref_new'][0]:+.2%} +- {errs['ref_new'][1]:.2%}; target: wall < 10 s, |sigma_x err| < 2 %")
    if args.json:
        res = {"baseline": args.baseline, "scheme": args.scheme, "dt": args.dt, "t_end": t_end, "best": best,
               "sigma_x_ref": ref, "sigma_x_err": errs, "seeds": args.seeds,
               "ratio_wall": ratio_w, "ratio_cpu": ratio_c, "load_average": os.getloadavg()[0]}
        tmp = args.json + ".tmp"
        with open(tmp, "w") as f:
            json.dump(res, f, indent=1)
        os.replace(tmp, args.json)


if __name__ == "__main__":
    main()
