"""Issue 22: faults that ended in exit 3, a traceback or a silent loss end in one line and exit 2.

Killed writers' temporary files, a second writer of the same ``-o``, a full disk (a fault-injecting
writer: no real full disk), output paths refused before any work.
"""

import errno
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import xarray as xr

import nanofb.sweep  # noqa: F401  (imported before any test patches nanofb.sim.simulate, whose keywords it reads)
from nanofb import _io
from nanofb.cli import main

ROOT = Path(__file__).resolve().parents[1]
SIM = ["simulate", "preset:weak-noise", "--controller", "ideal", "--t-end", "0.02", "--paths", "3",
       "--no-progress"]
SWEEP = ["sweep", "preset:paper-feedback", "--x", "controller.k_x:0.5:1:2", "--paths", "4", "--t-end", "0.02",
         "--no-progress"]
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "NANOFB_NO_PROGRESS": "1"}


def _one_error_line(capsys, command: str) -> str:
    """The one error line on stderr (a sweep also prints its cost line first); no traceback."""
    err = capsys.readouterr().err.strip().splitlines()
    errors = [ln for ln in err if ln.startswith(f"nanofb {command}: error: ")]
    assert len(errors) == 1 and err[-1] == errors[0] and "Traceback" not in "".join(err), err
    return errors[0]


def _parts(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if ".part" in p.name or p.name.endswith(".lock"))


# ------------------------------------------------------------ killed writers
KILLED = textwrap.dedent("""
    import sys, time
    import xarray as xr
    from nanofb.cli import main
    real = xr.Dataset.to_netcdf
    def slow(self, target, *a, **k):
        real(self, target, *a, **k)
        print("writing", flush=True)
        time.sleep(60)
    xr.Dataset.to_netcdf = slow
    main(sys.argv[1:])
""")


def test_sigkill_during_simulate_o_leaves_a_part_file_that_the_next_run_removes(tmp_path, capsys):
    out = tmp_path / "existing.nc"
    assert main([*SIM, "-o", str(out)]) == 0
    with subprocess.Popen([sys.executable, "-c", KILLED, *SIM, "-o", str(out)], stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE, text=True, env=ENV, cwd=tmp_path) as child:
        try:
            assert child.stdout.readline().strip() == "writing"
            child.send_signal(signal.SIGKILL)
            child.communicate(timeout=60)
        finally:
            if child.poll() is None:
                child.kill()
                child.communicate()
    left = [n for n in _parts(tmp_path) if n.startswith(".existing.nc.") and n.endswith(".part.nc")]
    assert len(left) == 1  # what SIGKILL leaves (up to 24 MB in the issue)
    assert main([*SIM, "-o", str(out)]) == 0
    assert _parts(tmp_path) == []  # the next run on the same target removed it (and its lock)


def test_stale_parts_of_other_targets_are_kept(tmp_path):
    target, other = tmp_path / "a.nc", tmp_path / "b.nc"
    stale = tmp_path / ".a.nc.abcd_123.part.nc"
    foreign = tmp_path / ".b.nc.abcd_123.part.nc"
    for p in (stale, foreign):
        p.write_bytes(b"half")
    _io.atomic_write_bytes(target, b"new")
    assert not stale.exists() and foreign.exists() and target.read_bytes() == b"new"
    assert not other.exists() and not (tmp_path / ".a.nc.lock").exists()


# ------------------------------------------------------------ second writer
HOLDER = textwrap.dedent("""
    import sys
    from nanofb._io import output_lock
    with output_lock(sys.argv[1]):
        print("held", flush=True)
        sys.stdin.read()
""")


