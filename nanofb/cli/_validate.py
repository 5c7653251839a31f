"""``nanofb validate DESIGN [--paths N] [--t-end T] [--controller NAME] [--scheduler S] [--json]``.

Judged against the design's spec (``[spec]``, or the defaults); see :mod:`nanofb.validate`.

Exit status: 0 validated, 1 not validated, 2 unusable input.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
from collections.abc import Iterator
from typing import Any

from .._inputs import resolve_design
from .._params import DesignError
from . import UsageError, check_output, write_output

__all__ = ["register", "run", "open_scheduler"]


@contextlib.contextmanager
def open_scheduler(spec: str | None) -> Iterator[Any]:
    """A Dask client for ``--scheduler SPEC`` (one cluster for all the runs), or ``None`` without one."""
    if spec is None:
        yield None
        return
    try:
        from ..sim.dask_backend import connect, parse_scheduler  # Dask is optional: only with --scheduler
    except ImportError as exc:
        raise UsageError(f"--scheduler: {exc}") from None
    try:
        parse_scheduler(spec)
    except DesignError as exc:
        raise UsageError(f"--scheduler: {exc.problem}") from None
    with connect(spec) as client:
        yield client


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``validate`` subcommand."""
    p = sub.add_parser(
        "validate",
        help="simulate a design (and, for a robust spec, its uncertainty box) against its spec",
        description="Run the nonlinear ensemble on a design with its own estimator (and, when its spec is "
        "robust, on the corners of its uncertainty box and seeded samples inside it); judge divergence, "
        "mean tracking error, sigma_x (95 % upper confidence bounds) and stick-slip against the design's "
        "[spec] (defaults: a/4, a/4, stick-slip forbidden), with the linear predictions beside. "
        "Exit 0 if validated, 1 if not, 2 for unusable input.",
    )
    p.add_argument("design", help="design file (TOML) or preset:NAME")
    p.add_argument("--paths", type=int, default=20, help="paths per run (default 20)")
    p.add_argument("--t-end", type=float, default=None,
                   help="duration of each run [s], a multiple of Ts (default 10x the slowest closed-loop "
                   "time constant, at most 20 s)")
    p.add_argument("--controller", default=None,
                   help="controller (default the design's controller.estimator; also the idealizations "
                   "analysis, ideal, or paper-zoh)")
    p.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    p.add_argument("--no-corners", action="store_true", help="skip the corners of the uncertainty box")
    p.add_argument("--max-corners", type=int, default=8, help="at most this many corners (default 8)")
    p.add_argument("--samples", type=int, default=4,
                   help="seeded random plants inside the uncertainty box for a robust spec (default 4)")
    p.add_argument("--scheduler", default=None,
                   help="Dask scheduler for the ensembles: an address, 'local' (default: local threads)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object (conditions as in check, corners, runs)")
    p.add_argument("--junit", default=None, metavar="FILE", help="also write a JUnit XML report")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--force", action="store_true",
                   help="run even when the cost pre-flight finds the runs absurdly long or large")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``nanofb validate``; returns the exit status."""
    from ..sim import CONTROLLERS  # numba: kept out of `nanofb --help`
    from ..validate import validate_design  # imports the simulator (numba)

    check_output(args.junit, "--junit")
    design = resolve_design(args.design)
    if args.controller is not None and (args.controller not in CONTROLLERS or args.controller == "open-loop"):
        raise UsageError(
            f"--controller: unknown feedback controller {args.controller!r}; known: "
            + ", ".join(k for k in CONTROLLERS if k != "open-loop")
        )
    if args.paths < 3:
        raise UsageError(f"--paths: need >= 3 (the standard error of sigma_x needs 3), got {args.paths}")
    if args.t_end is not None and not (math.isfinite(args.t_end) and args.t_end > 0):
        raise UsageError(f"--t-end: must be > 0, got {args.t_end:g}")
    if args.samples < 0:
        raise UsageError(f"--samples: need >= 0, got {args.samples}")
    with open_scheduler(args.scheduler) as scheduler:
        res = validate_design(
            design,
            controller=args.controller,
            n_paths=args.paths,
            t_end=args.t_end,
            seed=args.seed,
            corners=not args.no_corners,
            max_corners=args.max_corners,
            samples=args.samples,
            scheduler=scheduler,
            progress=not (args.no_progress or args.json),
            force=args.force,
        )
    if args.junit:
        write_output(args.junit, res.to_junit_xml(), "--junit")
    if args.json:
        sys.stdout.write(json.dumps(res.to_dict(), allow_nan=False, default=float) + "\n")
    else:
        print(res.check.table().replace("nanofb check", "nanofb validate"))
        for note in res.notes:
            print(f"note: {note}")
        print(res.summary_line())
    return 0 if res.all_passed else 1
