"""``nanofb reproduce``: regenerate the paper's analysis and figures into a report."""

from __future__ import annotations

import argparse
from dataclasses import replace

from .._design_file import load_design
from . import check_output_dir


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``reproduce`` subcommand."""
    p = sub.add_parser(
        "reproduce",
        help="reproduce the paper on its built-in presets and write a report",
        description="Reproduce the paper's analysis and simulations on the built-in paper "
        "presets; writes DIR/report.md with PNG figures beside it.",
    )
    p.add_argument(
        "--out", default="nanofb-report", metavar="DIR", help="output folder (default nanofb-report)"
    )
    p.add_argument("--quick", action="store_true", help="fewer paths and shorter runs (under a minute)")
    p.add_argument("--seed", type=int, default=0, help="seed of every ensemble (default 0)")
    p.add_argument("--paths", type=int, default=None, help="paths per ensemble (default 20, quick 6)")
    p.add_argument("--t-end", type=float, default=None,
                   help="duration of each run [s] (default 5, quick 3; the paper's runs last 20)")
    p.add_argument("--design", default=None, metavar="FILE",
                   help="design file of the 'What works' section (default "
                        "examples/weak-noise-quiet-design.toml where it exists)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--force", action="store_true",
                   help="run even when the cost pre-flight finds the runs absurdly long or large")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``nanofb reproduce``; returns the exit status."""
    from ..report import reproduce  # imports the simulator (numba): kept out of `nanofb --help`
    from ..validate import RunSettings  # the simulator too

    check_output_dir(args.out, "--out")
    design_file = None
    if args.design is not None:
        load_design(args.design)  # a bad file is a usage error (exit 2) before any simulation
        design_file = args.design
    settings = RunSettings.for_mode(quick=args.quick, seed=args.seed, progress=not args.no_progress,
                                    force=args.force)
    if args.paths is not None:
        settings = replace(settings, n_paths=args.paths)
    if args.t_end is not None:
        settings = replace(settings, t_end=args.t_end)
    res = reproduce(out=args.out, quick=args.quick, settings=settings, design_file=design_file)
    counts: dict[str, int] = {}
    for r in res.rows:
        counts[r.verdict] = counts.get(r.verdict, 0) + 1
    print(
        f"nanofb reproduce: {len(res.rows)} claims checked: "
        + ", ".join(f"{v} {k}" for k, v in sorted(counts.items()))
    )
    for i, (text, _anchor) in enumerate(res.conclusions, 1):
        print(f"  {i}. {text}")
    print(
        f"report written to {res.report.resolve()} ({len(res.figures)} figures beside it, "
        f"{res.wall_time_s:.0f} s)"
    )
    return 0
