"""Design files that a fuzzer or a careless editor produces: one line and exit 2, never a hang or a traceback.

Each class of issue 14's "Reliability" item 1 and the load-time ranges of item 4 has a test here.
"""

import contextlib
import os
import signal
import threading
from dataclasses import fields, replace
from pathlib import Path

import pint
import pytest

from nanofb import PRESETS
from nanofb._design_file import MAX_FILE_BYTES, design_to_toml, dump_design, load_design, loads_design
from nanofb._params import DesignError, Spec
from nanofb._quantity import MAX_EXPONENT, parse_quantity
from nanofb._ranges import RANGES, check_ranges
from nanofb.cli import main

ROOT = Path(__file__).resolve().parents[1]
GOOD = (ROOT / "examples" / "paper-feedback.toml").read_text(encoding="utf-8")


@contextlib.contextmanager
def deadline(seconds: int):
    """Fail (instead of hanging the suite) when the block takes longer than ``seconds``."""
    def ring(signum, frame):
        raise TimeoutError(f"still running after {seconds} s")

    old = signal.signal(signal.SIGALRM, ring)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def _err(path_or_text, tmp_path=None) -> str:
    with pytest.raises(DesignError) as info:
        if isinstance(path_or_text, bytes):
            p = tmp_path / "d.toml"
            p.write_bytes(path_or_text)
            load_design(p)
        else:
            loads_design(path_or_text)
    text = str(info.value)
    assert "\n" not in text and "Traceback" not in text
    return text


def _with(key_line: str, new_line: str) -> str:
    assert key_line in GOOD
    return GOOD.replace(key_line, new_line)


# ------------------------------------------------------------------ encodings and odd files
def test_a_utf8_bom_is_accepted(tmp_path):
    p = tmp_path / "bom.toml"
    p.write_bytes(b"\xef\xbb\xbf" + GOOD.encode())
    assert load_design(p) == loads_design(GOOD)
    assert loads_design("\ufeff" + GOOD) == loads_design(GOOD)


@pytest.mark.parametrize(("data", "want"), [
    (GOOD.encode("utf-16"), "UTF-16"),
    (GOOD.encode("utf-16-le"), "UTF-16"),
    (("# 5 \xb5m\n" + GOOD).encode("latin-1"), "byte 0xb5 on line 1"),
    (b"\xff" + GOOD.encode(), "byte 0xff on line 1"),
    (bytes(range(256)) * 8, "not UTF-8"),
])
def test_other_encodings_are_named(tmp_path, data, want):
    assert want in _err(data, tmp_path)


def test_random_bytes_never_escape_as_another_error(tmp_path):
    import random

    rng = random.Random(0)
    for _ in range(50):
        _err(rng.randbytes(rng.randrange(1, 3000)), tmp_path)


def test_deep_nesting_is_malformed_not_a_recursion_error(tmp_path):
    for depth in (2000, 100000):
        text = f"x = {'[' * depth}{']' * depth}\n" + GOOD
        assert "nested too deeply" in _err(text) or "malformed TOML" in _err(text)
    assert "expected a string" in _err(_with('a = "0.25 nm"', "a = " + "[" * 50 + "]" * 50))


@pytest.mark.parametrize("special", ["fifo", "/dev/zero", "/dev/null", "folder"])
def test_non_regular_files_are_refused_without_blocking(tmp_path, special):
    if special == "fifo":
        path = tmp_path / "pipe.toml"
        os.mkfifo(path)  # nobody writes to it: opening it for reading would block forever
    elif special == "folder":
        path = tmp_path / "dir.toml"
        path.mkdir()
    else:
        path = Path(special)
    with deadline(20), pytest.raises(DesignError) as info:
        load_design(path)
    assert ("not a regular file" in str(info.value)) or ("is a folder" in str(info.value))


def test_a_huge_file_is_refused_by_size(tmp_path):
    p = tmp_path / "huge.toml"
    p.write_text(GOOD + "# " + "x" * MAX_FILE_BYTES + "\n")
    assert "too large" in _err(p.read_bytes(), tmp_path)


def test_a_file_that_grows_while_read_is_bounded(tmp_path):
    """/proc files report size 0 and may be long: the read stops at the limit."""
    p = Path("/proc/self/maps")
    if p.exists():  # a Linux-only source of a size-0 regular file
        with deadline(20), pytest.raises(DesignError):
            load_design(p)


