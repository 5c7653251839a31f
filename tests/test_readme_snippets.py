"""Every fenced Python block of README.md runs as a script in a fresh interpreter.

Shortened by default: the durations, path counts and sweep grids the README writes are replaced by
small ones (:data:`QUICK`, each replacement must match the text, so a changed snippet is noticed).
``NANOFB_README_FULL=1`` (stated in the README) runs every block exactly as written.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
BLOCKS = re.findall(r"```python\n(.*?)```", README, re.S)
FULL = os.environ.get("NANOFB_README_FULL") == "1"

#: (text in the block, its quick replacement): simulation length and grid, nothing else.
QUICK = (
    ("t_end=5.0, n_paths=20", "t_end=0.02, n_paths=3"),
    ("n_paths=8, t_end=0.05", "n_paths=2, t_end=0.002"),
    ('"controller.k_x", 0.1, 10, 8, log=True', '"controller.k_x", 0.1, 10, 2, log=True'),
    ('"controller.k_I", 1e3, 1e11, 9, log=True', '"controller.k_I", 1e3, 1e11, 2, log=True'),
    ('scheduler="local"', 'scheduler="local:1"'),
)


def _shortened(code: str) -> str:
    if FULL:
        return code
    for text, quick in QUICK:
        code = code.replace(text, quick)
    return code


def test_the_readme_has_the_blocks_this_file_runs():
    assert len(BLOCKS) >= 5
    joined = "\n".join(BLOCKS)
    for text, _ in QUICK:
        assert text in joined, f"README snippet changed: {text!r} no longer appears (update QUICK)"
    assert "NANOFB_README_FULL=1" in README


@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_readme_block_runs_as_a_script(index: int, tmp_path: Path) -> None:
    code = _shortened(BLOCKS[index])
    if "designs/mine.toml" in code:  # the CI example: a user's design that passes every condition
        (tmp_path / "designs").mkdir()
        shutil.copy(ROOT / "examples" / "weak-noise-quiet-design.toml", tmp_path / "designs" / "mine.toml")
        code += "\ntest_my_design()\n"
    script = tmp_path / f"readme_block_{index}.py"
    script.write_text(code, encoding="utf-8")
    env = {**os.environ, "MPLBACKEND": "Agg", "NANOFB_NO_PROGRESS": "1",
           "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
    run = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=env, capture_output=True,
                         text=True, timeout=900, check=False)
    assert run.returncode == 0, f"README block {index} failed:\n{code}\n--- stderr ---\n{run.stderr[-3000:]}"


# ---------------------------------------------------------------- shell blocks
#: The fenced shell blocks (commands a user types) and the output blocks that show a command's
#: output (a plain fence whose first line is ``$ nanofb ...``).
SHELL_BLOCKS = re.findall(r"```(?:bash|console|sh)\n(.*?)```", README, re.S)
OUTPUT_BLOCKS = re.findall(r"```\n\$ (nanofb [^\n]*)\n(.*?)```", README, re.S)

#: Commands not run, by their start: the install and the suite itself.
SKIPPED = {
    "pip install": "installs the package: the tests run in the installed checkout",
    "pytest": "the suite itself, of which this test is part",
}
#: Commands too costly for the suite, by their start, with the reason and what covers them.
EXCLUDED = {
    "nanofb reproduce": "225 s (README); `reproduce --quick` runs in tests/test_report_e2e.py",
    "nanofb design examples/paper-uncertain.toml": "a 40 s gain search with no shorter form; "
                                                    "tests/test_design_validate.py runs it on the preset",
    "nanofb design preset:weak-noise-quiet --validate": (
        "minutes of validation runs; the CI block above checks the file it wrote, "
        "examples/weak-noise-quiet-design.toml"),
    "nanofb validate examples/weak-noise-quiet-design.toml": "90 s of validation runs; "
                                                              "tests/test_spec.py validates a short run",
    "nanofb design examples/room-temperature.toml --validate": (
        "165 s robust search (README, measured by hand; no test repeats it); tests/test_design_validate.py "
        "runs the search on weak-noise-quiet, examples/room-temperature-design.toml is this one's output"),
    "nanofb design examples/room-temperature.toml --tradeoff": (
        "20 s of analysis; tests/test_design_tradeoff.py runs the --tradeoff command"),
    "nanofb validate examples/room-temperature-design.toml": (
        "13 runs of 20 paths, 36-138 s (README, measured by hand); tests/test_design_validate.py "
        "validates the weak-noise-quiet example"),
}
#: Exit codes the README documents for a command (default 0): a failing design exits 1.
EXIT_CODES = {"nanofb check examples/paper-feedback.toml": 1}
#: (text in a command, its quick replacement): grid sizes, paths, durations; the sweep in-process
#: (the Python sweep block already starts a local Dask cluster; a second would cost ~20 s).
QUICK_SHELL = (
    ("--x k_x:1:3000:240 --y k_I:1e-2:1e13:200", "--x k_x:1:3000:24 --y k_I:1e-2:1e13:20"),
    ("--x k_x:1:1000:40 --y Ts:1e-6:1e-3:30", "--x k_x:1:1000:4 --y Ts:1e-6:1e-3:3"),
    ("--paths 20 --t-end 5 ", "--paths 3 --t-end 0.02 "),
    ("--x controller.k_x:0.1:10:8 --y controller.k_I:1e3:1e11:9", "--x controller.k_x:0.1:10:2 --y "
                                                                  "controller.k_I:1e3:1e11:2"),
    ("--paths 8 --t-end 0.05", "--paths 3 --t-end 0.002"),
    (" --scheduler local", ""),
)


def _commands(block: str) -> list[str]:
    """The commands of a shell block: continuations joined, comments dropped, ``&&`` split."""
    text = block.replace("\\\n", " ")
    out = []
    for line in text.splitlines():
        line = line.split(" #", 1)[0].strip()
        out += [c.strip() for c in line.split("&&") if c.strip()]
    return [" ".join(c.split()) for c in out]


COMMANDS = [c for b in SHELL_BLOCKS for c in _commands(b)]
RUN = [c for c in COMMANDS if not c.startswith((*SKIPPED, *EXCLUDED))]


def _run_cli(command: str, tmp_path: Path, monkeypatch, capsys) -> tuple[int, str]:
    """Run one README command in-process (``nanofb.cli.main``) in ``tmp_path``, shortened unless FULL."""
    from nanofb.cli import main

    if not FULL:
        for text, quick in QUICK_SHELL:
            command = command.replace(text, quick)
    argv = shlex.split(command)
    assert argv[0] == "nanofb", command
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("NANOFB_NO_PROGRESS", "1")
    capsys.readouterr()
    code = main(argv[1:])
    return code, capsys.readouterr().out


def test_every_readme_shell_command_is_run_or_listed_with_a_reason():
    assert RUN and OUTPUT_BLOCKS
    for start in (*SKIPPED, *EXCLUDED, *EXIT_CODES):
        assert any(c.startswith(start) for c in COMMANDS + [c for c, _ in OUTPUT_BLOCKS]), \
            f"stale entry {start!r}: no README command starts so"
    for text, _ in QUICK_SHELL:
        assert any(text in c + " " for c in RUN), f"README command changed: {text!r} (update QUICK_SHELL)"
    for c in COMMANDS:
        assert c.split()[0] in ("nanofb", "pip", "pytest"), f"a README shell line that is no command: {c!r}"


@pytest.mark.parametrize("command", RUN)
def test_readme_shell_command_runs(command, tmp_path, monkeypatch, capsys):
    import matplotlib.pyplot as plt

    code, _ = _run_cli(command, tmp_path, monkeypatch, capsys)
    plt.close("all")
    assert code == EXIT_CODES.get(command, 0), command
    argv = shlex.split(command)
    for flag in ("-o", "--plot"):  # the files the command promises
        if flag in argv:
            assert (tmp_path / argv[argv.index(flag) + 1]).is_file(), (command, flag)


@pytest.mark.parametrize("index", range(len(OUTPUT_BLOCKS)))
def test_readme_shows_the_real_output(index, tmp_path, monkeypatch, capsys):
    command, shown = OUTPUT_BLOCKS[index]
    code, out = _run_cli(command, tmp_path, monkeypatch, capsys)
    assert code == EXIT_CODES.get(command, 0), command
    real = [line.rstrip() for line in out.rstrip("\n").splitlines()]
    assert real == [line.rstrip() for line in shown.rstrip("\n").splitlines()], "\n".join(real)