def test_a_second_writer_of_the_same_output_is_refused_before_any_work(tmp_path, capsys, monkeypatch):
    out = tmp_path / "run.nc"
    with subprocess.Popen([sys.executable, "-c", HOLDER, str(out)], stdin=subprocess.PIPE,
                          stdout=subprocess.PIPE, text=True, env=ENV) as holder:
        try:
            assert holder.stdout.readline().strip() == "held"
            import nanofb.sim

            monkeypatch.setattr(nanofb.sim, "simulate", lambda *a, **k: pytest.fail("ran despite the lock"))
            assert main([*SIM, "-o", str(out)]) == 2
            line = _one_error_line(capsys, "simulate")
            assert "another process is writing it" in line and str(out) in line
            assert main([*SWEEP, "-o", str(out)]) == 2
            assert "another process is writing it" in _one_error_line(capsys, "sweep")
            with pytest.raises(_io.OutputBusyError):
                with _io.output_lock(out):
                    pass
        finally:
            holder.stdin.close()
            holder.wait(timeout=60)
    monkeypatch.undo()
    assert main([*SIM, "-o", str(out)]) == 0 and out.exists()  # released: the next run writes


def test_atomic_write_waits_for_a_short_write_of_another_process(tmp_path, monkeypatch):
    out = tmp_path / "cell.json"
    with subprocess.Popen([sys.executable, "-c", HOLDER, str(out)], stdin=subprocess.PIPE,
                          stdout=subprocess.PIPE, text=True, env=ENV) as holder:
        assert holder.stdout.readline().strip() == "held"
        monkeypatch.setattr(_io, "LOCK_WAIT_S", 0.3)
        t0 = time.monotonic()
        with pytest.raises(_io.OutputBusyError, match="another process"):
            _io.atomic_write_bytes(out, b"x")
        assert time.monotonic() - t0 >= 0.3
        holder.stdin.close()
        holder.wait(timeout=60)
    _io.atomic_write_bytes(out, b"x")
    assert out.read_bytes() == b"x"


# ------------------------------------------------------------ full disk
def _enospc(path):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def test_full_disk_in_simulate_is_one_line_exit_2_and_the_old_file_stays(tmp_path, capsys, monkeypatch):
    out = tmp_path / "run.nc"
    out.write_bytes(b"old")
    monkeypatch.setattr(_io, "_fsync", _enospc)  # the flush of the new file fails: disk full
    assert main([*SIM, "-o", str(out)]) == 2
    line = _one_error_line(capsys, "simulate")
    assert "no space left on the device" in line and str(out) in line
    assert out.read_bytes() == b"old" and _parts(tmp_path) == []


def test_netcdf_hdf_error_on_a_full_disk_is_named(tmp_path, capsys, monkeypatch):
    out = tmp_path / "run.nc"

    def hdf_error(self, target, *a, **k):
        Path(target).write_bytes(b"\x89HDF")
        raise RuntimeError("NetCDF: HDF error")

    class Full:
        f_blocks, f_bavail, f_frsize = 1000, 0, 4096

    monkeypatch.setattr(xr.Dataset, "to_netcdf", hdf_error)
    monkeypatch.setattr(_io.os, "statvfs", lambda p: Full())
    assert main([*SIM, "-o", str(out)]) == 2
    line = _one_error_line(capsys, "simulate")
    assert "no space left on the device (RuntimeError: NetCDF: HDF error)" in line
    assert not out.exists() and _parts(tmp_path) == []


def test_full_disk_in_sweep_is_one_line_exit_2(tmp_path, capsys, monkeypatch):
    out = tmp_path / "s.nc"
    monkeypatch.setattr(_io, "_fsync", _enospc)
    assert main([*SWEEP, "-o", str(out)]) == 2
    line = _one_error_line(capsys, "sweep")
    assert "no space left on the device" in line and "s.nc.cells" in line


