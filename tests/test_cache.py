"""On-disk cache of the derived expressions: identity, corruption, planted entries, staleness, switches."""

import hashlib
import json
import os
import pickle
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import sympy as sp

from nanofb.symbolic import (
    SYMBOLS,
    _cache,
    condition_sides,
    error_system,
    estimator_lattice_error,
    estimator_loop_slope,
    estimator_noise,
    estimator_static_bias,
    filter_dc_gain,
    first_order_delta_x,
    first_order_stiffness,
    lyapunov_covariance,
    paper_bounds,
    robust_condition_exprs,
    window_filter_response,
)
from nanofb.symbolic._cache import canonical_form, disk_cached

ROOT = Path(__file__).resolve().parents[1]
D_xi, v_star, F_f1, k_c, k_x = (SYMBOLS[n] for n in ("D_xi", "v_star", "F_f1", "k_c", "k_x"))
x, y = sp.symbols("x y", positive=True)
CALLS = {"n": 0}


@disk_cached
def _toy(n: int = 2, *, scale: int = 1) -> sp.Expr:
    """A cheap derivation that counts its runs; keeps an unevaluated ``2*(x + y)``."""
    CALLS["n"] += 1
    return sp.Mul(2 * scale, x + y, evaluate=False) + sp.Integer(n) * y


