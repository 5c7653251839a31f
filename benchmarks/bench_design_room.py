"""``design --validate`` on the room-temperature preset, robust over its box: time against the 3 min target.

Issue 20: "design --validate on the new preset, robust over its box, at most 3 min on 2 cores with a
warm cache". One warm-up (numba compiled, symbolic cache filled), then the timed search; the
validation of the design it writes is timed beside it (``nanofb validate`` repeats that run).

    python benchmarks/bench_design_room.py [--repeat N]

Prints the wall and CPU seconds of each stage and the ratio of the search's wall time to 180 s.
"""

from __future__ import annotations

import argparse
import os
import time

from nanofb import PRESETS
from nanofb.design import design_validate, spec_limits
from nanofb.validate import validate_design

TARGET_S = 180.0


def _timed(fn):
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w, time.process_time() - c


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args()
    d = PRESETS["room-temperature"]
    print(f"cores: {os.cpu_count()}, load: {os.getloadavg()[0]:.2f}")
    _, w, c = _timed(lambda: spec_limits(d))  # warm-up: numba, symbolic cache
    print(f"warm-up (limit analysis): {w:.1f} s wall, {c:.1f} s CPU")
    for i in range(args.repeat):
        r, w, c = _timed(lambda: design_validate(d, progress=False))
        verdict = "VALIDATED" if r.validated else "NOT validated"
        print(f"round {i + 1}: design --validate {verdict} {r.design.controller.estimator}, feed-forward "
              f"{'on' if r.design.controller.feedforward else 'off'}, k_x = {r.design.controller.k_x:g} N/m, "
              f"k_I = {r.design.controller.k_I:g} N/(m*s), Ts = {r.design.controller.sample_period:g} s: "
              f"{w:.1f} s wall, {c:.1f} s CPU; ratio to the {TARGET_S:.0f} s target: {w / TARGET_S:.2f}")
        found = r.design
        v, w2, c2 = _timed(lambda: validate_design(found, progress=False))  # noqa: B023 (called at once)
        print(f"         nanofb validate of that design: {'pass' if v.all_passed else 'FAIL'} in "
              f"{w2:.1f} s wall, {c2:.1f} s CPU ({w2 / w:.2f} of the search)")


if __name__ == "__main__":
    main()
