"""``nanofb export DESIGN [--format json|c|python-control] [-o FILE]``: the controller leaves nanofb.

Writes the complete sampled controller of the design's estimator (``paper``, ``direct``,
``kalman``): estimator numbers, integrator, lattice feed-forward, reference ramp, sample period,
units (``docs/export.md``). ``json``: the versioned document; ``c``: a C99 header with
``nanofb_init``/``nanofb_step`` (``-DNANOFB_FLOAT32`` for float32); ``python-control``: the
document, which ``nanofb.export.load_statespace(FILE)`` reloads as a discrete ``StateSpace``.
Without ``-o`` the text goes to stdout. Exit 0, or 2 for unusable input.
"""

from __future__ import annotations

import argparse
import sys

from .._inputs import resolve_design
from . import check_output, write_output

__all__ = ["register", "run"]

_FORMATS = ("json", "c", "python-control")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``export`` subcommand."""
    p = subparsers.add_parser(
        "export",
        help="write the design's sampled controller as JSON, C or python-control",
        description=(
            "Write the complete sampled controller of the design's estimator (estimator matrices, "
            "integrator, feed-forward with its lattice model, reference ramp, sample period, units of "
            "every input and output) for a DSP or FPGA: a versioned JSON document, a C99 header "
            "(double; -DNANOFB_FLOAT32 for float32), or the document for python-control "
            "(nanofb.export.load_statespace). See docs/export.md."
        ),
    )
    p.add_argument("design", help="design file (TOML) or preset:NAME")
    p.add_argument("--format", choices=_FORMATS, default="json", help="output format (default json)")
    p.add_argument("-o", "--output", default=None, metavar="FILE", help="file to write (default: stdout)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``nanofb export``; returns the exit status."""
    check_output(args.output, "-o")
    design = resolve_design(args.design)
    from ..export import export_text  # imports the simulator (numba): only when the command runs

    text = export_text(design, format=args.format)
    if args.output is None:
        sys.stdout.write(text)
        return 0
    write_output(args.output, text, "-o")
    print(f"wrote {args.output} ({args.format}, controller {design.controller.estimator}, "
          f"Ts = {design.controller.sample_period:g} s)", file=sys.stderr)
    return 0
