"""The ``nanofb`` command line.

Each subcommand lives in its own module ``nanofb/cli/_<name>.py`` exposing
``register(subparsers) -> None``; the module adds an ``argparse`` parser whose
``func(args) -> int`` runs it. Command modules import the simulator (numba) and
matplotlib inside ``func`` so that ``nanofb --help`` stays fast.

Exit codes (:data:`EXIT_CODES`): 0 success, 1 the design failed what was asked
(check/validate/design), 2 unusable input (one line on stderr naming file, key or
option and the problem), 3 an internal error (a bug in nanofb: one line saying so;
``--debug`` or ``NANOFB_DEBUG=1`` shows the traceback), 130 interrupted (Ctrl-C).
Library errors name keyword arguments (:class:`~nanofb._inputs.InputError`);
:data:`FLAGS` maps them to this command line's options.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import signal
import sys
import traceback
import warnings
from collections.abc import Sequence
from pathlib import Path

from .._config import CostError, debug_enabled
from .._inputs import InputError
from .._io import (
    OutputPathError,
    atomic_write_text,
    loading_interrupted,
    output_dir,
    output_lock,
    output_path,
)
from .._params import DesignError
from .._version import __version__

__all__ = ["main", "COMMANDS", "FLAGS", "EXIT_CODES", "UsageError", "write_output", "check_output",
           "check_output_dir", "check_figure_output"]

#: Exit status of every command (also in ``nanofb --help`` and the README).
EXIT_CODES: dict[int, str] = {
    0: "success",
    1: "the design failed what was asked (check, validate, design)",
    2: "unusable input: one line naming the file, key or option and the problem",
    3: "internal error (a bug in nanofb): one line; --debug or NANOFB_DEBUG=1 prints the traceback",
    130: "interrupted (Ctrl-C)",
    141: "stdout closed by its reader (piped into head): the rest of the output is dropped, no message",
}

#: Subcommand modules, in help order. A missing module is skipped.
COMMANDS = ("check", "region", "design", "simulate", "sweep", "validate", "reproduce", "export", "example")

#: Keyword argument of the library -> the option that sets it on this command line.
FLAGS: dict[str, str] = {
    "margin": "--margin",
    "travel": "--travel",
    "n_paths": "--paths",
    "t_end": "--t-end",
    "seed": "--seed",
    "save_every": "--save-every",
    "controller": "--controller",
    "objective": "--objective",
    "variables": "--vary",
    "bounds": "--bounds",
    "rtol": "--rtol",
    "max_corners": "--max-corners",
    "scheduler": "--scheduler",
    "chunk_paths": "--chunk-paths",
    "force": "--force",
}


class UsageError(Exception):
    """Bad command-line input that is not a design-file problem (exit 2)."""


#: Output locks taken by :func:`check_output` inside :func:`main`, released when the command ends.
_OUTPUT_LOCKS: list[contextlib.ExitStack] = []


def build_parser() -> argparse.ArgumentParser:
    """Build the top-level parser with every available subcommand."""
    parser = argparse.ArgumentParser(
        prog="nanofb",
        description="Feedback design for suppressing nano-scale stick-slip of an AFM tip.",
        epilog="exit status: " + "; ".join(f"{k} {v}" for k, v in EXIT_CODES.items()),
    )
    parser.add_argument("--version", action="store_true", help="print the version and exit")
    parser.add_argument("--debug", action="store_true",
                        help="print the traceback of an internal error (also NANOFB_DEBUG=1)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        try:
            mod = importlib.import_module(f"._{name}", __name__)
        except ModuleNotFoundError as exc:
            if exc.name == f"{__name__}._{name}":
                continue
            raise
        mod.register(sub)
    for command in sub.choices.values():  # `nanofb check --debug ...` as well as `nanofb --debug check ...`
        command.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                             help="print the traceback of an internal error (also NANOFB_DEBUG=1)")
    return parser


def flag_of(option: str) -> str:
    """The command-line spelling of a library keyword (``n_paths`` -> ``--paths``); others unchanged."""
    return FLAGS.get(option, option)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.version:
        print(__version__)
        return 0
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    if signal.getsignal(signal.SIGINT) is loading_interrupted:  # loaded: Ctrl-C raises KeyboardInterrupt
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with warnings.catch_warnings(), contextlib.ExitStack() as locks:
            _one_line_warnings(args.command)
            _OUTPUT_LOCKS.append(locks)
            try:
                code = int(args.func(args))
                sys.stdout.flush()  # a closed pipe shows here, not at interpreter exit
                return code
            finally:
                _OUTPUT_LOCKS.remove(locks)
    except BrokenPipeError:
        _drop_stdout()
        return 141
    except InputError as exc:
        print(f"nanofb {args.command}: error: {flag_of(exc.option)}: {exc.problem}", file=sys.stderr)
        return 2
    except CostError as exc:
        print(f"nanofb {args.command}: error: {exc.text(flag_of('force'))}", file=sys.stderr)
        return 2
    except (DesignError, UsageError) as exc:
        print(f"nanofb {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OutputPathError as exc:  # a library writer refused a path the command did not check first
        print(f"nanofb {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"nanofb {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug, not bad input: one line, the traceback on request
        return _internal_error(args, exc)


def _drop_stdout() -> None:
    """After the reader of stdout went away: send what is left to ``/dev/null`` (no error at exit)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):  # stdout is not a file (captured): nothing to redirect
        pass


