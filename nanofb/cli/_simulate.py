"""``nanofb simulate``: run an ensemble and write it to netCDF."""

from __future__ import annotations

import argparse
import json
import math

from .._inputs import resolve_design
from .._io import OutputPathError
from .._params import DesignError
from . import UsageError, check_output

__all__ = ["register", "run"]


def _positive(kind):
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a {kind.__name__}, got {text!r}") from None
        if not (math.isfinite(value) and value > 0):
            raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
        return value

    return parse


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if not 0 <= value < 2**63:
        raise argparse.ArgumentTypeError(f"must be in [0, 2**63), got {text!r}")
    return value


class _RegistryHelp(str):
    """Help text that names the keys of a simulator registry, read when the help is printed.

    ``nanofb --help`` and the parsing of other commands build this parser too; reading the
    registries (``nanofb.sim``, which imports numba) only when argparse formats this option's
    help keeps them fast and the list true to the registry.
    """

    def __new__(cls, template: str, registry: str) -> _RegistryHelp:
        obj = super().__new__(cls, template)
        obj.registry = registry
        return obj

    def __mod__(self, params):  # argparse expands help with `help % params`
        from .. import sim  # numba: only when this help is shown

        return str(self).replace("{known}", ", ".join(getattr(sim, self.registry))) % params


def register(subparsers) -> None:
    """Add the ``simulate`` subcommand."""
    p = subparsers.add_parser(
        "simulate",
        help="simulate an ensemble of the nonlinear SDE with the sampled-data controller",
        description="Integrate the paper's Ito SDE (true plant = nominal + uncertainty) under a "
        "sampled-data controller and write the ensemble to netCDF.",
    )
    p.add_argument("design", help="design TOML file or preset:NAME")
    known = "{known} (default %(default)s)"
    p.add_argument("--controller", default=None,
                   help=_RegistryHelp("{known} (default: the design's controller.estimator, with its "
                                      "options; paper when the design chooses none)", "CONTROLLERS"))
    p.add_argument("--paths", type=_positive(int), default=20, help="number of paths (default 20)")
    p.add_argument("--t-end", type=_positive(float), default=20.0, help="duration [s] (default 20)")
    p.add_argument("--seed", type=_seed, default=0, help="seed (default 0)")
    p.add_argument("--dt", type=_positive(float), default=None, help="base step [s] (default: automatic)")
    p.add_argument("--Ts", type=_positive(float), default=None,
                   help="controller period [s] (default: the design's controller.Ts, else T/100)")
    p.add_argument("--save-every", type=_positive(float), default=None, help="output interval [s]")
    p.add_argument("--model", default="inertial", help=_RegistryHelp(known, "MODELS"))
    p.add_argument("--friction", default=None,
                   help=_RegistryHelp(known, "FRICTION_LAWS"))
    p.add_argument("--scheme", default="exponential",
                   help=_RegistryHelp(known, "SCHEMES"))
    p.add_argument("--window", type=float, nargs=2, metavar=("T0", "T1"), default=None,
                   help="stationary window [s] (default: second half)")
    p.add_argument("-o", "--output", default=None, help="netCDF file to write")
    p.add_argument("--json", action="store_true", help="print one JSON object with the summary")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--scheduler", default=None, metavar="SPEC",
                   help="run the paths as Dask tasks: local (one worker process per core), local:N, or the "
                   "address of a running scheduler, tcp://HOST:PORT; the result is bit-identical to the run "
                   "without (default: in this process)")
    p.add_argument("--chunk-paths", type=_positive(int), default=None, metavar="N",
                   help="paths per Dask task (default: one chunk per worker thread); needs --scheduler")
    p.add_argument("--force", action="store_true",
                   help="run even when the cost pre-flight finds the run absurdly long or large")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit code."""
    from ..sim import CONTROLLERS, FRICTION_LAWS, MODELS, SCHEMES, simulate  # numba: kept out of --help

    choices = ((args.controller, CONTROLLERS, "--controller"), (args.model, MODELS, "--model"),
               (args.friction, FRICTION_LAWS, "--friction"), (args.scheme, SCHEMES, "--scheme"))
    for name, reg, flag in choices:
        if name is not None and name not in reg:  # --friction: default the design's
            raise UsageError(f"{flag}: unknown {name!r}; known: {', '.join(reg)}")
    if args.window is not None and not args.window[0] < args.window[1]:
        raise UsageError(f"--window: T0 < T1 required, got {args.window[0]:g} {args.window[1]:g}")
    if args.chunk_paths is not None and args.scheduler is None:
        raise UsageError("--chunk-paths: needs --scheduler")
    dask_kw = {}
    if args.scheduler is not None:
        try:
            from ..sim.dask_backend import parse_scheduler  # Dask is optional: only with --scheduler
        except ImportError as exc:
            raise UsageError(f"--scheduler: {exc}") from None
        try:
            parse_scheduler(args.scheduler)
        except DesignError as exc:
            raise UsageError(f"--scheduler: {exc.problem}") from None
        dask_kw = {"scheduler": args.scheduler, "chunk_paths": args.chunk_paths}
    check_output(args.output, "-o")
    design = resolve_design(args.design)
    try:
        res = simulate(
            design,
            controller=args.controller,
            t_end=args.t_end,
            n_paths=args.paths,
            seed=args.seed,
            dt=args.dt,
            Ts=args.Ts,
            save_every=args.save_every,
            model=args.model,
            friction=args.friction,
            scheme=args.scheme,
            progress=not (args.no_progress or args.json),
            force=args.force,
            **dask_kw,
        )
    except DesignError as exc:
        if exc.key == "scheduler" and exc.file is None:
            raise UsageError(f"--scheduler: {exc.problem}") from None
        raise
    if args.output:
        try:
            res.to_netcdf(args.output)
        except OutputPathError as exc:  # a full disk, a lock: already one line naming the file
            raise UsageError(f"-o: {exc}") from None
        except OSError as exc:
            raise UsageError(f"-o: cannot write {args.output!r}: {exc.strerror or exc}") from None
    summary = res.summary(tuple(args.window) if args.window else None)
    if args.output:
        summary["output"] = args.output
    if args.json:
        print(json.dumps(summary))
    else:
        st = summary["stationary"]
        print(f"{summary['paths']} paths, {summary['t_end_s']:g} s, status {summary['status']}, "
              f"wall {summary['wall_time_s']:.2f} s")
        if summary["status"].get("unresolved"):
            print("unresolved: a path exhausted the step refinement (diverging, or dynamics faster than "
                  "--dt: a finer --dt raises the limit; docs/simulator.md, Limits)")
        if "error" not in st:
            print(f"stationary {st['window_s'][0]:g}-{st['window_s'][1]:g} s: mean error "
                  f"{st['mean_error_nm']:.4g} nm (se {st['mean_error_se_nm']:.2g} nm), "
                  f"sigma_x {st['sigma_x_nm']:.4g} nm")
        else:
            print(f"stationary statistics unavailable: {st['error']}")
        if args.output:
            print(f"wrote {args.output}")
    return 0
