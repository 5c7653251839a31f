"""The fuzz corpus as a test: mutated designs through check, simulate, region and validate (issue 14).

Seeded mutations of ``examples/*.toml`` and special paths (``tests/fuzz_corpus.py``) go through
``nanofb.cli.main`` in this process. Every run must end with exit 0 or 1 and valid JSON, or exit 2
and one error line: never a traceback, an internal error (exit 3) or a hang (a 60 s guard per run;
the cost pre-flight limit is lowered to 20 s so that a slow run is refused rather than waited for).
"""

import pytest
from fuzz_corpus import Hang, commands, make_corpus, problems, run_one, special_paths

import nanofb._config as config

N_FILES = 80
SEED = 14


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    folder = tmp_path_factory.mktemp("fuzz")
    return [str(p) for p in make_corpus(folder, N_FILES, SEED)] + special_paths(folder)


def test_the_corpus_is_varied(corpus):
    """Some files load (the commands run) and some do not: the test exercises both."""
    codes = [run_one(["check", path, "--json"])[0] for path in corpus]
    assert codes.count(2) >= 10 and codes.count(0) + codes.count(1) >= 5


def test_no_command_crashes_or_hangs_on_the_corpus(corpus, monkeypatch):
    monkeypatch.setenv("NANOFB_NO_PROGRESS", "1")
    monkeypatch.setitem(config.defaults, "max_run_seconds", 20.0)
    failures = []
    for path in corpus:
        for argv in commands(path):
            try:
                rc, out, err = run_one(argv, timeout=60)
                bad = problems(argv, rc, out, err)
            except Hang as exc:
                bad, err = [str(exc)], ""
            if bad:
                failures.append(f"{' '.join(argv)}: {bad}: {err.strip().splitlines()[-1:] if err else ''}")
    assert not failures, "\n".join(failures)


# ------------------------------------------------------------ issue 22: hostile state and faults
import errno  # noqa: E402
import hashlib  # noqa: E402
import json  # noqa: E402
import os  # noqa: E402
import random  # noqa: E402
import signal  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
#: Cheap derivations whose entries are planted (each plant costs one re-derivation).
PLANTED = ("filter_dc_gain", "estimator_static_bias", "window_filter_response", "estimator_noise")


def _node_mutations(rng: random.Random, nodes: list, sentinel: Path) -> list:
    code = f"__import__('pathlib').Path({str(sentinel)!r}).touch() or 1"
    nodes = json.loads(json.dumps(nodes))
    i = rng.randrange(len(nodes))
    kind = rng.choice(["code", "eval", "class", "forward", "garbage"])
    if kind == "code":  # every node that refers to node i now gets a string that sympify would run
        nodes[i] = ["str", code]
    elif kind == "eval":
        nodes[i] = ["eval", code]
    elif kind == "class":
        nodes[i] = ["dc", "subprocess.Popen", {}]
    elif kind == "forward":
        nodes[i] = ["tuple", [len(nodes) + 5]]
    else:
        nodes[i] = rng.choice([None, 1, "x", [], {"a": 1}])
    return nodes