# ------------------------------------------------------------------ numbers and units
@pytest.mark.parametrize(("value", "want"), [
    ('"10**10**10 N/m"', "no arithmetic on the number"),
    ('"(-1)**0.5 N/m"', "expected a number followed by units"),
    ('"1,5 N/m"', "',' is not a decimal separator"),
    ('"1,000 N/m"', "',' is not a decimal separator"),
    ("9" * 400, "a bare number needs units"),
    ("9" * 5000, "malformed TOML"),
    ('"' + "9" * 400 + ' N/m"', "longer than"),
    ('"1e400 N/m"', "must be finite"),
    ('"1e300 N/nm"', "outside the range of a double"),
    ('"1 N/m**100"', f"outside [-{MAX_EXPONENT}, {MAX_EXPONENT}]"),
    ('"1 N/m**2**2"', "an exponent of an exponent"),
    ('"1 ((((((N))))))/m"', "levels of parentheses"),
    ('"1 N/(m"', "not closed"),
    ('"1 furlong"', "wrong dimension"),
    ('"1 blargh"', "unknown unit"),
    ('"1 __import__"', "unknown unit"),
    ('"1 N/m; import os"', "unexpected character"),
    ('"1 2 N/m"', "a number (2) inside the units"),
    ('"1"', "a bare number needs units"),
    ("true", "expected a string with units"),
    ("[1, 2]", "an array"),
    ("{ a = 1 }", "a table"),
])
def test_quantities_are_parsed_not_evaluated(value, want):
    with deadline(20):
        assert want in _err(_with('k_c = "1 N/m"', f"k_c = {value}"))


@pytest.mark.parametrize(("text", "unit"), [
    ("0.1 nN*s**0.5", "nN*s**0.5"), ("1 N/(m*s)", "nN/(nm*s)"), ("1 1/s", "1/s"), ("0.01 nN**2*s", "nN**2*s"),
    ("5e-8 g", "kg"), ("1000 mN/m", "nN/nm"), ("100 us", "s"), ("5 µs", "s"), ("3 nm s^-1", "nm/s"),
    ("3 nm*s**(-1)", "nm/s"), ("2 deg", "rad"), ("5e-11*kg", "kg"), (".5 nm", "nm"), ("5. nm", "nm"),
    ("+1.5e+2 nN", "nN"), ("1 kg m/s**2", "nN"), ("7 nN/nm", "nN/nm"), ("4 nm**0.5*nm**0.5", "nm"),
    ("-3 nm", "nm"), ("0 nm", "nm"),
])
def test_accepted_syntax_agrees_with_pint(text, unit):
    """The grammar's value is pint's own reading of the same text (pint parses these safely)."""
    expected = pint.UnitRegistry().Quantity(text).to(unit).magnitude
    assert parse_quantity(text, unit, "k") == pytest.approx(expected, rel=1e-15, abs=0)


# ------------------------------------------------------------------ plausible ranges
CASES = [(name, lo, hi) for name, (lo, hi) in RANGES.items() if name not in ("Dphi",)]
_SECTION = {"k_c": "plant", "m": "plant", "F_f0": "plant", "F_f1": "plant", "F_f2": "plant", "v_1": "plant",
            "a": "plant", "D_xi": "plant", "D_eta": "plant", "v_star": "motion", "k_x": "controller",
            "k_I": "controller", "T": "controller", "Ts": "controller", "gamma_ft": "controller",
            "x0": "initial", "v0": "initial", "dxhat0": "initial", "lowpass_tau": "controller",
            "kalman_disturbance": "controller", "latency": "controller", "dac_bits": "controller",
            "dac_range": "controller"}
_SECTION.update({f.name: "spec" for f in fields(Spec)})


def _set(design, name, value):
    sec = _SECTION[name]
    extra = {"T": {"Ts": None}, "Ts": {"T": max(value, 0.1)},  # keep T a multiple of Ts
             "lowpass_tau": {"estimator": "direct"},
             "kalman_disturbance": {"estimator": "kalman"},
             # latency < Ts: a sample period past it, T a multiple of that (the latency's own range is Ts's)
             "latency": {"Ts": 2 * value if value > 0 else None,
                         "T": max(2 * value, 0.1) if value > 0 else 0.1},
             "dac_bits": {"dac_range": 1e3}, "dac_range": {"dac_bits": 16}}.get(name, {})
    if sec == "spec":
        return replace(design, spec=Spec(**{name: value}))
    return replace(design, **{sec: replace(getattr(design, sec), **{name: value, **extra})})


