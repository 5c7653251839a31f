"""Every notebook runs headless from a clean kernel, and is committed without outputs.

The three notebooks execute concurrently (one kernel each) with
``NANOFB_NOTEBOOK_QUICK=1``: their parameter cells shrink grids and runs, the
code path is the same.
"""

import re
from pathlib import Path

import nbformat
import pytest

from nanofb import load_design
from nanofb._dev.notebooks import NOTEBOOKS, execute_notebooks, stored_outputs, tagged_png

NB_DIR = Path(__file__).resolve().parent.parent / "notebooks"
PNG = b"\x89PNG\r\n\x1a\n"


def test_the_notebook_list_is_complete():
    assert sorted(p.name for p in NB_DIR.glob("*.ipynb")) == sorted(NOTEBOOKS)


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_committed_without_outputs(name):
    assert stored_outputs(NB_DIR / name) == [], f"{name}: strip the outputs before committing"
    nb = nbformat.read(NB_DIR / name, as_version=4)
    nbformat.validate(nb)
    first_code = next(c for c in nb.cells if c.cell_type == "code")
    assert "parameters" in first_code.metadata.get("tags", [])
    assert "NANOFB_NOTEBOOK_QUICK" in first_code.source


def test_output_detection_can_fail(tmp_path):
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("1 + 1"), nbformat.v4.new_code_cell("2")])
    out = nbformat.v4.new_output("execute_result", data={"text/plain": "2"}, execution_count=1)
    nb.cells[1].outputs = [out]
    nb.cells[1].execution_count = 1
    nbformat.write(nb, tmp_path / "x.ipynb")
    assert stored_outputs(tmp_path / "x.ipynb") == [1]
    with pytest.raises(ValueError, match="no cell tagged"):
        tagged_png(nb, "screenshot")


@pytest.fixture(scope="module")
def executed(tmp_path_factory):
    workdir = tmp_path_factory.mktemp("notebooks")
    results = execute_notebooks([NB_DIR / n for n in NOTEBOOKS], quick=True, cwd=workdir, timeout=300)
    return dict(zip(NOTEBOOKS, results, strict=True)), workdir


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebook_runs_headless_without_errors(executed, name):
    results, _ = executed
    result = results[name]
    if isinstance(result, BaseException):
        text = re.sub(r"\x1b\[[0-9;]*m", "", str(result))  # the kernel's traceback is ANSI-coloured
        pytest.fail(f"{name} failed: {type(result).__name__}: {text}")
    errors = [o for c in result.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "error"]
    assert not errors


def test_tuning_notebook_draws_the_snapshot_and_saves_a_checkable_design(executed):
    results, workdir = executed
    nb = results[NOTEBOOKS[0]]
    assert not isinstance(nb, BaseException)
    png = tagged_png(nb, "screenshot")
    assert png[:8] == PNG and len(png) > 20_000
    saved = load_design(workdir / "tuned-design.toml")
    assert saved.controller.k_x == 50.0 and saved.controller.k_I == 2.0
    text = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.outputs)
    assert "nanofb check exit status: 1" in text or "nanofb check exit status: 0" in text


def test_reproduce_notebook_shows_each_figure_once(executed):
    """Issue 21: a pyplot figure passed to display() was shown again by the inline backend."""
    results, _ = executed
    nb = results["03_reproduce_paper.ipynb"]
    assert not isinstance(nb, BaseException)
    for cell in (c for c in nb.cells if c.cell_type == "code"):
        images = [o["data"]["image/png"] for o in cell.outputs if "image/png" in o.get("data", {})]
        assert len(set(images)) == len(images), cell.source[:80]  # no figure twice
        if "show(" in cell.source and "def show" not in cell.source:
            assert len(images) == cell.source.count("show("), cell.source[:80]


def test_tuning_notebook_counts_the_failures_like_nanofb_check(executed):
    """The save cell prints the Python check's count and then runs nanofb check: the same rows."""
    results, workdir = executed
    nb = results[NOTEBOOKS[0]]
    text = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.outputs)
    saved = re.findall(r"\((\d+) condition\(s\) fail: ", text)  # the Python check of save_design
    cli = re.findall(r"(\d+) of \d+ conditions FAIL", text)  # nanofb check's own table
    assert saved and cli and saved[-1] == cli[-1], (saved, cli)
