"""``nanofb sweep DESIGN --x KEY:MIN:MAX:N [--y KEY:MIN:MAX:N] [--log | --xlog | --ylog] -o sweep.nc``.

One ensemble per grid cell; resumable through the cell store ``sweep.nc.cells/``. Exit status:
0 done, 2 unusable input, 130 interrupted (rerun the same command to continue).
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from .. import _schema
from .._inputs import resolve_design
from .._io import OutputPathError, atomic_savefig
from .._params import DesignError
from . import UsageError, check_figure_output, check_output
from ._simulate import _positive, _seed

__all__ = ["register", "run"]

_KEYS_HELP = ("KEY is any number of a design file, as section.name: " + _schema.keys_help() + ". MIN and "
              "MAX are plain numbers in the unit shown or quoted quantities with units "
              "('plant.F_f2:0 nN:15 nN:4'). N >= 1 values, linear unless "
              "--xlog/--ylog (or --log for both; then MIN > 0).")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``sweep`` subcommand."""
    p = subparsers.add_parser(
        "sweep",
        help="one ensemble per cell of a grid over one or two design keys (resumable, Dask-ready)",
        description="Simulate one ensemble per grid cell and store, per cell and with units: mean tracking "
        "error and sigma_x with their standard errors, the stick-slip index, paths by status, wall time, "
        "and the design reason of cells that failed. Every cell uses the same seed. Each finished cell "
        "is stored in OUTPUT.cells/ as it finishes; rerunning the same command continues an "
        "interrupted sweep. " + _KEYS_HELP,
    )
    p.add_argument("design", help="design TOML file or preset:NAME")
    p.add_argument("--x", required=True, metavar="KEY:MIN:MAX:N",
                   help="x axis, e.g. controller.k_x:0.1:10:10")
    p.add_argument("--y", default=None, metavar="KEY:MIN:MAX:N",
                   help="optional y axis, e.g. plant.F_f2:0:15:5")
    p.add_argument("--xlog", action="store_true", help="geometric spacing on the x axis (MIN > 0)")
    p.add_argument("--ylog", action="store_true", help="geometric spacing on the y axis (MIN > 0)")
    p.add_argument("--log", action="store_true", help="geometric spacing on both axes (= --xlog --ylog)")
    p.add_argument("--controller", default="paper", help="open-loop, paper, paper-zoh, analysis, ideal")
    p.add_argument("--paths", type=_positive(int), default=20, help="paths per cell, >= 2 (default 20)")
    p.add_argument("--t-end", type=_positive(float), default=1.0, help="duration [s] (default 1)")
    p.add_argument("--seed", type=_seed, default=0, help="seed, the same for every cell (default 0)")
    p.add_argument("--dt", type=_positive(float), default=None, help="base step [s] (default: automatic)")
    p.add_argument("--model", default="inertial", help="inertial or overdamped")
    p.add_argument("--friction", default=None,
                   help="smooth, paper or linear (default the design's [plant] friction)")
    p.add_argument("--scheme", default="exponential", help="exponential, euler or implicit")
    p.add_argument("--window", type=float, nargs=2, metavar=("T0", "T1"), default=None,
                   help="stationary window [s] of the metrics (default: second half)")
    p.add_argument("-o", "--output", required=True,
                   help="netCDF file to write (cells stored in OUTPUT.cells/)")
    p.add_argument("--scheduler", default=None, metavar="SPEC",
                   help="run cells as Dask tasks: local (one worker process per core), local:N (N up to the "
                   "cores; local:N:oversubscribe for more), or the address of a running scheduler, "
                   "tcp://HOST:PORT (default: in this process)")
    p.add_argument("--plot", default=None, metavar="FILE",
                   help="also write the map of --metric (png, pdf, svg)")
    p.add_argument("--metric", default="sigma_x", help="metric of --plot (default sigma_x)")
    p.add_argument("--json", action="store_true", help="print one JSON object with the summary on stdout")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _option(exc: DesignError) -> str:
    return {"x": "--x", "y": "--y", "n_paths": "--paths", "t_end": "--t-end", "window": "--window",
            "scheduler": "--scheduler", "controller": "--controller", "model": "--model",
            "friction": "--friction", "scheme": "--scheme", "seed": "--seed"}.get(exc.key, exc.key)


