"""A seeded corpus of mutated design files and the commands that must survive them.

``make_corpus(folder, n, seed)`` writes ``n`` files mutated from ``examples/*.toml``
(deleted, duplicated and unknown keys and sections, swapped units, extreme
numbers, bad strings, wrong TOML types, other encodings, truncation, deep
nesting) plus the special paths of :data:`SPECIAL` (a FIFO, a folder, a missing
file, ``/dev/zero``). ``run_one(argv)`` runs ``nanofb.cli.main`` in-process and
returns its exit code, stdout and stderr. ``problems(...)`` names what is wrong
with an outcome: an exit status other than 0/1/2 (3 is an internal error), a
traceback, an error that is not one line, a JSON output that does not parse.

``tests/test_fuzz_corpus.py`` runs a small corpus; by hand, a bigger one::

    python tests/fuzz_corpus.py --files 300 --seed 1
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import random
import signal
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.toml"))

UNITS = ["nm", "nN", "s", "kg", "N/m", "1/s", "rad", "m/s", "nN**2*s", "nN*s**0.5", "", "furlong", "degC",
         "nm**100", "nm/(s", "g", "ms", "µs", "mN/m", "N/(m*s)"]
NUMBERS = ["1e300", "1e-300", "-1", "0", "-0.2499999999", "9" * 400, "10**10**10", "1,5", "(-1)**0.5", "inf",
           "nan", "1e308", "-1e-12", "1e-12", "5e-11", "3", "0.25", "1e6", "1e-6", "1e20", "-0"]
STRINGS = ["", "abc", "1 nm nm)", "\x01", "\u2603 nm", "1" * 200 + " nm", "1 nm # x", "1\nnm", "'1 nm'",
           "1 nm; import os", "__import__('os') nm", "1e3.5 nm", ".5 nm", "5. nm", "+1 nm", "1 (nm)",
           "1 nm^2"]
VALUES = ["1", "1.5", "true", "[1, 2]", "{ a = 1 }", "1979-05-27", '"""multi\nline"""', "0x10", "-inf",
          "9" * 400, "[[[[[[[[]]]]]]]]", '"1 nm"', "'1 nN'"]
SECTIONS = ["plant", "motion", "controller", "uncertainty", "initial", "design"]
KEYS = ["k_c", "m", "F_f0", "F_f1", "F_f2", "v_1", "a", "D_xi", "sqrt_D_xi", "D_eta", "v_star", "k_x", "k_I",
        "T", "Ts", "gamma_ft", "Dk_c", "Da", "DF_f2", "Dphi", "x0", "v0", "dxhat0", "name", "bogus"]
#: Special paths: (name, how to make it in a folder or None for a fixed path).
SPECIAL = ["fifo", "folder", "missing", "/dev/zero", "/dev/null", "/proc/self/environ"]


def _mutate_text(text: str, rng: random.Random) -> str:
    lines = text.splitlines()
    kinds = {"scale": 30, "sign": 4, "unit": 8, "number": 8, "delete": 6, "duplicate": 3, "string": 5,
             "value": 5, "section": 3, "unknown": 3, "swap": 3, "name": 3}
    kind = rng.choices(list(kinds), weights=list(kinds.values()))[0]
    assign = [i for i, line in enumerate(lines) if "=" in line and not line.lstrip().startswith("#")]
    heads = [i for i, line in enumerate(lines) if line.startswith("[")]
    i = rng.choice(assign) if assign else 0
    key = lines[i].split("=", 1)[0].strip() if assign else "k_c"
    quoted = lines[i].count('"') >= 2 if assign else False
    if kind in ("scale", "sign") and quoted:
        number, _, unit = lines[i].split('"')[1].partition(" ")
        try:
            value = float(number)
        except ValueError:
            value = 1.0
        value = -value if kind == "sign" else value * 10.0 ** rng.randint(-9, 9)
        lines[i] = f'{key} = "{value!r} {unit}"'
    elif kind == "delete":
        del lines[i]
    elif kind == "duplicate":
        lines.insert(i, lines[i])
    elif kind == "unit":
        number = lines[i].split('"')[1].split(" ")[0] if lines[i].count('"') >= 2 else "1"
        lines[i] = f'{key} = "{number} {rng.choice(UNITS)}"'
    elif kind == "number":
        unit = lines[i].split('"')[1].partition(" ")[2] if lines[i].count('"') >= 2 else "nm"
        lines[i] = f'{key} = "{rng.choice(NUMBERS)} {unit}"'
    elif kind == "string":
        lines[i] = f"{key} = {json.dumps(rng.choice(STRINGS))}"
    elif kind == "value":
        lines[i] = f"{key} = {rng.choice(VALUES)}"
    elif kind == "section" and heads:
        j = rng.choice(heads)
        lines[j] = rng.choice(["", f"[{rng.choice(SECTIONS)}]", "[bogus]", "[[plant]]", "[plant.k_c]"])
    elif kind == "unknown":
        lines.insert(i + 1, f'{rng.choice(KEYS)} = "1 nm"')
    elif kind == "swap":
        j = rng.choice(assign) if assign else 0
        lines[i], lines[j] = lines[j], lines[i]
    else:
        name = rng.choice([*STRINGS, "ok", 'a"b', "x" * 300])
        lines.insert(1, f"name = {json.dumps(name)}")
    return "\n".join(lines) + "\n"


def _encode(text: str, rng: random.Random) -> bytes:
    kind = rng.choices(["utf8", "bom", "utf16", "latin1", "random", "truncate", "deep", "nul"],
                       weights=[40, 2, 1, 1, 1, 1, 1, 1])[0]
    if kind == "bom":
        return b"\xef\xbb\xbf" + text.encode()
    if kind == "utf16":
        return text.encode("utf-16")
    if kind == "latin1":
        return ("# \xb5m\n" + text).encode("latin-1", "replace")
    if kind == "random":
        return rng.randbytes(rng.randrange(1, 4000))
    if kind == "truncate":
        data = text.encode()
        return data[: rng.randrange(len(data))]
    if kind == "deep":
        depth = rng.choice([50, 2000, 100000])
        return (f"x = {'[' * depth}{']' * depth}\n" + text).encode()
    if kind == "nul":
        return text.replace("=", "=\x00", 1).encode()
    return text.encode()


def make_corpus(folder: Path, n: int, seed: int) -> list[Path]:
    """Write ``n`` mutated design files (1 to 3 mutations each) and return their paths."""
    rng = random.Random(seed)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for k in range(n):
        text = rng.choice(EXAMPLES).read_text(encoding="utf-8")
        for _ in range(rng.choice([1, 1, 2, 3])):
            text = _mutate_text(text, rng)
        path = folder / f"mut{k:04d}.toml"
        path.write_bytes(_encode(text, rng))
        paths.append(path)
    return paths


def special_paths(folder: Path) -> list[str]:
    """The paths of :data:`SPECIAL`, made in ``folder`` where needed."""
    out = []
    for name in SPECIAL:
        if name == "fifo":
            p = folder / "fifo.toml"
            if not p.exists():
                os.mkfifo(p)
            out.append(str(p))
        elif name == "folder":
            (folder / "dir.toml").mkdir(exist_ok=True)
            out.append(str(folder / "dir.toml"))
        elif name == "missing":
            out.append(str(folder / "missing.toml"))
        else:
            out.append(name)
    return out


def commands(path: str) -> list[list[str]]:
    """The tiny runs of every command on one design file."""
    return [
        ["check", path, "--json"],
        ["simulate", path, "--paths", "2", "--t-end", "0.02", "--json", "--no-progress"],
        ["region", path, "--x", "k_x:1:100:3", "--y", "k_I:0.1:10:3", "--json", "--mc-samples", "0",
         "--no-progress"],
        ["validate", path, "--paths", "3", "--t-end", "0.1", "--no-corners", "--json", "--no-progress"],
    ]


class Hang(Exception):
    """A run that outlived its guard."""


@contextlib.contextmanager
def guard(seconds: int) -> Iterator[None]:
    """Raise :class:`Hang` in the main thread after ``seconds`` (SIGALRM)."""
    def ring(signum, frame):
        raise Hang(f"no result after {seconds} s")

    old = signal.signal(signal.SIGALRM, ring)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def run_one(argv: list[str], *, timeout: int = 60) -> tuple[int, str, str]:
    """``nanofb.cli.main(argv)`` in this process: exit code, stdout, stderr (``Hang`` after ``timeout``)."""
    from nanofb.cli import main

    out, err = io.StringIO(), io.StringIO()
    with guard(timeout), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(argv)
        except SystemExit as exc:  # argparse usage errors
            rc = exc.code if isinstance(exc.code, int) else 2
    return rc, out.getvalue(), err.getvalue()


def run_subprocess(argv: list[str], *, timeout: int = 60) -> tuple[int, str, str]:
    """``python -m nanofb argv`` in a fresh process limited to 4 GiB (for code whose hangs are in C).

    It runs in the temporary folder, so that ``PYTHONPATH`` (not the current folder) picks nanofb.
    """
    import resource
    import subprocess

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))

    try:
        run = subprocess.run([sys.executable, "-m", "nanofb", *argv], capture_output=True, text=True,
                             timeout=timeout, preexec_fn=limit, check=False, cwd=tempfile.gettempdir())
    except subprocess.TimeoutExpired:
        raise Hang(f"no result after {timeout} s") from None
    return run.returncode, run.stdout, run.stderr


def problems(argv: list[str], rc: int, out: str, err: str) -> list[str]:
    """What is wrong with one outcome (empty when it is fine)."""
    bad = []
    if rc not in (0, 1, 2):
        bad.append(f"exit {rc}")
    if "Traceback" in err or "Traceback" in out:
        bad.append("traceback")
    if rc == 2:
        lines = [line for line in err.splitlines() if line.strip()]
        if len(lines) != 1:
            bad.append(f"{len(lines)} error lines")
        elif not lines[0].startswith(("nanofb ", "usage:")) and "error" not in lines[0]:
            bad.append("error line does not name the command")
    if rc in (0, 1) and "--json" in argv:
        try:
            json.loads(out)
        except ValueError:
            bad.append("--json output does not parse")
    return bad


def main() -> int:  # pragma: no cover - the by-hand corpus
    """Run a corpus by hand and print the counts of each outcome."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--files", type=int, default=300)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--timeout", type=int, default=120)
    parser.add_argument("--subprocess", action="store_true",
                        help="one process per run (the cost limit is then the code's own default)")
    args = parser.parse_args()
    os.environ["NANOFB_NO_PROGRESS"] = "1"
    import nanofb._config as config

    config.defaults["max_run_seconds"] = 30.0
    counts: dict[str, int] = {}
    failures = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        paths = [str(p) for p in make_corpus(folder, args.files, args.seed)] + special_paths(folder)
        if args.subprocess:
            import subprocess

            where = subprocess.run([sys.executable, "-c", "import nanofb; print(nanofb.__file__)"],
                                   capture_output=True, text=True, cwd=tempfile.gettempdir(), check=True)
            print(f"nanofb from {where.stdout.strip()}")
        t0 = time.perf_counter()
        for path in paths:
            for argv in commands(path):
                try:
                    runner = run_subprocess if args.subprocess else run_one
                    rc, out, err = runner(argv, timeout=args.timeout)
                    bad = problems(argv, rc, out, err)
                except Hang:
                    rc, err, bad = -1, "", ["hang"]
                key = f"{argv[0]} exit {rc}" if not bad else f"{argv[0]} {'/'.join(bad)}"
                counts[key] = counts.get(key, 0) + 1
                if bad:
                    failures.append((argv, bad, err.strip().splitlines()[-1:] if err else ""))
        wall = time.perf_counter() - t0
    for key in sorted(counts):
        print(f"{counts[key]:5d}  {key}")
    print(f"{sum(counts.values())} runs over {len(paths)} files in {wall:.0f} s; {len(failures)} problems")
    for argv, bad, tail in failures[:40]:
        print("  ", bad, " ".join(a if len(a) < 60 else a[:60] for a in argv), tail)
    return 1 if failures else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
