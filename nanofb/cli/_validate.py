"""``nanofb validate DESIGN [--paths N] [--t-end T] [--controller NAME] [--json]``.

Exit status: 0 validated, 1 not validated, 2 unusable input.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from .._inputs import resolve_design
from . import UsageError, check_output, write_output

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``validate`` subcommand."""
    p = sub.add_parser(
        "validate",
        help="simulate a design (and its uncertainty corners) against the linear predictions",
        description="Run the nonlinear ensemble on a design and on the corners of its uncertainty box; "
        "check divergence, mean tracking error, sigma_x and stick-slip against the linear "
        "theory. Exit 0 if validated, 1 if not, 2 for unusable input.",
    )
    p.add_argument("design", help="design file (TOML) or preset:NAME")
    p.add_argument("--paths", type=int, default=20, help="paths per run (default 20)")
    p.add_argument("--t-end", type=float, default=20.0, help="duration of each run [s] (default 20)")
    p.add_argument("--controller", default="paper", help="estimator realization: paper, analysis, ideal")
    p.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    p.add_argument("--rtol", type=float, default=0.2, help="model tolerance on sigma_x (default 0.2)")
    p.add_argument("--no-corners", action="store_true", help="skip the corners of the uncertainty box")
    p.add_argument("--max-corners", type=int, default=8, help="at most this many corners (default 8)")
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
    if args.controller not in CONTROLLERS or args.controller == "open-loop":
        raise UsageError(
            f"--controller: unknown feedback controller {args.controller!r}; known: "
            + ", ".join(k for k in CONTROLLERS if k != "open-loop")
        )
    if args.paths < 3:
        raise UsageError(f"--paths: need >= 3 (the standard error of sigma_x needs 3), got {args.paths}")
    if not (math.isfinite(args.t_end) and args.t_end > 0):
        raise UsageError(f"--t-end: must be > 0, got {args.t_end:g}")
    res = validate_design(
        design,
        controller=args.controller,
        n_paths=args.paths,
        t_end=args.t_end,
        seed=args.seed,
        rtol=args.rtol,
        corners=not args.no_corners,
        max_corners=args.max_corners,
        progress=not (args.no_progress or args.json),
        force=args.force,
    )
    if args.junit:
        write_output(args.junit, res.to_junit_xml(), "--junit")
    if args.json:
        sys.stdout.write(json.dumps(res.to_dict(), allow_nan=False, default=float) + "\n")
    else:
        print(res.check.table().replace("nanofb check", "nanofb validate"))
        print(
            f"validated {res.corners} uncertainty corners besides the nominal plant; "
            f"{'VALIDATED' if res.all_passed else 'NOT validated'}"
        )
    return 0 if res.all_passed else 1