@pytest.mark.parametrize(("name", "lo", "hi"), CASES)
def test_each_range_bound_is_accepted_and_the_next_decade_refused(name, lo, hi):
    d = PRESETS["paper-feedback"]
    for inside in ([lo, hi] if lo > 0 else [hi]):
        check_ranges(_set(d, name, inside))
        assert loads_design(design_to_toml(_set(d, name, inside))) == _set(d, name, inside)
    # (past Ts's own upper bound the latency < Ts rule refuses first)
    outside = ([hi * 10] if name not in ("Ts", "latency") else []) + ([lo / 10] if lo > 0 else [])
    for value in outside:
        why = "outside the plausible range" + ("|must be an integer from 1 to 32" * (name == "dac_bits"))
        with pytest.raises(DesignError, match=rf"{_SECTION[name]}\.{name}: .*({why})"):
            check_ranges(_set(d, name, value))


@pytest.mark.parametrize(("line", "key"), [
    ('[uncertainty]\nDa = "-0.2499999999 nm"', "uncertainty.Da"),
    ('[uncertainty]\nDk_c = "1e7 N/m"', "uncertainty.Dk_c"),
    ('[uncertainty]\nDphi = "7 rad"', "uncertainty.Dphi"),
])
def test_the_true_plant_is_in_range_too(line, key):
    assert key in _err(GOOD.replace("[initial]", line + "\n\n[initial]"))


@pytest.mark.parametrize(("line", "new"), [
    ('a = "0.25 nm"', 'a = "1e-300 nm"'), ('k_c = "1 N/m"', 'k_c = "1e300 N/m"'),
    ('v_star = "3 nm/s"', 'v_star = "1e-300 nm/s"'), ('T = "0.1 s"', 'T = "1e-300 s"'),
    ('gamma_ft = "1 1/s"', 'gamma_ft = "1 1/s"\nTs = "1e-12 s"'),
])
def test_the_issues_extreme_designs_stop_at_load(line, new):
    assert "outside the plausible range" in _err(_with(line, new))


# ------------------------------------------------------------------ writing design files
NAMES = ['bad"name', "new\nline", "tab\there", "back\\slash", "quote'single", "\u2603 snow", "[section]",
         'x = "1"', "\x07bell", "# not a comment"]


@pytest.mark.parametrize("name", NAMES)
def test_any_name_round_trips_through_the_writer(tmp_path, name):
    d = replace(PRESETS["paper-uncertain"], name=name)
    path = dump_design(d, tmp_path / "d.toml", comment=f"from {name}\nsecond line \x00 with a NUL")
    assert load_design(path) == d


@pytest.mark.parametrize("preset", list(PRESETS))
def test_every_preset_round_trips(tmp_path, preset):
    assert load_design(dump_design(PRESETS[preset], tmp_path / f"{preset}.toml")) == PRESETS[preset]


def test_design_command_writes_a_file_its_check_reads(tmp_path, capsys):
    src = tmp_path / "src.toml"
    src.write_text(GOOD.replace('name = "paper-feedback"', 'name = "bad\\"name\\nwith a newline"'))
    out = tmp_path / "out.toml"
    rc = main(["design", str(src), "-o", str(out), "--no-progress"])
    assert rc in (0, 1)
    back = load_design(out)
    assert back.name.startswith('bad"name\nwith a newline')  # the command appends "-designed"
    assert main(["check", str(out), "--json"]) in (0, 1)
    capsys.readouterr()


def test_the_cli_prints_one_line_for_every_class(tmp_path, capsys):
    cases = [GOOD.encode("utf-16"), b"\xff", b"x = " + b"[" * 5000 + b"]" * 5000,
             _with('k_c = "1 N/m"', 'k_c = "10**10**10 N/m"').encode(),
             _with('k_c = "1 N/m"', 'k_c = "1,5 N/m"').encode()]
    for k, data in enumerate(cases):
        p = tmp_path / f"c{k}.toml"
        p.write_bytes(data)
        with deadline(60):
            assert main(["check", str(p)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("nanofb check: error: ")


def test_reading_a_fifo_in_a_thread_returns(tmp_path):
    """A second guard beside the alarm: the read returns while no writer ever opens the FIFO."""
    path = tmp_path / "pipe.toml"
    os.mkfifo(path)
    box = {}
    t = threading.Thread(target=lambda: box.setdefault("err", _capture(path)), daemon=True)
    t.start()
    t.join(30)
    assert not t.is_alive() and "not a regular file" in box["err"]


def _capture(path):
    try:
        load_design(path)
    except DesignError as exc:
        return str(exc)
    return ""