def _one_line_warnings(command: str) -> None:
    """Inside :func:`main`: nanofb's own warnings (a recomputed sweep cell, ...) as one stderr line each."""
    warnings.filterwarnings("default", category=UserWarning, module=r"nanofb\.")

    def show(message: Warning | str, category: type[Warning], filename: str, lineno: int,
             file: object = None, line: str | None = None) -> None:
        if issubclass(category, UserWarning) and Path(filename).parent.as_posix().find("/nanofb") >= 0:
            print(f"nanofb {command}: warning: {' '.join(str(message).split())}", file=sys.stderr)
        else:
            sys.stderr.write(warnings.formatwarning(message, category, filename, lineno, line))

    warnings.showwarning = show


def _internal_error(args: argparse.Namespace, exc: BaseException) -> int:
    if getattr(args, "debug", False) or debug_enabled():
        traceback.print_exc()
    text = " ".join(str(exc).split())
    text = text if len(text) <= 200 else text[:200] + "..."
    where = traceback.extract_tb(exc.__traceback__)[-1] if exc.__traceback__ else None
    place = f" at {Path(where.filename).name}:{where.lineno}" if where else ""
    print(f"nanofb {args.command}: internal error (a bug in nanofb, please report it): "
          f"{type(exc).__name__}{place}: {text} (run with --debug or NANOFB_DEBUG=1 for the traceback)",
          file=sys.stderr)
    return 3


def check_output(path: str | None, flag: str) -> None:
    """Before any work: refuse an output file the option ``flag`` names that cannot be written.

    Inside :func:`main` it also takes the file's write lock (:func:`nanofb._io.output_lock`) until
    the command ends: a second process writing the same file is refused here, and the temporary
    files of a killed earlier run on it are removed.
    """
    if path is None:
        return
    try:
        output_path(path)
        if _OUTPUT_LOCKS:
            _OUTPUT_LOCKS[-1].enter_context(output_lock(path))
    except OutputPathError as exc:
        raise UsageError(f"{flag}: {exc}") from None


def check_figure_output(path: str | None, flag: str) -> None:
    """Before any work: :func:`check_output`, and a suffix matplotlib can write (none means PNG)."""
    if path is None:
        return
    check_output(path, flag)
    suffix = Path(path).suffix[1:].lower()
    if suffix:
        from matplotlib.backend_bases import FigureCanvasBase  # matplotlib is slow to import: only for -o

        known = FigureCanvasBase.get_supported_filetypes()
        if suffix not in known:
            raise UsageError(f"{flag}: cannot write {path!r}: unknown figure format {suffix!r} "
                             f"(known: {', '.join(sorted(known))})")


def check_output_dir(path: str, flag: str) -> Path:
    """Before any work: the output folder named by option ``flag``, created if missing."""
    try:
        return output_dir(path)
    except OutputPathError as exc:
        raise UsageError(f"{flag}: {exc}") from None


def write_output(path: str, text: str, flag: str) -> None:
    """Write ``text`` atomically to the file named by option ``flag``; an OS error becomes a UsageError."""
    try:
        atomic_write_text(path, text)
    except OutputPathError as exc:
        raise UsageError(f"{flag}: {exc}") from None
    except OSError as exc:
        raise UsageError(f"{flag}: cannot write {path!r} ({exc.strerror or exc})") from None


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
