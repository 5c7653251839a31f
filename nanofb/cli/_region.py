"""``nanofb region DESIGN --x NAME:MIN:MAX:N --y NAME:MIN:MAX:N [--log] [--sampled] [-o FILE] [--json]``.

Axes are two of ``k_x`` [N/m], ``k_I`` [N/(m*s)], ``T`` [s], ``gamma_ft`` [1/s]
(plain numbers in these units), and ``Ts`` [s] with ``--sampled``: the region of the sampled loop
as the design's controller runs it (its estimator, feed-forward, ``Ts``;
:func:`nanofb.analysis.sampled_region`) beside the continuous one. Exit status: 0 computed,
2 unusable input.
"""

from __future__ import annotations

import argparse
import json
import sys

from .._inputs import GAIN_AXES, SAMPLED_AXIS_UNITS, parse_axis, resolve_design
from ..analysis import axis_values, sampled_region, stability_region
from ..symbolic import PHASE_MODELS
from . import UsageError, check_figure_output

_AXES_TEXT = ", ".join(f"{a.name} [{a.unit}]" for a in GAIN_AXES.values())

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``region`` subcommand."""
    p = subparsers.add_parser(
        "region",
        help="stability region over two gains (nominal, robust, Floquet)",
        description=(
            f"Compute where in the plane of two of {_AXES_TEXT} the "
            "linearized error system is stable: the nominal Routh-Hurwitz boundary, the eigenvalue-verified "
            "region, the paper's robust bound and the exact robust set (designs with uncertainty), "
            "optionally the Floquet region. Writes a plot (-o) and/or a JSON summary (--json)."
        ),
    )
    p.add_argument("design", help="design file (TOML) or preset:NAME")
    p.add_argument("--x", required=True, metavar="NAME:MIN:MAX:N", help="x axis, e.g. k_x:0:1000:200")
    p.add_argument("--y", required=True, metavar="NAME:MIN:MAX:N", help="y axis, e.g. k_I:1e-2:1e12:200")
    p.add_argument("--log", action="store_true", help="geometric spacing on every axis with MIN > 0")
    p.add_argument("--xlog", action="store_true", help="geometric spacing on the x axis")
    p.add_argument("--ylog", action="store_true", help="geometric spacing on the y axis")
    p.add_argument("-o", "--output", default=None, metavar="FILE", help="write the plot (png, pdf, svg)")
    p.add_argument("--json", action="store_true", help="print exactly one JSON object on stdout")
    p.add_argument("--no-robust", action="store_true", help="skip the exact robust set")
    p.add_argument("--phase", default="auto", choices=("auto", *PHASE_MODELS),
                   help="phase model of the robust set (default auto: independent if Da != 0)")
    p.add_argument("--floquet", action="store_true", help="also the Floquet and frozen-time regions")
    p.add_argument("--floquet-grid", type=int, default=60, metavar="N", help="Floquet grid points per axis")
    p.add_argument("--n-sub", type=int, default=32, metavar="N", help="Floquet sub-intervals per period")
    p.add_argument("--mc-samples", type=int, default=200, metavar="N",
                   help="Monte Carlo samples per gain point for the robust cross-check (0: off)")
    p.add_argument("--seed", type=int, default=0, help="Monte Carlo seed")
    p.add_argument("--sampled", action="store_true",
                   help="the sampled-data region instead (spectral radius < 1 of the loop with the design's "
                   "estimator, feed-forward and Ts; axes may include Ts [s])")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _axis(text: str, option: str, sampled: bool) -> tuple[str, float, float, int]:
    """``parse_axis``, and with ``--sampled`` also ``Ts:MIN:MAX:N`` (MIN > 0)."""
    return parse_axis(text, option, keys=SAMPLED_AXIS_UNITS if sampled else None)


def _run_sampled(args: argparse.Namespace, design, xn, xs, yn, ys) -> int:
    c = design.controller
    result = sampled_region(design, estimator=c.estimator, feedforward=c.feedforward,
                            refine=c.estimator != "paper" or not {xn, yn} & {"Ts", "T"},
                            **{xn: xs, yn: ys}, **c.estimator_params())
    if args.output:
        import matplotlib  # only when a plot is asked for: matplotlib is slow to import

        matplotlib.use("Agg")
        try:
            result.plot().savefig(args.output)
        except (OSError, ValueError) as exc:
            raise UsageError(f"--output: cannot write {args.output!r} ({exc})") from None
    out = result.to_dict()
    out["output"] = args.output
    if args.json:
        sys.stdout.write(json.dumps(out, allow_nan=False, default=float) + "\n")
    else:
        stable = result.stable
        x0, y0 = result.design_point
        print(f"design {design.name!r}: sampled loop ({result.estimator}, feed-forward "
              f"{'on' if c.feedforward else 'off'}), {xs.size} x {ys.size} grid of {xn} [{result.unit(xn)}] "
              f"x {yn} [{result.unit(yn)}]; design point ({x0:g}, {y0:g})")
        print(f"  sampled-stable fraction        {float(stable.mean()):.4g}")
        print(f"  continuous-stable fraction     {float(result.continuous_stable.mean()):.4g}")
        if args.output:
            print(f"plot written to {args.output}")
    return 0


def run(args: argparse.Namespace) -> int:
    """Run ``nanofb region``; returns the exit status."""
    check_figure_output(args.output, "--output")
    design = resolve_design(args.design)
    xn, xlo, xhi, nx = _axis(args.x, "--x", args.sampled)
    yn, ylo, yhi, ny = _axis(args.y, "--y", args.sampled)
    if xn == yn:
        raise UsageError(f"--x and --y must differ, both are {xn}")
    for flag, lo, opt in ((args.xlog, xlo, "--xlog"), (args.ylog, ylo, "--ylog")):
        if flag and lo <= 0:
            raise UsageError(f"{opt}: geometric spacing needs MIN > 0, got {lo:g}")
    if args.n_sub < 1 or args.floquet_grid < 2 or args.mc_samples < 0:
        raise UsageError("--n-sub must be >= 1, --floquet-grid >= 2 and --mc-samples >= 0")
    xlog = args.xlog or (args.log and xlo > 0)
    ylog = args.ylog or (args.log and ylo > 0)
    xs = axis_values(xlo, xhi, nx, log=xlog)
    ys = axis_values(ylo, yhi, ny, log=ylog)
    if args.sampled:
        return _run_sampled(args, design, xn, xs, yn, ys)
    result = stability_region(
        design, axes=(xn, yn), **{xn: xs, yn: ys}, robust=False if args.no_robust else None, phase=args.phase,
        floquet=args.floquet, floquet_grid=args.floquet_grid, n_sub=args.n_sub, mc_samples=args.mc_samples,
        seed=args.seed, progress=False if args.no_progress else None,
    )
    if args.output:
        import matplotlib  # only when a plot is asked for: matplotlib is slow to import

        matplotlib.use("Agg")
        handle = result.plot()
        try:
            handle.savefig(args.output)
        except (OSError, ValueError) as exc:
            raise UsageError(f"--output: cannot write {args.output!r} ({exc})") from None
    out = result.to_dict()
    out["output"] = args.output
    if args.json:
        sys.stdout.write(json.dumps(out, allow_nan=False) + "\n")
    else:
        x0, y0 = result.design_point
        print(f"design {design.name!r}: {nx} x {ny} grid of {xn} x {yn}; design point ({x0:g}, {y0:g})")
        for k, v in out["summary"].items():
            print(f"  {k:32s} {v:.4g}")
        mc = result.monte_carlo
        if mc is not None:
            print(f"  Monte Carlo ({mc['n_samples']} samples x {mc['n_points']} points): "
                  f"{mc['exact_stable_mc_unstable']} exact-stable points with an unstable sample, "
                  f"{mc['mc_stable_exact_unstable']} exact-unstable points where no sample was unstable")
        if args.output:
            print(f"plot written to {args.output}")
    return 0
