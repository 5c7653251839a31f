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
