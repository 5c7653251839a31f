"""``nanofb design DESIGN -o OUT.toml [--objective NAME] [--vary k_x,k_I] [--bounds NAME:MIN:MAX]``.

Chooses gains meeting every ``nanofb check`` condition the gains can change,
with the largest margin or the best value of an objective, and writes the
design file. Exit status: 0 every adjustable condition passes, 1 some cannot
be met (conflicting or out of bounds), 2 unusable input.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from .._design_file import dump_design
from .._inputs import parse_bounds, parse_margin, parse_travel, resolve_design
from ..analysis import OBJECTIVES, design_gains
from . import UsageError, check_figure_output, check_output

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``design`` subcommand."""
    p = subparsers.add_parser(
        "design",
        help="choose gains that meet every condition of nanofb check",
        description=(
            "Search the gains (k_x [N/m], k_I [N/(m*s)], optionally T [s], gamma_ft [1/s]) for the largest "
            "margin over every condition of 'nanofb check' they can change, or minimize an objective "
            "subject to them; write the resulting design file. Conditions fixed by the plant are reported "
            "with what they would need."
        ),
    )
    p.add_argument("design", help="design file (TOML) or preset:NAME")
    p.add_argument("-o", "--output", required=True, metavar="OUT.toml", help="design file to write")
    p.add_argument("--objective", default="margin", choices=tuple(OBJECTIVES),
                   help="what to optimize (default margin)")
    p.add_argument("--vary", default="k_x,k_I", metavar="NAMES",
                   help="comma-separated gains to choose among k_x,k_I,T,gamma_ft (default k_x,k_I)")
    p.add_argument("--bounds", action="append", default=[], metavar="NAME:MIN:MAX",
                   help="search bounds of one gain (repeatable), SI numbers")
    p.add_argument("--margin", type=float, default=10.0, metavar="R", help="'<<' factor (default 10)")
    p.add_argument("--travel", default=None, metavar="LENGTH", help="travel with units, e.g. '60 nm'")
    p.add_argument("--json", action="store_true", help="print exactly one JSON object on stdout")
    p.add_argument("--plot", default=None, metavar="FILE", help="also write a bar chart of the margins")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``nanofb design``; returns the exit status."""
    check_output(args.output, "--output")
    check_figure_output(args.plot, "--plot")
    design = resolve_design(args.design)
    margin, travel = parse_margin(args.margin), parse_travel(args.travel)
    variables = tuple(v.strip() for v in args.vary.split(",") if v.strip())
    bounds = dict(parse_bounds(text, "bounds") for text in args.bounds)
    result = design_gains(design, objective=args.objective, variables=variables, bounds=bounds,
                          margin=margin, travel=travel, progress=False if args.no_progress else None)
    gains = ", ".join(f"{k} = {v:.6g}" for k, v in result.gains.items())
    what = OBJECTIVES[args.objective].description
    comment = (f"written by 'nanofb design' from {design.name!r}: objective {args.objective} "
               f"({what}) = {result.objective_value:.6g}\n{gains}\n{result.message}")
    try:
        dump_design(result.design, args.output, comment=comment)
    except OSError as exc:
        raise UsageError(f"--output: cannot write {args.output!r} ({exc.strerror or exc})") from None
    if args.plot:
        import matplotlib  # only when a plot is asked for: matplotlib is slow to import

        matplotlib.use("Agg")
        try:
            result.plot().savefig(args.plot)
        except (OSError, ValueError) as exc:
            raise UsageError(f"--plot: cannot write {args.plot!r} ({exc})") from None
    if args.json:
        out = result.to_dict()
        out["output"] = args.output
        sys.stdout.write(json.dumps(out, allow_nan=False) + "\n")
    else:
        print(f"gains: {gains}")
        print(f"objective {args.objective}: {result.objective_value:.6g} ({what})")
        width = max(len(m.name) for m in result.margins)
        for m in result.margins:
            state = "pass" if m.passed else "FAIL"
            kind = "adjustable" if m.adjustable else ("not varied" if m.gain_dependent else "fixed by plant")
            marg = f"{m.margin:+.3g}" if math.isfinite(m.margin) else ("+inf" if m.margin > 0 else "-inf")
            tail = f"  needs: {m.need.split(': ', 1)[1]}" if m.need else ""
            print(f"  {m.name:{width}s}  {state}  margin {marg:>7s} decades  {kind}{tail}")
        print(result.message)
        print(f"design written to {args.output}")
    return 0 if result.success else 1
