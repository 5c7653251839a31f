"""``nanofb check DESIGN [--json] [--margin R] [--travel L] [--junit FILE]``.

Exit status: 0 every condition passes, 1 some condition fails, 2 unusable input.
"""

from __future__ import annotations

import argparse
import math
import sys

from . import UsageError, load_design_arg, write_output

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``check`` subcommand."""
    p = subparsers.add_parser(
        "check",
        help="check a design against every condition of the paper and nanofb's own",
        description=(
            "Evaluate every inequality a design must meet (the paper's and nanofb's, see "
            "docs/conditions.md) and print a table. Exit 0 if all pass, 1 if any fails, "
            "2 for unusable input."
        ),
    )
    p.add_argument("design", help="design file (TOML) or preset:NAME")
    p.add_argument("--json", action="store_true", help="print exactly one JSON object (SI units) on stdout")
    p.add_argument("--margin", type=float, default=10.0, metavar="R",
                   help="how many times smaller the left side of a '<<' condition must be (default 10)")
    p.add_argument("--travel", default=None, metavar="LENGTH",
                   help="intended travel, with units, e.g. '60 nm' (default: v_star * 20 s)")
    p.add_argument("--junit", default=None, metavar="FILE", help="also write a JUnit XML report to FILE")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``nanofb check``; returns the exit status."""
    from .._design_file import _quantity
    from ..check import check_design

    design = load_design_arg(args.design)
    if not math.isfinite(args.margin) or args.margin < 1:
        raise UsageError(f"--margin: must be a finite number >= 1, got {args.margin:g}")
    travel = None if args.travel is None else _quantity(args.travel, "nm", "--travel")
    if travel is not None and travel < 0:
        raise UsageError(f"--travel: must be >= 0, got {args.travel!r}")
    result = check_design(design, margin=args.margin, travel=travel)
    if args.junit:
        write_output(args.junit, result.to_junit_xml(), "--junit")
    if args.json:
        sys.stdout.write(result.to_json() + "\n")
    else:
        print(result.table())
    return 0 if result.all_passed else 1
