"""Unit tests of the report helpers: printed-precision verdicts, stick-slip criterion, box corners."""

import numpy as np
import pytest
import xarray as xr

from nanofb import PRESETS
from nanofb.report import printed_match
from nanofb.sim import SimResult
from nanofb.validate import RunSettings, box_corners, output_interval, stick_slip


def test_printed_match_uses_the_printed_precision():
    assert printed_match(0.0504, 0.05)
    assert printed_match(0.0549, 0.05)
    assert not printed_match(0.056, 0.05)
    assert printed_match(0.384, 0.38)
    assert not printed_match(17320.5, 0.38)


def _result(x: np.ndarray, t: np.ndarray) -> SimResult:
    n = x.shape[0]
    ds = xr.Dataset(
        {
            "x": (("path", "time"), x),
            "F_p": (("path", "time"), np.zeros_like(x)),
            "status_code": (("path",), np.zeros(n, dtype=np.int64)),
        },
        coords={"path": np.arange(n), "time": t},
    )
    return SimResult(ds)


def test_stick_slip_criterion_on_synthetic_paths():
    d = PRESETS["paper-feedback"]
    a, v = d.plant.a, d.motion.v_star
    t = np.arange(0.0, 2.0, 1e-3)
    smooth = v * t + 0.01 * np.sin(2 * np.pi * v * t / a)
    # stick-slip: the tip waits, then jumps one lattice site within 1 ms
    stairs = a * np.floor(v * t / a)
    r_smooth = stick_slip(_result(np.vstack([smooth, smooth]), t), d)
    r_stairs = stick_slip(_result(np.vstack([stairs, stairs]), t), d)
    # |d/dt of the ripple| <= 0.01 * 2 pi v*/a, so v_w/v* <= 1 + 0.02 pi/a
    assert not r_smooth.present and 1.0 <= r_smooth.index <= 1 + 0.02 * np.pi / a + 1e-9
    # a jump of a within the quarter-period window w = a/(4 v*) gives v_w = a/w = 4 v*
    assert r_stairs.present and r_stairs.index == pytest.approx(4.0, rel=0.05)
    assert r_stairs.stuck_fraction > 0.5


def test_box_corners_are_signed_vertices():
    d = PRESETS["paper-uncertain"]
    corners = box_corners(d, max_corners=64)
    nonzero = [k for k, v in d.uncertainty.__dict__.items() if v != 0]
    assert len(corners) == 2 ** len(nonzero)
    for c in corners:
        for k in nonzero:
            assert abs(getattr(c.uncertainty, k)) == pytest.approx(abs(getattr(d.uncertainty, k)))
    assert len(box_corners(d, max_corners=8)) == 8
    # the subset varies every offset at both signs, and every pair in all four combinations
    def signs(n: int) -> np.ndarray:
        corners = box_corners(d, max_corners=n)
        return np.array([[np.sign(getattr(c.uncertainty, k)) for k in nonzero] for c in corners])

    eight = signs(8)
    assert len({tuple(r) for r in eight}) == 8
    assert (eight.sum(axis=0) == 0).all()
    for i in range(len(nonzero)):
        for j in range(i + 1, len(nonzero)):
            assert len({(a, b) for a, b in eight[:, [i, j]]}) == 4
    assert (eight[0] == 1).all()
    assert (signs(9)[8] == -1).all()  # then the fold-overs, starting at the all-minus diagonal
    assert box_corners(d.nominal()) == []


def test_output_interval_is_a_multiple_of_the_controller_period():
    d = PRESETS["paper-feedback"]
    Ts = d.controller.T / 100
    for t_end in (1.0, 20.0):  # longer runs trade resolution for memory (t_end/20000 floor)
        dt = output_interval(d, t_end)
        assert dt / Ts == pytest.approx(round(dt / Ts))
        assert dt <= d.plant.a / (4 * d.motion.v_star) / 4  # resolves the stick-slip window


def test_run_settings_reject_bad_values():
    from nanofb import DesignError

    # the library names its keyword arguments (the CLI maps them to --paths, --seed)
    with pytest.raises(DesignError, match="^n_paths: "):
        RunSettings(n_paths=1)
    with pytest.raises(DesignError, match="^seed: "):
        RunSettings(seed=-1)