# ------------------------------------------------------------ output paths before any work
@pytest.mark.parametrize("where", ["a folder", "a read-only folder", "cells store is a file"])
def test_sweep_output_refused_before_any_cell(where, tmp_path, capsys, monkeypatch):
    from nanofb.sweep import _sweep

    monkeypatch.setattr(_sweep, "run_cell", lambda *a, **k: pytest.fail("a cell ran"))
    if where == "a folder":
        out, want = str(tmp_path), "is a folder"
    elif where == "a read-only folder":
        out, want = "/sys/kernel/s.nc", "not writable"
    else:
        out, want = str(tmp_path / "s.nc"), "it is a file, not a folder"
        (tmp_path / "s.nc.cells").write_text("")
    assert main([*SWEEP, "-o", out]) == 2
    line = _one_error_line(capsys, "sweep")
    assert line.startswith("nanofb sweep: error: -o:") and want in line and line.count("cannot write") <= 1


# ------------------------------------------------------------ in-range inputs that hit the numerics
def _sim(design, **kw):
    from nanofb.sim import simulate

    return simulate(design, controller="paper", t_end=0.02, n_paths=3, seed=4, progress=False, **kw)


@pytest.mark.parametrize("F_f0", [-800.0, -1e6])
def test_negative_friction_beyond_floats_is_refused_with_the_reason(F_f0, tmp_path, capsys):
    from nanofb import PRESETS, DesignError
    from nanofb.sweep import with_value

    design = with_value(PRESETS["paper-feedback"], "plant.F_f0", F_f0)
    with pytest.raises(DesignError, match="mean friction F_f0 \\+ F_f1 ln\\(v/v_1\\) negative") as err:
        _sim(design)
    assert err.value.key == "plant.F_f0"
    toml = (ROOT / "examples" / "paper-feedback.toml").read_text()
    toml = toml.replace('F_f0 = "10 nN"', f'F_f0 = "{F_f0} nN"')
    (tmp_path / "d.toml").write_text(toml)
    assert main([*SIM[:1], str(tmp_path / "d.toml"), *SIM[2:]]) == 2
    assert "plant.F_f0: F_f0/F_f1" in _one_error_line(capsys, "simulate")


def test_moderately_negative_F_f0_still_runs():
    from nanofb import PRESETS
    from nanofb.sweep import with_value

    res = _sim(with_value(PRESETS["paper-feedback"], "plant.F_f0", -1.0))
    assert res.n_ok == 3


def test_noise_below_the_velocity_rounding_runs_as_the_noise_free_tip():
    """``sqrt_D_xi = 1e-150 nN s^0.5`` (D_xi = 1e-300): the run equals the D_xi = 0 run (the reference)."""
    import numpy as np

    from nanofb import PRESETS
    from nanofb.sweep import with_value

    base = PRESETS["paper-feedback"]
    tiny, none = _sim(with_value(base, "plant.D_xi", 1e-300)), _sim(with_value(base, "plant.D_xi", 0.0))
    assert tiny.n_ok == 3
    np.testing.assert_allclose(tiny.ds["x"].values, none.ds["x"].values, rtol=1e-12, atol=1e-12)


# ------------------------------------------------------------ stdout closed, Ctrl-C while loading
@pytest.mark.parametrize("args", [["check", "preset:paper-feedback"], SIM + ["--paths", "200"]],
                         ids=["check", "simulate"])
def test_stdout_piped_into_head_exits_141_without_a_traceback(args):
    r, w = os.pipe()
    os.close(r)  # the reader has gone (head read its lines and left)
    try:
        proc = subprocess.run([sys.executable, "-m", "nanofb", *args], stdout=w, stderr=subprocess.PIPE,
                              text=True, env=ENV, cwd=ROOT, timeout=300)
    finally:
        os.close(w)
    assert proc.returncode == 141 and proc.stderr.strip() == "", proc.stderr


@pytest.mark.parametrize("delay", [0.8, 1.6, 3.0])
def test_ctrl_c_while_the_libraries_load_prints_no_traceback(delay):
    """SIGINT in the import phase (seconds on a loaded machine) or just after: exit 130, one line."""
    args = ["simulate", "preset:weak-noise", "--t-end", "5", "--paths", "50", "--no-progress"]
    with subprocess.Popen([sys.executable, "-m", "nanofb", *args], stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE, text=True, env=ENV, cwd=ROOT) as proc:
        time.sleep(delay)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "Traceback" not in err, err
    assert err.strip().splitlines()[-1] in ("nanofb: interrupted", "nanofb simulate: interrupted"), err


