"""Internal errors, the numba cache fallback, statistics of few paths (issue 14, items 8-9, Statistics)."""

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import nanofb.cli._check as check_command
from nanofb.cli import EXIT_CODES, main
from nanofb.sim import MIN_STATIONARY_PATHS, SimResult
from nanofb.sim._result import build_dataset

ROOT = Path(__file__).resolve().parents[1]


def _bug(args):
    return 1 / 0  # a bug, not bad input


def test_an_internal_error_is_one_line_and_exit_3(monkeypatch, capsys):
    monkeypatch.delenv("NANOFB_DEBUG", raising=False)
    monkeypatch.setattr(check_command, "run", _bug)
    assert main(["check", "preset:weak-noise"]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0]
    assert err[0].startswith("nanofb check: internal error (a bug in nanofb")
    assert "ZeroDivisionError" in err[0]
    assert "--debug" in err[0] and "NANOFB_DEBUG=1" in err[0]


@pytest.mark.parametrize("how", ["--debug before", "--debug after", "NANOFB_DEBUG"])
def test_debug_prints_the_traceback(monkeypatch, capsys, how):
    monkeypatch.setattr(check_command, "run", _bug)
    argv = ["check", "preset:weak-noise"]
    if how == "--debug before":
        argv = ["--debug", *argv]
    elif how == "--debug after":
        argv = [*argv, "--debug"]
    else:
        monkeypatch.setenv("NANOFB_DEBUG", "1")
    assert main(argv) == 3
    err = capsys.readouterr().err
    assert "Traceback (most recent call last)" in err and "ZeroDivisionError" in err
    assert err.strip().splitlines()[-1].startswith("nanofb check: internal error")


def test_bad_input_is_still_exit_2_and_failed_conditions_exit_1(capsys):
    assert main(["check", "no-such-file.toml"]) == 2
    assert main(["check", "preset:paper-feedback"]) == 1
    capsys.readouterr()


def test_help_documents_the_exit_codes():
    out = subprocess.run([sys.executable, "-m", "nanofb", "--help"], capture_output=True, text=True, cwd=ROOT,
                         env={**os.environ, "PYTHONPATH": str(ROOT)}, check=True).stdout
    flat = " ".join(out.split())
    for code, meaning in EXIT_CODES.items():
        assert f"{code} {' '.join(meaning.split()[:3])}" in flat
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert "3 for an internal error" in readme and "NANOFB_DEBUG" in readme


# ------------------------------------------------------------------ numba without a cache folder
NO_LOCATOR = """
import numpy as np
from nanofb.sim import caching_disabled
from nanofb.sim._rng import normal, seed_key
print(len(caching_disabled), normal(seed_key(3), 0))
"""


def test_numba_without_a_writable_cache_compiles_without_caching(tmp_path):
    """No locator: NUMBA_CACHE_DIR is a file and numba may use no other place (as with HOME unset
    on a read-only install). It used to fail with "cannot cache function '_g': no locator available"."""
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("")
    env = {k: v for k, v in os.environ.items() if k not in ("HOME",)}
    env.update(PYTHONPATH=str(ROOT), NUMBA_CACHE_DIR=str(blocker),
               NUMBA_CACHE_LOCATOR_CLASSES="UserProvidedCacheLocator")
    run = subprocess.run([sys.executable, "-c", NO_LOCATOR], capture_output=True, text=True, env=env,
                         cwd=tmp_path, timeout=600, check=False)
    assert run.returncode == 0, run.stderr[-2000:]
    n, value = run.stdout.split()
    env_ok = {**os.environ, "PYTHONPATH": str(ROOT)}
    cached = subprocess.run([sys.executable, "-c", NO_LOCATOR], capture_output=True, text=True, env=env_ok,
                            cwd=tmp_path, timeout=600, check=True).stdout.split()
    assert int(n) > 10 and cached[0] == "0"  # every kernel fell back; with a locator none did
    assert float(value) == float(cached[1])  # the same numbers either way


# ------------------------------------------------------------------ statistics of few paths
def _white(P: int, N: int, sigma: float, rng: np.random.Generator) -> SimResult:
    """A fake ensemble: x - x* independent N(0, sigma^2) at each of N outputs (white in time)."""
    times = np.linspace(0.0, 1.0, N)
    x = sigma * rng.standard_normal((P, N)) + times[None, :]
    out = {k: np.zeros((P, N)) for k in ("v", "v_avg", "u", "xhat", "F_p")}
    out["x"] = x
    info = {"design": "white", "controller": "none", "model": "inertial", "friction": "none",
            "scheme": "none", "n_paths": P, "t_end": 1.0, "dt": 1.0, "Ts": 1.0, "seed": 0, "wall_time_s": 0.0}
    diag = {"steps": np.ones(P), "unresolved": np.zeros(P)}
    ds = build_dataset(out, times, 1.0, np.zeros(P, dtype=np.int64), np.full(P, np.nan), diag, info)
    return SimResult(ds)


def test_two_paths_give_no_standard_error_instead_of_a_false_one():
    """With 2 paths each path's share of the variance is the same number: the old estimator said 3.6e-19."""
    res = _white(2, 400, 1.0, np.random.default_rng(0))
    assert MIN_STATIONARY_PATHS == 3
    with pytest.raises(ValueError, match="need >= 3 surviving paths"):
        res.stationary()
    assert "error" in res.summary()["stationary"]


@pytest.mark.parametrize("P", [3, 5, 20])
def test_the_jackknife_standard_error_matches_the_spread_over_replicates(P):
    """Over K seeded replicates the reported SE of var_x matches the standard deviation of var_x.

    For white data the time average over the N_w window outputs of the ensemble variance has
    standard deviation ``sigma^2 sqrt(2 / (N_w (P - 1)))``; the jackknife estimates it from the
    paths alone and is conservative: its mean square is about ``(P-1)/(P-2)`` times the variance
    (measured over 1000 replicates: 1.92, 1.53, 1.29, 1.12, 1.05 at 3, 4, 5, 10, 20 paths).
    Over K = 400 replicates the spread has a relative standard error of 1/sqrt(2 K) = 3.5 % and
    the RMS of the SE under 5 %: 15 % is 3 of them.
    """
    rng = np.random.default_rng(P)
    K, N, sigma = 400, 201, 2.0
    stats = [_white(P, N, sigma, rng).stationary() for _ in range(K)]
    var = np.array([s["var_x_nm2"] for s in stats])
    se = np.array([s["var_x_se_nm2"] for s in stats])
    n_w = stats[0]["n_times"]
    exact = sigma**2 * math.sqrt(2.0 / (n_w * (P - 1)))
    assert abs(var.mean() - sigma**2) < 4 * exact / math.sqrt(K)  # unbiased
    assert abs(var.std(ddof=1) / exact - 1) < 0.15
    inflation = math.sqrt((P - 1) / (P - 2))
    assert abs(np.sqrt((se**2).mean()) / (inflation * exact) - 1) < 0.15
    sig = np.array([s["sigma_x_se_nm"] for s in stats])
    np.testing.assert_allclose(sig, se / (2 * np.sqrt(var)))
