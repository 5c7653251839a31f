"""``nanofb design DESIGN -o OUT.toml [--objective NAME] [--vary k_x,k_I] [--bounds NAME:MIN:MAX]``
and ``nanofb design DESIGN --validate [-o OUT] [--scheduler S] [--json] [--seed S] [--no-progress]``.

Without ``--validate``: chooses gains meeting every ``nanofb check`` condition the gains can change,
with the largest margin or the best value of an objective, and writes the design file; a gain on an
edge of its search box is reported with units, and ``Ts`` is written on a round value that ``T`` is a
whole multiple of. Exit status: 0 every adjustable condition passes, 1 some cannot be met
(conflicting or out of bounds), 2 unusable input.

With ``--validate``: :func:`nanofb.design.design_validate` (docs/design.md). Exit 0 validated, 1 not
(the best candidate is written marked NOT validated, with the limits), 2 unusable input.

``--tradeoff OUT.png [--tradeoff-quantity NAME]`` (with either, or alone without ``-o``: analysis
only): :func:`nanofb.design.tradeoff` of the input design, the simulated design marked; the plot and
its table beside it (``OUT.csv``, ``OUT.json``), written atomically; the exit status is the search's
(0 alone).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from .. import _schema
from .._design_file import dump_design
from .._inputs import GAIN_AXES, InputError, parse_bounds, parse_margin, parse_travel, resolve_design
from .._params import Design, DesignError
from .._quantity import parse_quantity
from ..analysis import OBJECTIVES, design_gains
from . import UsageError, check_figure_output, check_output, write_output
from ._validate import open_scheduler

__all__ = ["register", "run"]

#: Names of ``--tradeoff-quantity`` (``nanofb.design.QUANTITIES``, tested equal): the design layer
#: loads numba, which ``nanofb --help`` must not wait for.
TRADEOFF_QUANTITIES = ("D_eta", "force_noise_asd", "D_xi", "temperature", "Dk_c", "Ts")

_GAINS_TEXT = ", ".join(f"{'optionally ' if k == 'T' else ''}{k} [{_schema.FILE_UNITS[k]}]"
                        for k in _schema.REGION_AXES)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``design`` subcommand."""
    p = subparsers.add_parser(
        "design",
        help="choose gains that meet every condition of nanofb check",
        description=(
            f"Search the gains ({_GAINS_TEXT}) for the largest "
            "margin over every condition of 'nanofb check' they can change, or minimize an objective "
            "subject to them; write the resulting design file. Conditions fixed by the plant are reported "
            "with what they would need."
        ),
    )
    p.add_argument("design", help="design file (TOML) or preset:NAME")
    p.add_argument("-o", "--output", default=None, metavar="OUT.toml",
                   help="design file to write (required without --validate; with it default "
                   "NAME-design.toml)")
    p.add_argument("--validate", action="store_true",
                   help="search k_x, k_I, Ts (>= spec Ts_min), the estimator and the feed-forward by the "
                   "sampled analysis, then validate the best candidates in the nonlinear simulator against "
                   "the [spec]")
    p.add_argument("--scheduler", default=None, metavar="SPEC",
                   help="with --validate: Dask scheduler for the ensembles (local, local:N, "
                   "tcp://HOST:PORT)")
    p.add_argument("--seed", type=int, default=0,
                   help="with --validate: seed of the final validation (default 0)")
    p.add_argument("--objective", default="margin", choices=tuple(OBJECTIVES),
                   help="what to optimize (default margin)")
    p.add_argument("--vary", default="k_x,k_I", metavar="NAMES",
                   help="comma-separated gains to choose among k_x,k_I,T,gamma_ft (default k_x,k_I)")
    p.add_argument("--bounds", action="append", default=[], metavar="NAME:MIN:MAX",
                   help="search bounds of one gain (repeatable), with units like every other option, "
                   "e.g. 'k_x:10 N/m:3 kN/m' (a bare number is in N/m, N/(m*s), s or 1/s)")
    p.add_argument("--margin", type=float, default=10.0, metavar="R", help="'<<' factor (default 10)")
    p.add_argument("--travel", default=None, metavar="LENGTH", help="travel with units, e.g. '60 nm'")
    p.add_argument("--json", action="store_true", help="print exactly one JSON object on stdout")
    p.add_argument("--plot", default=None, metavar="FILE", help="also write a bar chart of the margins")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--tradeoff", default=None, metavar="OUT.png",
                   help="also write the trade-off plot (nanofb.design.tradeoff: best predicted sigma_x and "
                   "stick-slip index per estimator and feed-forward against --tradeoff-quantity, analysis "
                   "only) and its table beside it (OUT.csv, OUT.json); with --validate the simulated "
                   "design is marked; without --validate and -o only the trade-off is computed")
    p.add_argument("--tradeoff-quantity", default="D_eta", metavar="NAME",
                   help="the limiting quantity of --tradeoff: " + ", ".join(TRADEOFF_QUANTITIES)
                   + " (default D_eta; Dk_c is |Dk_c|/k_c; nanofb.design.QUANTITIES)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run ``nanofb design``; returns the exit status."""
    paths = _tradeoff_paths(args.tradeoff, args.tradeoff_quantity)
    if args.validate:
        return _run_validate(args, paths)
    if args.output is None and paths:
        return _run_tradeoff_only(args, paths)
    if args.output is None:
        raise UsageError("--output: required (or give --validate or --tradeoff)")
    check_output(args.output, "--output")
    check_figure_output(args.plot, "--plot")
    design = resolve_design(args.design)
    margin, travel = parse_margin(args.margin), parse_travel(args.travel)
    variables = tuple(v.strip() for v in args.vary.split(",") if v.strip())
    bounds = dict(_bounds(text) for text in args.bounds)
    result = design_gains(design, objective=args.objective, variables=variables, bounds=bounds,
                          margin=margin, travel=travel, progress=False if args.no_progress else None)
    result = replace(result, design=consistent_Ts(result.design))
    gains = ", ".join(f"{k} = {v:.6g} {_GAIN_UNITS.get(k, '')}".rstrip() for k, v in result.gains.items())
    edges = _edges(result)
    what = OBJECTIVES[args.objective].description
    comment = (f"written by 'nanofb design' from {design.name!r}: objective {args.objective} "
               f"({what}) = {result.objective_value:.6g}\n{gains}\n{result.message}"
               + "".join(f"\nedge of the search box: {e}" for e in edges))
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
    info = _write_tradeoff(args, design, paths, None) if paths else None
    if args.json:
        out = result.to_dict()
        out["output"] = args.output
        out["edges"] = edges
        if info is not None:
            out["tradeoff"] = info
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
        for e in edges:
            print(f"edge of the search box: {e}")
        print(f"design written to {args.output}")
    return 0 if result.success else 1


_GAIN_UNITS = {k: _schema.FILE_UNITS[k] for k in _schema.GAIN_NAMES}


def _bounds(text: str) -> tuple[str, tuple[float, float]]:
    """``NAME:MIN:MAX``, each limit a number (the gain's unit) or a quantity with units (``3 kN/m``)."""
    name, (lo, hi) = _split_bounds(text)
    axis = GAIN_AXES.get(name)
    if axis is None:  # an unknown name: design_gains names it with the known ones
        return parse_bounds(text, "bounds")

    def limit(part: str) -> float:
        try:
            return float(part)  # a bare number: already in the gain's unit (SI)
        except ValueError:
            pass
        try:
            return parse_quantity(part, axis.unit, "bounds")
        except DesignError as exc:
            raise InputError("bounds", f"{text!r}: {exc.problem}") from None

    return name, (limit(lo), limit(hi))


def _split_bounds(text: str) -> tuple[str, tuple[str, str]]:
    parts = text.split(":")
    if len(parts) != 3:
        raise InputError("bounds", f"expected NAME:MIN:MAX, got {text!r}")
    return parts[0].strip(), (parts[1].strip(), parts[2].strip())


def _edges(result: Any) -> list[str]:
    """Gains that lie on an edge of their search box, with units."""
    out = []
    for k, v in result.gains.items():
        lo, hi = result.bounds.get(k, (None, None))
        unit = _GAIN_UNITS.get(k, "")
        for edge, what in ((lo, "lower"), (hi, "upper")):
            if edge is not None and math.isclose(v, edge, rel_tol=1e-6, abs_tol=1e-300):
                out.append(f"{k} = {v:.6g} {unit} is the {what} bound of the search box "
                           f"[{lo:.6g}, {hi:.6g}] {unit}: widen it with --bounds {k}:MIN:MAX")
    return out


def consistent_Ts(design: Design) -> Design:
    """``Ts`` on a 1-2-5 decimal value at most the current one, ``T`` the nearest whole multiple of it.

    Durations of whole milliseconds (or whatever decade ``Ts`` is in) are then multiples of ``Ts``
    (no integer-multiple trap for ``nanofb validate --t-end``).
    """
    c = design.controller
    Ts = c.sample_period
    dec = 10.0 ** math.floor(math.log10(Ts))
    step = max(m for m in (1.0, 2.0, 5.0) if m * dec <= Ts * (1 + 1e-12)) * dec
    step = float(f"{step:.12g}")
    n = max(1, round(c.T / step))
    return replace(design, controller=replace(c, Ts=step, T=float(f"{n * step:.12g}")))


def _tradeoff_paths(path: str | None, quantity: str) -> tuple[str, ...]:
    """Before any work: ``(OUT.png, OUT.csv, OUT.json)`` of ``--tradeoff`` checked, or ``()``."""
    if path is None:
        return ()
    if quantity not in TRADEOFF_QUANTITIES:
        raise UsageError(f"--tradeoff-quantity: unknown {quantity!r}; "
                         f"known: {', '.join(TRADEOFF_QUANTITIES)}")
    check_figure_output(path, "--tradeoff")
    stem = str(Path(path).with_suffix("")) if Path(path).suffix else path
    out = (path, stem + ".csv", stem + ".json")
    for p in out[1:]:
        check_output(p, "--tradeoff")
    return out


def _write_tradeoff(args: argparse.Namespace, design: Design, paths: tuple[str, ...],
                    search: Any) -> dict[str, Any]:
    """Compute the trade-off (reusing the search's screen), write plot, CSV and JSON; say where."""
    from ..design import tradeoff  # the design layer imports the simulator (numba): only when asked for

    quiet = args.json or args.no_progress
    if not quiet:
        print(f"design: trade-off against {args.tradeoff_quantity} ...", file=sys.stderr, flush=True)
    preds = search.limits.predictions if search is not None else None
    try:
        res = tradeoff(design, args.tradeoff_quantity, validated=search, predictions=preds or None)
    except InputError as exc:
        raise UsageError(f"--tradeoff: {exc}") from None
    import matplotlib  # only when a plot is asked for: matplotlib is slow to import

    matplotlib.use("Agg")
    png, csv, js = paths
    try:
        res.plot().savefig(png)
    except (OSError, ValueError) as exc:
        raise UsageError(f"--tradeoff: cannot write {png!r} ({exc})") from None
    write_output(csv, res.to_csv(), "--tradeoff")
    write_output(js, json.dumps(res.to_dict(), allow_nan=False, default=_json_default) + "\n", "--tradeoff")
    if not args.json:
        print(res.table())
        print(f"trade-off written to {png}, {csv}, {js} ({res.seconds:.1f} s)")
    return {"plot": png, "csv": csv, "json": js, "quantity": res.quantity, "seconds": res.seconds}


def _json_default(value: Any) -> Any:
    return None if isinstance(value, float) else str(value)


def _run_tradeoff_only(args: argparse.Namespace, paths: tuple[str, ...]) -> int:
    """``nanofb design DESIGN --tradeoff OUT.png`` without ``--validate`` or ``-o``: analysis only."""
    info = _write_tradeoff(args, resolve_design(args.design), paths, None)
    if args.json:
        sys.stdout.write(json.dumps({"tradeoff": info}, allow_nan=False) + "\n")
    return 0


def _run_validate(args: argparse.Namespace, paths: tuple[str, ...] = ()) -> int:
    """``nanofb design --validate``."""
    from ..design import design_validate  # the simulator (numba): kept out of `nanofb --help`

    design = resolve_design(args.design)
    out = args.output or f"{design.name}-design.toml"
    check_output(out, "--output")
    if args.seed < 0:
        raise UsageError(f"--seed: must be >= 0, got {args.seed}")
    t0 = time.perf_counter()
    with open_scheduler(args.scheduler) as scheduler:
        res = design_validate(design, seed=args.seed, scheduler=scheduler,
                              progress=not (args.no_progress or args.json))
    wall = time.perf_counter() - t0
    comment = res.header() + f"\n(design run: {wall:.0f} s wall time)"
    try:
        dump_design(res.design, out, comment=comment)
    except OSError as exc:
        raise UsageError(f"--output: cannot write {out!r} ({exc.strerror or exc})") from None
    if not args.json:
        print(res.header())
        print(f"design written to {out} ({wall:.0f} s)")
    info = _write_tradeoff(args, design, paths, res) if paths else None
    if args.json:
        doc = json.loads(res.to_json())
        doc.update(output=out, wall_s=wall)
        if info is not None:
            doc["tradeoff"] = info
        sys.stdout.write(json.dumps(doc, allow_nan=False) + "\n")
    return 0 if res.validated else 1
