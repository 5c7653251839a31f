"""Every output is written atomically; a bad output path fails first, in one line (issue 14, items 4-5)."""

import ast
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from nanofb import PRESETS
from nanofb._io import (
    OutputPathError,
    atomic_path,
    atomic_savefig,
    atomic_write_text,
    output_dir,
    output_path,
)
from nanofb.cli import main
from nanofb.sim import SimResult, simulate

ROOT = Path(__file__).resolve().parents[1]


def _leftovers(folder: Path) -> list[Path]:
    return [p for p in folder.iterdir() if ".part" in p.name]


# ------------------------------------------------------------------ the helper
def test_a_writer_that_raises_leaves_the_old_file(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old, complete")
    for exc in (RuntimeError("disk on fire"), KeyboardInterrupt()):
        with pytest.raises(type(exc)), atomic_path(target) as tmp:
            tmp.write_text("new, half writ")
            raise exc
        assert target.read_text() == "old, complete" and not _leftovers(tmp_path)
    atomic_write_text(target, "new, complete")
    assert target.read_text() == "new, complete" and not _leftovers(tmp_path)


def test_the_old_file_mode_is_kept(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")
    target.chmod(0o640)
    atomic_write_text(target, "new")
    assert target.stat().st_mode & 0o777 == 0o640


def test_a_figure_goes_to_exactly_the_name_given(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure()
    try:
        for name in ("plot.png", "plot.svg", "noext"):
            atomic_savefig(fig, tmp_path / name)
        assert (tmp_path / "noext").read_bytes().startswith(b"\x89PNG")  # not noext.png
        assert b"<svg" in (tmp_path / "plot.svg").read_bytes()
        assert sorted(p.name for p in tmp_path.iterdir()) == ["noext", "plot.png", "plot.svg"]
    finally:
        plt.close(fig)


@pytest.mark.parametrize(("make", "want"), [
    (lambda t: t / "missing" / "x.nc", "folder"),
    (lambda t: t, "is a folder"),
    (lambda t: (t / "f").write_text("") or t / "f" / "sub.nc", "is a file, not a folder"),
    (lambda t: "", "not a file name"),
])
def test_bad_output_paths_are_named(tmp_path, make, want):
    with pytest.raises(OutputPathError, match=want):
        output_path(make(tmp_path))


def test_output_dir_is_created_and_files_are_refused(tmp_path):
    assert output_dir(tmp_path / "a" / "b").is_dir()
    (tmp_path / "f").write_text("")
    with pytest.raises(OutputPathError, match="is a file"):
        output_dir(tmp_path / "f")
    with pytest.raises(OutputPathError, match="is a file"):
        output_dir(tmp_path / "f" / "sub")


def _unwritable_folder(tmp_path: Path) -> Path:
    """A folder this process cannot create files in (root ignores permission bits: use sysfs)."""
    if os.geteuid() == 0:
        return Path("/sys/kernel")
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o500)
    return folder


def test_an_unwritable_folder_is_refused_before_any_work(tmp_path):
    folder = _unwritable_folder(tmp_path)
    with pytest.raises(OutputPathError, match="not writable"):
        output_path(folder / "x.nc")
    with pytest.raises(OutputPathError, match="not writable"):
        output_dir(folder)


# ------------------------------------------------------------------ netCDF, interrupted
def _small_result(seed: int = 0) -> SimResult:
    return simulate(PRESETS["weak-noise"], controller="ideal", t_end=0.02, n_paths=3, seed=seed,
                    progress=False)


def test_netcdf_interrupted_inside_the_writer_keeps_the_old_file(tmp_path, monkeypatch):
    good, path = _small_result(0), tmp_path / "b.nc"
    good.to_netcdf(path)
    before = path.read_bytes()
    real = xr.Dataset.to_netcdf

    def half_then_interrupt(self, target, *args, **kwargs):
        real(self.isel(time=slice(0, 1)), target, *args, **kwargs)  # a small, valid but wrong file
        raise KeyboardInterrupt

    monkeypatch.setattr(xr.Dataset, "to_netcdf", half_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        _small_result(1).to_netcdf(path)
    monkeypatch.undo()
    assert path.read_bytes() == before and not _leftovers(tmp_path)
    back = SimResult.from_netcdf(path)
    np.testing.assert_array_equal(back.ds["x"].values, good.ds["x"].values)


CHILD = textwrap.dedent("""
    import sys, time
    import xarray as xr
    from nanofb import PRESETS
    from nanofb.sim import simulate
    res = simulate(PRESETS["weak-noise"], controller="ideal", t_end=0.02, n_paths=3, seed=5, progress=False)
    real = xr.Dataset.to_netcdf
    def slow(self, target, *a, **k):
        real(self, target, *a, **k)
        with open(target, "r+b") as fh:  # the new file now sits half rewritten
            fh.truncate(200)
        print("writing", flush=True)
        time.sleep(60)
    xr.Dataset.to_netcdf = slow
    res.to_netcdf(sys.argv[1])
""")


def test_sigint_while_writing_netcdf_keeps_the_old_file(tmp_path):
    """Ctrl-C during the write, in a real process: the issue replaced a 4.9 MB file by 239 bytes."""
    good, path = _small_result(0), tmp_path / "b.nc"
    good.to_netcdf(path)
    before = path.read_bytes()
    env = {**os.environ, "PYTHONPATH": str(ROOT), "NANOFB_NO_PROGRESS": "1"}
    with subprocess.Popen([sys.executable, "-c", CHILD, str(path)], stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE, text=True, env=env, cwd=tmp_path) as child:
        try:
            assert child.stdout.readline().strip() == "writing"
            time.sleep(0.2)
            child.send_signal(signal.SIGINT)
            _, err = child.communicate(timeout=60)
        finally:
            if child.poll() is None:
                child.kill()
                child.communicate()
    assert child.returncode != 0 and "KeyboardInterrupt" in err
    assert path.read_bytes() == before and not _leftovers(tmp_path)


# ------------------------------------------------------------------ the commands
def _one_error_line(capsys, command: str) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"nanofb {command}: error: "), err
    return err[0]


def test_region_output_paths(tmp_path, capsys):
    grid = ["--x", "k_x:1:2:3", "--y", "k_I:0.1:0.2:3", "--mc-samples", "0", "--no-progress"]
    png = tmp_path / "all-stable.png"  # the whole grid is stable: the plot used to crash
    assert main(["region", "preset:weak-noise", *grid, "-o", str(png)]) == 0
    assert png.read_bytes().startswith(b"\x89PNG")
    capsys.readouterr()
    for bad, want in ((tmp_path, "is a folder"), (tmp_path / "r.xyz", "unknown figure format"),
                      (tmp_path / "no" / "r.png", "does not exist")):
        assert main(["region", "preset:weak-noise", *grid, "-o", str(bad)]) == 2
        assert want in _one_error_line(capsys, "region")
    assert not (tmp_path.parent / f"{tmp_path.name}.png").exists()


def test_simulate_to_a_missing_folder_says_so(tmp_path, capsys):
    out = tmp_path / "missing" / "dir" / "x.nc"
    assert main(["simulate", "preset:weak-noise", "--t-end", "0.02", "--paths", "3", "-o", str(out)]) == 2
    line = _one_error_line(capsys, "simulate")
    assert "does not exist" in line and "Permission denied" not in line


@pytest.mark.parametrize("case", ["file", "below a file", "unwritable"])
def test_reproduce_out_paths(tmp_path, capsys, case):
    f = tmp_path / "FILE"
    f.write_text("not a folder")
    out = {"file": f, "below a file": f / "sub", "unwritable": _unwritable_folder(tmp_path)}[case]
    assert main(["reproduce", "--quick", "--out", str(out), "--no-progress"]) == 2
    assert "--out: cannot write" in _one_error_line(capsys, "reproduce")


def test_junit_and_design_outputs_are_checked_first(tmp_path, capsys):
    assert main(["check", "preset:weak-noise", "--junit", str(tmp_path / "no" / "j.xml")]) == 2
    assert "--junit" in _one_error_line(capsys, "check")
    assert main(["design", "preset:weak-noise", "-o", str(tmp_path)]) == 2
    assert "--output" in _one_error_line(capsys, "design")
    assert main(["check", "preset:weak-noise", "--junit", str(tmp_path / "j.xml")]) == 1
    assert (tmp_path / "j.xml").read_text().startswith("<?xml") and not _leftovers(tmp_path)


# ------------------------------------------------------------------ no writer bypasses the helper
_WRITE_METHODS = {"write_text", "write_bytes"}
_LIBRARY_WRITERS = {"savefig", "to_netcdf"}
_IN_MEMORY_OR_TEMPORARY = {"tmp", "buf"}


def _direct_writes(path: Path) -> list[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    bad = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        f = node.func
        name = f.attr if isinstance(f, ast.Attribute) else (f.id if isinstance(f, ast.Name) else "")
        first = node.args[0] if node.args else None
        target = first.id if isinstance(first, ast.Name) else None
        if name in _WRITE_METHODS:
            bad.append(f"{path.name}:{node.lineno} .{name}()")
        elif name == "open" and len(node.args) > 1 and isinstance(node.args[1], ast.Constant) \
                and any(c in str(node.args[1].value) for c in "wax"):
            bad.append(f"{path.name}:{node.lineno} open(..., {node.args[1].value!r})")
        elif (name in _LIBRARY_WRITERS and isinstance(f, ast.Attribute)
              and isinstance(f.value, ast.Attribute | ast.Name)):
            owner = f.value.attr if isinstance(f.value, ast.Attribute) else f.value.id
            if owner in ("fig", "figure", "ds") and target not in _IN_MEMORY_OR_TEMPORARY:
                bad.append(f"{path.name}:{node.lineno} {owner}.{name}({target or '...'})")
    return bad


def test_every_file_nanofb_writes_goes_through_the_atomic_helper():
    """Direct writes (write_text, open for writing, figure.savefig / Dataset.to_netcdf to a final
    path) appear only in nanofb/_io.py; everywhere else writes via atomic_path and friends."""
    offenders = []
    for path in sorted((ROOT / "nanofb").rglob("*.py")):
        if path.name != "_io.py":
            offenders += _direct_writes(path)
    assert not offenders, offenders
    assert _direct_writes(ROOT / "nanofb" / "_io.py")  # the check can fail: the helper itself writes