@disk_cached
def _not_cacheable() -> set:
    CALLS["n"] += 1
    return {1, 2}


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """An empty cache folder, the cache on, every in-process memo empty (before and after)."""
    monkeypatch.setenv("NANOFB_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("NANOFB_NO_CACHE", raising=False)
    _cache.clear_cache()
    CALLS["n"] = 0
    yield tmp_path / "cache" / "symbolic"
    _cache.clear_cache()


def _forget():
    """Empty the in-process memos, keep the disk: the next call must read (or derive)."""
    _cache.clear_cache(disk=False)


def _delta(before, key):
    return _cache.cache_stats()[key] - before[key]


def _split(path: Path) -> tuple[dict, bytes]:
    raw = path.read_bytes()
    assert raw.startswith(_cache._MAGIC)
    head, payload = raw[len(_cache._MAGIC):].split(b"\n", 1)
    return json.loads(head), payload


def _join(path: Path, header: dict, payload: bytes, *, fix_mac: bool = True) -> None:
    """Write an entry; ``fix_mac``: with a valid MAC (as if the secret had leaked: tests the decoder)."""
    if fix_mac:
        fields = header["entry"], header["key"], header["fingerprint"]
        mac = _cache.entry_mac(_cache._secret(), *fields, payload)
        header = {**header, "hmac": mac}
    path.write_bytes(_cache._MAGIC + json.dumps(header).encode() + b"\n" + payload)


# every derivation the cache holds, with the arguments nanofb uses
DERIVATIONS = {
    "error_system(False)": lambda: error_system(False),
    "error_system(True)": lambda: error_system(True),
    "hurwitz(False)": lambda: error_system(False).hurwitz,
    "hurwitz(True)": lambda: error_system(True).hurwitz,
    "routh(False)": lambda: error_system(False).routh,
    "cov paper": lambda: lyapunov_covariance("paper"),
    "cov full": lambda: lyapunov_covariance("full"),
    "window_filter_response": window_filter_response,
    "filter_dc_gain": filter_dc_gain,
    "estimator_noise": estimator_noise,
    "estimator_static_bias": estimator_static_bias,
    "estimator_lattice_error": estimator_lattice_error,
    "estimator_loop_slope": estimator_loop_slope,
    "first_order_stiffness()": lambda: first_order_stiffness(),
    "first_order_stiffness(paper)": lambda: first_order_stiffness(keep_kappa=False, keep_phase=False),
    "first_order_delta_x()": lambda: first_order_delta_x(),
    "paper_bounds": paper_bounds,
    "robust condition exprs": robust_condition_exprs,
    "condition sides": condition_sides,
}


def test_cached_and_uncached_derivations_give_identical_expressions(cache):
    before = _cache.cache_stats()
    derived = {k: f() for k, f in DERIVATIONS.items()}  # empty cache: every entry derived, then written
    assert _delta(before, "hits") == 0 and _delta(before, "not_exact") == 0
    n_files = len(list(cache.glob("*.json")))
    assert _delta(before, "writes") == n_files >= len(DERIVATIONS)
    _forget()
    mid = _cache.cache_stats()
    loaded = {k: f() for k, f in DERIVATIONS.items()}  # now every one comes from disk
    assert _delta(mid, "misses") == 0 and _delta(mid, "writes") == 0 and _delta(mid, "hits") > 0
    for k in DERIVATIONS:
        assert loaded[k] is not derived[k]
        assert canonical_form(loaded[k]) == canonical_form(derived[k]), k
        assert loaded[k] == derived[k], k


def test_unevaluated_forms_survive_exactly(cache):
    first = _toy()
    _forget()
    again = _toy()
    assert CALLS["n"] == 1
    assert sp.srepr(again) == sp.srepr(first)
    # the stored tree keeps the unevaluated product; re-evaluating would distribute the 2
    assert any(isinstance(a, sp.Mul) and (x + y) in a.args for a in again.args)


def test_arguments_are_normalized_and_distinguished(cache):
    assert _toy.cache_path() == _toy.cache_path(2) == _toy.cache_path(n=2, scale=1)
    assert _toy.cache_path(3) != _toy.cache_path(2) != _toy.cache_path(scale=2)
    assert lyapunov_covariance.cache_path("paper") == lyapunov_covariance.cache_path(model="paper",
                                                                                         uncertain=False)
    assert error_system.cache_path(True) != error_system.cache_path(False)
    assert _toy(3) != _toy(2)
    assert CALLS["n"] == 2


CORRUPTIONS = {
    "garbage": lambda p: p.write_bytes(b"\x00\x01 not a cache file"),
    "empty": lambda p: p.write_bytes(b""),
    "truncated": lambda p: p.write_bytes(p.read_bytes()[:-7]),
    "flipped payload byte": lambda p: p.write_bytes(p.read_bytes()[:-3] + b"\xff" + p.read_bytes()[-2:]),
    "bad header": lambda p: p.write_bytes(_cache._MAGIC + b"{not json\n" + _split(p)[1]),
    "other entry": lambda p: _join(p, {**_split(p)[0], "entry": "someone.else"}, _split(p)[1]),
    "checksummed garbage": lambda p: _join(p, _split(p)[0], b"\x80\x05garbage"),
}


@pytest.mark.parametrize("kind", list(CORRUPTIONS))
def test_corrupt_entry_is_ignored_and_rebuilt(cache, kind):
    good = _toy()
    path = _toy.cache_path()
    intact = path.read_bytes()
    CORRUPTIONS[kind](path)
    assert path.read_bytes() != intact
    _forget()
    before = _cache.cache_stats()
    rebuilt = _toy()
    assert CALLS["n"] == 2 and _delta(before, "corrupt") == 1 and _delta(before, "writes") == 1
    assert sp.srepr(rebuilt) == sp.srepr(good)
    # the rewritten entry loads again
    _forget()
    assert sp.srepr(_toy()) == sp.srepr(good) and CALLS["n"] == 2
    assert not list(cache.glob(".*part*"))


def test_corrupt_real_entry_rebuilds_the_same_expressions(cache):
    derived = lyapunov_covariance("paper")
    path = lyapunov_covariance.cache_path("paper")
    CORRUPTIONS["flipped payload byte"](path)
    _forget()
    before = _cache.cache_stats()
    rebuilt = lyapunov_covariance("paper")
    assert _delta(before, "corrupt") == 1
    assert canonical_form(rebuilt) == canonical_form(derived)
    # and it is still the paper's V_x, typed in independently
    assert sp.simplify(rebuilt.variance("dx") - D_xi * v_star / (2 * F_f1 * (k_c + k_x))) == 0


def test_foreign_classes_are_never_loaded(cache, tmp_path):
    _toy()
    path = _toy.cache_path()
    marker = tmp_path / "marker"
    marker.write_text("still here")

    class Evil:
        def __reduce__(self):
            return os.remove, (str(marker),)

    _join(path, _split(path)[0], pickle.dumps(Evil()))  # valid checksum, hostile payload
    _forget()
    before = _cache.cache_stats()
    _toy()
    assert marker.exists() and _delta(before, "corrupt") == 1 and CALLS["n"] == 2


class _Sympify:
    """Pickles to ``sympy.sympify(code)``: the issue's entry, which the pickle cache used to run."""

    def __init__(self, code: str):
        self.code = code

    def __reduce__(self):
        return sp.sympify, (self.code,)


def _planted(path: Path, payload: bytes) -> None:
    """Replace an entry's payload, keeping its valid header and fixing the SHA-256."""
    _join(path, _split(path)[0], payload)


def test_planted_code_execution_entry_does_not_run(cache, tmp_path):
    good = _toy()
    path = _toy.cache_path()
    sentinel = tmp_path / "sentinel"
    _planted(path, pickle.dumps(_Sympify(f"__import__('pathlib').Path({str(sentinel)!r}).touch() or 1")))
    _forget()
    before = _cache.cache_stats()
    again = _toy()
    assert not sentinel.exists()
    assert _delta(before, "corrupt") == 1 and CALLS["n"] == 2 and sp.srepr(again) == sp.srepr(good)
    assert b"__import__" not in path.read_bytes()  # the entry was derived again and overwritten


def test_planted_correct_hash_pickle_of_42_is_rederived_once(cache):
    good = _toy()
    path = _toy.cache_path()
    _planted(path, pickle.dumps(42))
    _forget()
    before = _cache.cache_stats()
    assert sp.srepr(_toy()) == sp.srepr(good) and _delta(before, "corrupt") == 1 and CALLS["n"] == 2
    _forget()
    mid = _cache.cache_stats()
    assert sp.srepr(_toy()) == sp.srepr(good) and _delta(mid, "hits") == 1 and CALLS["n"] == 2


PLANTED_TABLES = {
    "os.system as an operation": {"nodes": [["str", "echo hi"], ["op", "os.system", [0]]], "root": 1},
    "a module function as a sympy function": {
        "nodes": [["int", "1"], ["op", "nanofb.symbolic._cache.clear_cache", [0]]], "root": 1},
    "a class outside nanofb.symbolic": {"nodes": [["dc", "subprocess.Popen", {}]], "root": 0},
    "an unknown node kind": {"nodes": [["eval", "1+1"]], "root": 0},
    "a forward reference": {"nodes": [["tuple", [1]], ["int", "1"]], "root": 0},
    "a self reference": {"nodes": [["list", [0]]], "root": 0},
    "a bad assumption": {"nodes": [["sym", "x", {"__class__": True}]], "root": 0},
    "a huge integer": {"nodes": [["int", "9" * 5000]], "root": 0},
    "a string for sympify": {"nodes": [["str", "__import__('os')"], ["op", "Add", [0, 0]]], "root": 1},
}


@pytest.mark.parametrize("kind", list(PLANTED_TABLES))
def test_planted_tables_outside_the_allow_list_are_rederived(cache, kind):
    good = _toy()
    path = _toy.cache_path()
    _planted(path, json.dumps(PLANTED_TABLES[kind]).encode())
    _forget()
    before = _cache.cache_stats()
    assert sp.srepr(_toy()) == sp.srepr(good)
    assert _delta(before, "corrupt") == 1 and CALLS["n"] == 2


def test_deeply_nested_json_is_rederived(cache):
    good = _toy()
    _planted(_toy.cache_path(), b"[" * 100000 + b"]" * 100000)
    _forget()
    before = _cache.cache_stats()
    assert sp.srepr(_toy()) == sp.srepr(good) and _delta(before, "corrupt") == 1


def test_stale_key_triggers_rebuild(cache, monkeypatch):
    _toy()
    path = _toy.cache_path()
    assert _split(path)[0]["fingerprint"] == _cache.source_fingerprint()
    monkeypatch.setattr(_cache, "source_fingerprint", lambda: "0" * 64)  # sources or sympy changed
    _forget()
    before = _cache.cache_stats()
    _toy()
    assert CALLS["n"] == 2 and _delta(before, "stale") == 1 and _delta(before, "writes") == 1
    assert _split(path)[0]["fingerprint"] == "0" * 64
    _forget()
    _toy()
    assert CALLS["n"] == 2  # the rebuilt entry is current for the new key


def test_fingerprint_follows_sources_and_versions(tmp_path):
    roots = _cache._source_roots()
    assert [r.name for r in roots] == ["symbolic"]  # every derivation lives there; check only reads them
    versions = _cache._versions()
    assert f"sympy={sp.__version__}" in versions
    assert _cache.source_fingerprint() == _cache.fingerprint_of(roots, versions=versions)
    copies = tuple(Path(shutil.copytree(r, tmp_path / r.name)) for r in roots)
    base = _cache.fingerprint_of(copies, versions=versions)
    assert base == _cache.source_fingerprint()
    assert _cache.fingerprint_of(copies, versions=versions.replace("sympy=", "sympy=0")) != base
    target = copies[0] / "_conditions.py"
    target.write_text(target.read_text() + "\n# edited\n")
    edited = _cache.fingerprint_of(copies, versions=versions)
    assert edited != base
    (copies[0] / "_new.py").write_text("")
    assert _cache.fingerprint_of(copies, versions=versions) not in (base, edited)


@pytest.mark.parametrize("value", ["1", "true", "YES"])
def test_no_cache_switch_disables_the_disk(cache, monkeypatch, value):
    monkeypatch.setenv("NANOFB_NO_CACHE", value)
    assert not _cache.cache_enabled()
    _toy()
    _forget()
    _toy()
    assert CALLS["n"] == 2 and not cache.exists()


@pytest.mark.parametrize("value", ["", "0", "false", "off"])
def test_no_cache_switch_off_values_keep_the_cache(cache, monkeypatch, value):
    monkeypatch.setenv("NANOFB_NO_CACHE", value)
    assert _cache.cache_enabled()
    _toy()
    assert _toy.cache_path().is_file()


def test_cache_dir_resolution(monkeypatch, tmp_path):
    monkeypatch.setenv("NANOFB_CACHE_DIR", str(tmp_path / "a"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert _cache.cache_dir() == tmp_path / "a"
    monkeypatch.delenv("NANOFB_CACHE_DIR")
    assert _cache.cache_dir() == tmp_path / "xdg" / "nanofb"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert _cache.cache_dir() == tmp_path / "home" / ".cache" / "nanofb"


def test_unwritable_cache_still_derives(monkeypatch, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("a file where the cache folder should be")
    monkeypatch.setenv("NANOFB_CACHE_DIR", str(blocker))
    monkeypatch.delenv("NANOFB_NO_CACHE", raising=False)
    _forget()
    before = _cache.cache_stats()
    CALLS["n"] = 0
    assert sp.srepr(_toy()) == sp.srepr(sp.Mul(2, x + y, evaluate=False) + 2 * y)
    assert CALLS["n"] == 1 and _delta(before, "write_errors") == 1 and _delta(before, "writes") == 0
    _forget()


def test_failed_replace_leaves_old_entry_and_no_temporary(cache, monkeypatch):
    _toy()
    path = _toy.cache_path()
    intact = path.read_bytes()
    monkeypatch.setattr(_cache, "source_fingerprint", lambda: "1" * 64)

    def refuse(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", refuse)
    _forget()
    before = _cache.cache_stats()
    _toy()
    assert _delta(before, "write_errors") == 1 and CALLS["n"] == 2
    assert path.read_bytes() == intact and not list(cache.glob(".*part*"))


def test_results_that_do_not_round_trip_are_not_stored(cache):
    before = _cache.cache_stats()
    assert _not_cacheable() == {1, 2}
    assert _delta(before, "not_exact") == 1 and not _not_cacheable.cache_path().exists()


def test_clear_cache_removes_entries(cache):
    _toy()
    _toy(5)
    assert _cache.clear_cache() == 2
    assert not list(cache.iterdir())


def test_cli_cold_and_warm_runs_print_the_same(tmp_path):
    """End to end in fresh interpreters: derive and write, then load; identical JSON and exit code."""
    env = {**os.environ, "NANOFB_CACHE_DIR": str(tmp_path / "c")}
    env.pop("NANOFB_NO_CACHE", None)
    cmd = [sys.executable, "-m", "nanofb", "check", str(ROOT / "examples" / "paper-uncertain.toml"), "--json"]
    cold = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=ROOT, check=False)
    entries = sorted((tmp_path / "c" / "symbolic").glob("*.json"))
    stamps = [p.stat().st_mtime_ns for p in entries]
    warm = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=ROOT, check=False)
    assert cold.returncode == warm.returncode == 1  # the paper's uncertain design fails conditions
    assert cold.stderr == warm.stderr == ""
    assert json.loads(cold.stdout)["conditions"] and warm.stdout == cold.stdout
    assert entries and [p.stat().st_mtime_ns for p in entries] == stamps  # read, not rewritten


# ------------------------------------------------------------ issue 22: planted code, keyed entries
def _plant_condition_sides(sentinel: Path, *, mac: bool) -> Path:
    """The issue's entry: ``condition_sides`` with a ``["str", code]`` node as a side.

    ``mac=False``: the header carries the SHA-256 of the payload, recomputed (all
    an attacker without the secret can do; format 2 accepted it). ``mac=True``:
    a valid HMAC too, as if the secret had leaked, so the decoder itself is tested.
    """
    from nanofb.symbolic._serial import encode

    sides = dict(condition_sides())
    path = condition_sides.cache_path()
    code = f"__import__('pathlib').Path({str(sentinel)!r}).touch() or 1"
    sides["filtering"] = (code, sides["filtering"][1])
    payload = json.dumps(encode(sides), separators=(",", ":")).encode()
    header = {**_split(path)[0], "sha256": hashlib.sha256(payload).hexdigest()}
    if mac:
        _join(path, header, payload)
    else:
        header.pop("hmac")
        path.write_bytes(_cache._MAGIC + json.dumps(header).encode() + b"\n" + payload)
    return path


@pytest.mark.parametrize("mac", [False, True], ids=["sha256 recomputed", "valid hmac"])
def test_planted_sympify_string_in_condition_sides_never_runs(cache, tmp_path, mac):
    from nanofb._presets import preset
    from nanofb.check import _conditions as check_conditions
    from nanofb.check import check_design

    good = canonical_form(condition_sides())
    sentinel = tmp_path / "sentinel"
    path = _plant_condition_sides(sentinel, mac=mac)
    _forget()
    check_conditions._specs.cache_clear()
    try:
        before = _cache.cache_stats()
        assert canonical_form(condition_sides()) == good
        check_design(preset("paper-feedback"))  # the path of `nanofb check` (sympify at _conditions.py:50)
    finally:
        check_conditions._specs.cache_clear()
    assert not sentinel.exists()
    assert _delta(before, "corrupt") == 1
    assert b"__import__" not in path.read_bytes()  # derived again and overwritten


def test_a_string_is_never_sympified_by_the_condition_table():
    from nanofb.check._conditions import _as_expr

    with pytest.raises(TypeError, match="got str"):
        _as_expr("__import__('os')")
    assert _as_expr(2) == sp.Integer(2) and _as_expr(x) is x


@pytest.mark.parametrize("table", [
    {"nodes": [["str", "x + 1"], ["mat", "ImmutableDenseMatrix", 1, 1, [0]]], "root": 1},
    {"nodes": [["str", "x + 1"], ["tuple", [0]]], "root": 1},
    {"nodes": [["str", "k"], ["str", "x + 1"], ["dict", [[0, 1]]]], "root": 2},
    {"nodes": [["str", "x + 1"]], "root": 0},
], ids=["matrix entry", "tuple item", "dict value", "root"])
def test_decoder_refuses_strings_where_an_expression_may_stand(table):
    from nanofb.symbolic._serial import decode

    with pytest.raises(ValueError):
        decode(table)


def test_entry_written_under_another_secret_is_rebuilt(cache):
    good = _toy()
    (cache.parent / "secret").unlink()
    _cache._SECRETS.clear()  # as a new installation would: another key
    _forget()
    before = _cache.cache_stats()
    assert sp.srepr(_toy()) == sp.srepr(good) and _delta(before, "corrupt") == 1 and CALLS["n"] == 2


def test_secret_is_private_and_an_untrusted_one_is_replaced(cache, tmp_path):
    from nanofb._io import private_key

    _toy()
    secret = cache.parent / "secret"
    assert secret.stat().st_mode & 0o777 == 0o600 and len(secret.read_bytes()) == 32
    key = secret.read_bytes()
    assert private_key(secret) == key  # stable
    secret.chmod(0o644)  # readable by others: not a secret any more
    fresh = private_key(secret)
    assert fresh != key and secret.stat().st_mode & 0o777 == 0o600
    known = tmp_path / "known"
    known.write_bytes(b"k" * 32)
    known.chmod(0o600)
    secret.unlink()
    secret.symlink_to(known)  # a link to a key someone else knows
    assert private_key(secret) != b"k" * 32 and not secret.is_symlink() and known.read_bytes() == b"k" * 32


def test_planted_pint_pickle_is_never_loaded(tmp_path):
    """The issue's pint payload: a pickle in ``$XDG_CACHE_HOME/pint`` ran on the next ``nanofb check``."""
    sentinel = tmp_path / "sentinel"
    xdg = tmp_path / "xdg"
    code = f"""
import os, pathlib, pickle, pint
class Evil:
    def __reduce__(self):
        return pathlib.Path.touch, (pathlib.Path({str(sentinel)!r}),)
pint.UnitRegistry(cache_folder=":auto:")  # let pint create its cache files, then poison every one
for p in pathlib.Path({str(xdg)!r}).rglob("*"):
    if p.is_file():
        p.write_bytes(pickle.dumps(Evil()))
"""
    env = {**os.environ, "XDG_CACHE_HOME": str(xdg), "NANOFB_CACHE_DIR": str(tmp_path / "cache")}
    subprocess.run([sys.executable, "-c", code], env=env, check=True, timeout=120)
    assert any(p.is_file() for p in xdg.rglob("*")) and not sentinel.exists()
    out = subprocess.run([sys.executable, "-c", "from nanofb._quantity import parse_quantity as q; "
                          "print(q('1.5 nm', 'nm', 'a'))"], env=env, capture_output=True, text=True,
                         timeout=120, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert not sentinel.exists()