def _save_figure(fig, path: str) -> None:
    """Save to a temporary file in the same folder, then rename it into place."""
    import matplotlib.pyplot as plt  # matplotlib is slow to import: only when drawing

    try:
        atomic_savefig(fig, path, dpi=120, bbox_inches="tight")
    finally:
        plt.close(fig)


def run(args: argparse.Namespace) -> int:
    """Run ``nanofb sweep``; returns the exit status."""
    # the sweep layer loads numba (via sim): kept out of `nanofb --help`
    from ..sweep import METRICS, parse_axis, plot_sweep, sweep

    try:
        x = parse_axis(args.x, log=args.xlog or args.log, option="--x")
        y = None if args.y is None else parse_axis(args.y, log=args.ylog or args.log, option="--y")
    except DesignError as exc:
        raise UsageError(str(exc)) from None
    if args.y is None and args.ylog:
        raise UsageError("--ylog: there is no --y axis")
    if args.plot and args.metric not in (*METRICS, "stick_slip"):
        raise UsageError(f"--metric: unknown {args.metric!r}; choose one of {', '.join(METRICS)}")
    check_output(args.output, "-o")  # a folder, a read-only or missing folder: refused before any cell
    cells = args.output + ".cells"
    if os.path.exists(cells) and not os.path.isdir(cells):
        raise UsageError(f"-o: cannot keep the cells in {cells!r}: it is a file, not a folder")
    check_figure_output(args.plot, "--plot")
    scheduler = args.scheduler
    if scheduler is not None:
        try:
            from ..sim.dask_backend import parse_scheduler  # Dask is optional: only with --scheduler
        except ImportError as exc:
            raise UsageError(f"--scheduler: {exc}") from None
        try:
            parse_scheduler(scheduler)
        except DesignError as exc:
            raise UsageError(f"--scheduler: {exc.problem}") from None
    design = resolve_design(args.design)
    try:
        res = sweep(design, x=x, y=y, controller=args.controller, n_paths=args.paths, t_end=args.t_end,
                    seed=args.seed, dt=args.dt, model=args.model, friction=args.friction, scheme=args.scheme,
                    window=tuple(args.window) if args.window else None, scheduler=scheduler,
                    store=args.output + ".cells", progress=not args.no_progress, verbose=True)
    except DesignError as exc:
        if exc.file is None and exc.key in ("x", "y", "n_paths", "t_end", "window", "scheduler", "controller",
                                            "model", "friction", "scheme", "seed"):
            raise UsageError(f"{_option(exc)}: {exc.problem}") from None
        raise
    except KeyboardInterrupt:
        print(f"nanofb sweep: interrupted; finished cells are kept in {args.output}.cells/: rerun the same "
              "command to continue", file=sys.stderr)
        raise
    try:
        res.to_netcdf(args.output)
    except OutputPathError as exc:
        raise UsageError(f"-o: {exc}") from None
    except OSError as exc:
        raise UsageError(f"-o: cannot write {args.output!r}: {exc.strerror or exc}") from None
    summary = {**res.summary(), "output": args.output, "store": args.output + ".cells"}
    if args.plot:
        handle = plot_sweep(res, args.metric)
        try:
            _save_figure(handle.figure, args.plot)
        except (OSError, ValueError) as exc:
            why = getattr(exc, "strerror", None) or exc
            raise UsageError(f"--plot: cannot write {args.plot!r}: {why}") from None
        summary["plot"] = args.plot
        summary["boundary"] = handle.boundary_note
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"{summary['cells']} cells ({summary['cells_run']} run, {summary['cells_reused']} reused, "
              f"{summary['cells_failed']} failed), wall {summary['wall_time_s']:.2f} s; wrote {args.output}")
        for reason in summary["failures"]:
            print(f"  failed: {reason}")
        if args.plot:
            print(f"wrote {args.plot} ({summary['boundary']})")
    return 0
