"""Every fenced Python block of README.md runs as a script in a fresh interpreter.

Shortened by default: the durations, path counts and sweep grids the README writes are replaced by
small ones (:data:`QUICK`, each replacement must match the text, so a changed snippet is noticed).
``NANOFB_README_FULL=1`` (stated in the README) runs every block exactly as written.
"""

from __future__ import annotations

import os
import re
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
