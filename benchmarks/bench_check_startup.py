"""Start-up time of ``nanofb check``: no cache, cold cache, warm cache (and a baseline tree).

Each configuration runs ``python -m nanofb check DESIGN --json`` in a fresh
interpreter ``--repeat`` times and reports the median wall time and the median
CPU time of the child (user + sys, from ``getrusage``; it is the steadier number
on a loaded machine). All runs must print the same JSON, which is checked.

* ``no cache``: ``NANOFB_NO_CACHE=1``, every start derives everything (the
  behaviour before the cache);
* ``cold``: an empty cache folder each time (derive, then write the entries);
* ``warm``: the entries written by a previous run are read;
* ``imports``: ``python -c "import nanofb.cli, nanofb.check"``, the floor the
  cache cannot lower;
* ``baseline`` (with ``--baseline DIR``): the same command with ``DIR`` (a
  source tree holding ``nanofb/``, e.g. an export of the commit before the
  cache) first on ``PYTHONPATH``.

Usage::

    python benchmarks/bench_check_startup.py [--design FILE] [--repeat N] [--baseline DIR]
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _run(cmd: list[str], env: dict[str, str]) -> tuple[float, float, str, int]:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, cwd=ROOT, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if proc.returncode not in (0, 1):
        raise SystemExit(f"{' '.join(cmd)} failed ({proc.returncode}): {proc.stderr.strip()}")
    return wall, cpu, proc.stdout, proc.returncode


def _env(**changes: str | None) -> dict[str, str]:
    env = dict(os.environ)
    env.pop("NANOFB_NO_CACHE", None)
    for key, value in changes.items():
        if value is None:
            env.pop(key, None)
        else:
            env[key] = value
    return env


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--design", default=str(ROOT / "examples" / "paper-feedback.toml"))
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--baseline", default=None, metavar="DIR",
                        help="source tree (holding nanofb/) of the code to compare against")
    args = parser.parse_args()
    check = [sys.executable, "-m", "nanofb", "check", args.design, "--json"]
    imports = [sys.executable, "-c", "import nanofb.cli, nanofb.check"]

    results: dict[str, list[tuple[float, float]]] = {}
    outputs: dict[str, set[str]] = {}
    with tempfile.TemporaryDirectory(prefix="nanofb-bench-") as tmp:
        warm_dir = str(Path(tmp) / "warm")
        configs: list[tuple[str, list[str], object]] = []
        if args.baseline:
            base = str(Path(args.baseline).resolve())
            path = os.pathsep.join(p for p in (base, os.environ.get("PYTHONPATH")) if p)
            configs.append(("baseline", check, lambda i: _env(PYTHONPATH=path, NANOFB_NO_CACHE="1")))
        configs += [
            ("no cache", check, lambda i: _env(NANOFB_NO_CACHE="1")),
            ("cold", check, lambda i: _env(NANOFB_CACHE_DIR=str(Path(tmp) / f"cold{i}"))),
            ("warm", check, lambda i: _env(NANOFB_CACHE_DIR=warm_dir)),
            ("imports", imports, lambda i: _env()),
        ]
        _run(check, _env(NANOFB_CACHE_DIR=warm_dir))  # fill the warm folder
        for name, cmd, env_of in configs:
            for i in range(args.repeat):
                wall, cpu, out, code = _run(cmd, env_of(i))  # type: ignore[operator]
                results.setdefault(name, []).append((wall, cpu))
                if cmd is check:
                    outputs.setdefault(name, set()).add(f"{code}\n{out}")
                print(f"  {name:9s} run {i + 1}: wall {wall:6.2f} s, cpu {cpu:6.2f} s", file=sys.stderr)

    same = len(set().union(*outputs.values())) == 1
    ref = "baseline" if args.baseline else "no cache"
    ref_wall = statistics.median(w for w, _ in results[ref])
    ref_cpu = statistics.median(c for _, c in results[ref])
    print(f"nanofb check {Path(args.design).name}, median of {args.repeat} fresh interpreters")
    head_wall, head_cpu = f"{ref}/this wall", f"{ref}/this cpu"
    print(f"{'config':10s} {'wall [s]':>9s} {'cpu [s]':>9s} {head_wall:>20s} {head_cpu:>19s}")
    for name, runs in results.items():
        wall = statistics.median(w for w, _ in runs)
        cpu = statistics.median(c for _, c in runs)
        print(f"{name:10s} {wall:9.2f} {cpu:9.2f} {ref_wall / wall:20.2f} {ref_cpu / cpu:19.2f}")
    print(f"identical JSON and exit code across {', '.join(outputs)}: {'yes' if same else 'NO'}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
