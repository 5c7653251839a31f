"""``nanofb check DESIGN [--json] [--margin R] [--travel L] [--junit FILE]``.

Exit status: 0 every condition passes, 1 some condition fails, 2 unusable input.
"""

from __future__ import annotations

import argparse
import sys

from .._inputs import resolve_design
from ..check import check_design, sampled_cost_note
from . import check_output, write_output

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``check`` subcommand."""
    p = subparsers.add_parser(
        "check",
        help="check a design against every condition of the paper and nanofb's own",
        description=(
            "Evaluate every inequality a design must meet (the paper's and nanofb's, see "
            "docs/conditions.md; the window-filter ones for the paper estimator only), and the stability "
            "of the sampled loop as the design's controller runs it (sampled_loop_stable), and print a "
            "table. Exit 0 if all pass, 1 if any fails, "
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
    check_output(args.junit, "--junit")
    design = resolve_design(args.design)
    result = check_design(design, margin=args.margin, travel=args.travel)
    if args.junit:
        write_output(args.junit, result.to_junit_xml(), "--junit")
    if args.json:
        sys.stdout.write(result.to_json() + "\n")
    else:
        print(result.table())
        note = sampled_cost_note(design)
        if note:
            print(f"note: {note}")
        p = design.plant
        if p.D_eta > 0:  # the datasheet convention: one-sided density sqrt(2 D_eta)
            asd = (2.0 * p.D_eta) ** 0.5
            print(f"note: D_eta = {p.D_eta:.4g} nN**2*s (two-sided) is a one-sided sensor noise density of "
                  f"{1e3 * asd:.4g} pN/Hz**0.5, or {1e6 * asd / p.k_c:.4g} fm/Hz**0.5 of deflection at "
                  f"k_c = {p.k_c:g} N/m (D_eta = ASD**2/2)")
        if p.temperature is not None:
            print(f"note: temperature = {p.temperature:g} K gives D_xi = 2 k_B T F_f1/v* = "
                  f"{p.D_xi:.4g} nN**2*s (fluctuation-dissipation at v*: the model's equivalent "
                  "temperature for the friction linearized about v*)")
    return 0 if result.all_passed else 1