# ------------------------------------------------------------ JUnit with control characters
@pytest.mark.parametrize("name", ["esc\x1b[31mred", "bell\x07", "nul\x00 and \ufffe"])
def test_junit_with_control_characters_in_the_design_name_is_well_formed(name, tmp_path, capsys):
    import xml.etree.ElementTree as ET

    from nanofb.check._junit import xml_text

    toml = (ROOT / "examples" / "paper-feedback.toml").read_text()
    escaped = "".join(c if c.isprintable() else f"\\u{ord(c):04x}" for c in name)  # TOML's escapes
    toml = toml.replace('name = "paper-feedback"', f'name = "{escaped}"')
    (tmp_path / "d.toml").write_text(toml)
    junit = tmp_path / "j.xml"
    assert main(["check", str(tmp_path / "d.toml"), "--junit", str(junit)]) in (0, 1)
    root = ET.parse(junit).getroot()  # well-formed: parses
    shown = root.get("name")
    assert shown == f"nanofb check {xml_text(name)}" and ("\\x" in shown or "\\u" in shown), shown
    assert xml_text("tab\tnew\nline é 𝜋") == "tab\tnew\nline é 𝜋"


# ------------------------------------------------------------ Dask specs
@pytest.mark.parametrize("spec,problem", [
    ("garbage://foo", "unknown address scheme 'garbage'"),
    ("http://127.0.0.1:8787", "is a web address"),
    ("inproc://x", "inproc:// scheduler lives inside one Python process"),
    ("tcp://", "names no host"),
    (f"local:{(os.cpu_count() or 1) + 1}", "cores; write local:"),
    ("local:999", "starts 999 worker processes"),
])
@pytest.mark.parametrize("command", ["simulate", "sweep"])
def test_bad_scheduler_specs_are_input_errors(spec, problem, command, tmp_path, capsys, monkeypatch):
    import distributed

    def no_cluster(*a, **k):  # on code that accepts a spec (main accepted local:999) start nothing
        raise AssertionError(f"a LocalCluster was started for {spec!r}")

    monkeypatch.setattr(distributed, "LocalCluster", no_cluster)
    args = SIM if command == "simulate" else [*SWEEP, "-o", str(tmp_path / "s.nc")]
    assert main([*args, "--scheduler", spec]) == 2
    line = _one_error_line(capsys, command)
    assert line.startswith(f"nanofb {command}: error: --scheduler:") and problem in line, line


def test_oversubscribing_needs_the_explicit_suffix():
    from nanofb.sim.dask_backend import parse_scheduler

    n = (os.cpu_count() or 1) + 1
    assert parse_scheduler(f"local:{n}:oversubscribe") == ("local", n)
    assert parse_scheduler(f"local:{n - 1}") == ("local", n - 1)
    assert parse_scheduler("tcp://127.0.0.1:8786") == ("address", "tcp://127.0.0.1:8786")


def test_a_scheduler_without_workers_fails_after_the_stated_timeout(tmp_path, capsys, monkeypatch):
    import distributed

    from nanofb.sim import dask_backend as _dask

    monkeypatch.setattr(_dask, "WORKERS_TIMEOUT_S", 1.5)
    with distributed.LocalCluster(n_workers=0, processes=True, dashboard_address=":0",
                                  silence_logs=50) as cluster:
        t0 = time.monotonic()
        assert main([*SIM, "--scheduler", cluster.scheduler_address]) == 2
        took = time.monotonic() - t0
    line = _one_error_line(capsys, "simulate")
    assert "has no workers: none joined within 1.5 s" in line and took < 60