def test_planted_cache_entries_never_run_and_check_prints_the_same(tmp_path, monkeypatch):
    """Seeded plants (code strings, foreign classes, bad references; with and without a valid MAC)."""
    import shutil

    from fuzz_corpus import problems, run_one

    import nanofb.symbolic as symbolic
    from nanofb._config import cache_dir
    from nanofb.check import _conditions as check_conditions
    from nanofb.symbolic import _cache

    if (cache_dir() / "symbolic").is_dir():  # start warm: a copy of this installation's entries and secret
        shutil.copytree(cache_dir() / "symbolic", tmp_path / "cache" / "symbolic")
        if (cache_dir() / "secret").is_file():
            shutil.copy2(cache_dir() / "secret", tmp_path / "cache" / "secret")
    monkeypatch.setenv("NANOFB_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("NANOFB_NO_CACHE", raising=False)
    _cache.clear_cache(disk=False)
    check_conditions._specs.cache_clear()
    argv = ["check", "preset:paper-feedback", "--json"]
    clean = run_one(argv)
    rng, sentinel = random.Random(22), tmp_path / "sentinel"
    try:
        for trial in range(4):
            func = getattr(symbolic, PLANTED[trial % len(PLANTED)])
            path = func.cache_path()
            raw = path.read_bytes()
            head, payload = raw[len(_cache._MAGIC):].split(b"\n", 1)
            header = json.loads(head)
            table = json.loads(payload)
            table["nodes"] = _node_mutations(rng, table["nodes"], sentinel)
            payload = json.dumps(table).encode()
            header["sha256"] = hashlib.sha256(payload).hexdigest()
            if rng.random() < 0.5:  # as if the secret had leaked: the decoder must refuse on its own
                header["hmac"] = _cache.entry_mac(_cache._secret(), header["entry"], header["key"],
                                                  header["fingerprint"], payload)
            path.write_bytes(_cache._MAGIC + json.dumps(header).encode() + b"\n" + payload)
            _cache.clear_cache(disk=False)
            check_conditions._specs.cache_clear()
            rc, out, err = run_one(argv)
            assert not problems(argv, rc, out, err) and (rc, out) == clean[:2], (trial, err)
            assert not sentinel.exists()
    finally:
        _cache.clear_cache()
        check_conditions._specs.cache_clear()


SWEEP = ["sweep", "preset:paper-feedback", "--x", "controller.k_x:0.5:1:2", "--paths", "4", "--t-end", "0.02",
         "--no-progress", "--json"]


def _sweep_problems(argv, rc, out, err):
    from fuzz_corpus import problems

    # a sweep prints its cost line and the recomputed cells' warnings on stderr before any error
    lines = [ln for ln in err.splitlines() if not ln.startswith(("sweep: ", "nanofb sweep: warning: "))]
    return problems(argv, rc, out, "\n".join(lines))


def test_edited_cells_are_recomputed_never_used(tmp_path):
    from fuzz_corpus import run_one

    out = tmp_path / "s.nc"
    argv = [*SWEEP, "-o", str(out)]
    rc, text, err = run_one(argv)
    assert rc == 0, err
    import xarray as xr

    reference = xr.load_dataset(out).drop_vars("wall_time")
    rng = random.Random(22)
    cells = sorted((tmp_path / "s.nc.cells").glob("*/cell-*.json"))
    for trial in range(4):
        cell = rng.choice(cells)
        rec = json.loads(cell.read_text())
        kind = rng.choice(["value", "delete", "type", "nan", "truncate", "counts"])
        key = rng.choice(sorted(rec))
        if kind == "value":
            rec[key] = rng.choice([999.0, 0.0, -1.0, 1e308, "x", None, [], True])
        elif kind == "delete":
            rec.pop(key)
        elif kind == "type":
            rec[key] = str(rec[key])
        elif kind == "counts":
            rec["status"] = {"ok": rng.randrange(100), "diverged": rng.randrange(3)}
        text_ = json.dumps(rec)
        if kind == "nan":
            text_ = text_.replace('"sigma_x": ', '"sigma_x": NaN, "_": ', 1)
        if kind == "truncate":
            text_ = text_[:rng.randrange(len(text_))]
        cell.write_text(text_)
        rc, text, err = run_one(argv)
        assert not _sweep_problems(argv, rc, text, err) and rc == 0, (trial, kind, key, err)
        xr.testing.assert_identical(xr.load_dataset(out).drop_vars("wall_time"), reference)


def test_fault_injecting_writer_never_ends_in_exit_3(tmp_path, monkeypatch):
    """The n-th flush of a write fails with a seeded errno: one line and exit 2, the old file intact."""
    from fuzz_corpus import run_one

    from nanofb import _io

    rng = random.Random(22)
    target = tmp_path / "out.nc"
    runs = {
        "simulate": ["simulate", "preset:weak-noise", "--controller", "ideal", "--t-end", "0.02",
                     "--paths", "3", "--no-progress", "--json", "-o", str(target)],
        "sweep": [*SWEEP, "-o", str(target)],
        "check": ["check", "preset:paper-feedback", "--json", "--junit", str(target)],
    }
    real = _io._fsync
    for trial in range(4):
        name = rng.choice(sorted(runs))
        argv = runs[name]
        target.write_bytes(b"old")
        fail_at, code = rng.randrange(3), rng.choice([errno.ENOSPC, errno.EIO, errno.EDQUOT, errno.EROFS])
        calls = {"n": 0}

        def flaky(path, fail_at=fail_at, code=code, calls=calls):
            calls["n"] += 1
            if calls["n"] > fail_at:
                raise OSError(code, os.strerror(code))
            real(path)

        monkeypatch.setattr(_io, "_fsync", flaky)
        rc, out, err = run_one(argv)
        monkeypatch.setattr(_io, "_fsync", real)
        assert not _sweep_problems(argv, rc, out, err), (trial, name, err)
        assert rc == 2 or calls["n"] <= fail_at, (trial, name, rc, err)
        if rc == 2:
            assert target.read_bytes() == b"old"
        leftovers = [p.name for p in tmp_path.rglob(".*") if ".part" in p.name or p.name.endswith(".lock")]
        assert not leftovers, leftovers


def test_sigint_at_random_moments_leaves_no_traceback_and_a_whole_file(tmp_path):
    rng = random.Random(22)
    target = tmp_path / "run.nc"
    target.write_bytes(b"old")
    env = {**os.environ, "PYTHONPATH": str(ROOT), "NANOFB_NO_PROGRESS": "1"}
    argv = [sys.executable, "-m", "nanofb", "simulate", "preset:weak-noise", "--controller", "ideal",
            "--t-end", "0.5", "--paths", "20", "-o", str(target)]
    for _ in range(3):
        delay = rng.uniform(1.0, 6.0)
        with subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env,
                              cwd=tmp_path) as proc:
            time.sleep(delay)
            proc.send_signal(signal.SIGINT)
            _, err = proc.communicate(timeout=120)
        assert proc.returncode in (0, 130) and "Traceback" not in err, (delay, err)
        data = target.read_bytes()
        assert data == b"old" or data[:4] == b"\x89HDF", delay  # the old file or a whole new one
        assert not [p for p in tmp_path.iterdir() if ".part" in p.name or p.name.endswith(".lock")]
