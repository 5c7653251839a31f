"""The tuning notebook rendered in a real browser: JupyterLab on localhost, headless Chromium.

Runs every cell of ``notebooks/01_gain_tuning.ipynb`` (quick mode) in JupyterLab, then types a new
``k_x`` into the slider's readout as a user would, and checks that the rendered check table and the
figure panels update. It is part of the suite (marker ``browser``). Where Debian's ``chromium``
and ``chromium-driver`` (and JupyterLab) are installed it runs; where they are not it skips with
the install line, so that the README's two quick-start commands pass on a fresh machine; and where
CI requires it (``NANOFB_REQUIRE_BROWSER=1``, which ``.ci/run`` exports after installing the browser)
a missing browser fails the test instead of skipping it.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import pytest

from nanofb import PRESETS

pytestmark = pytest.mark.browser

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "01_gain_tuning.ipynb"


def _rhs(row: list[str]) -> float:
    return float(row[2])


#: Set to 1 (``.ci/run`` does) to make a missing browser a failure instead of a skip.
REQUIRE = "NANOFB_REQUIRE_BROWSER"


def _unavailable() -> str | None:
    """Why the browser test cannot run here (with the install line), or ``None``."""
    try:
        from nanofb._dev.browser import missing_browser
    except ImportError as exc:  # selenium or jupyterlab absent: the dev extra is not installed
        return str(exc)
    return missing_browser()


def _skip_or_fail(problem: str | None) -> None:
    if problem is None:
        return
    if os.environ.get(REQUIRE) == "1":
        pytest.fail(f"browser test cannot run and {REQUIRE}=1 requires it: {problem}")
    pytest.skip(f"browser test skipped: {problem}; set {REQUIRE}=1 to require it (.ci/run does)")


def test_missing_browser_skips_unless_required(monkeypatch):
    monkeypatch.delenv(REQUIRE, raising=False)
    with pytest.raises(pytest.skip.Exception, match=r"apt-get install -y chromium chromium-driver"):
        _skip_or_fail("/usr/bin/chromium not found: install Debian's browser with "
                      "`apt-get install -y chromium chromium-driver` (.ci/run does)")
    monkeypatch.setenv(REQUIRE, "1")
    with pytest.raises(pytest.fail.Exception, match=f"{REQUIRE}=1 requires it"):
        _skip_or_fail("/usr/bin/chromium not found")
    _skip_or_fail(None)  # available: neither


def test_tuning_notebook_updates_in_the_browser(tmp_path):
    _skip_or_fail(_unavailable())
    from nanofb._dev.browser import LabSession
    with LabSession(NOTEBOOK, quick=True, timeout=90) as lab:
        lab.open_and_run_all()
        assert lab.errors() == []
        row = lab.wait("the check table", lambda: lab.check_row("kI_nominal"))
        assert row[0] == "kI_nominal" and row[3] == "N/(m*s)" and "Eq. (15)" in row[-1]
        # the notebook itself moves k_x to 50 N/m: the nominal bound F_f1 (k_c + k_x)/(m v*)
        p, v = PRESETS["paper-uncertain"].plant, PRESETS["paper-uncertain"].motion.v_star
        bound = lambda k_x: p.F_f1 * (p.k_c + k_x) / (p.m * v)  # noqa: E731
        assert math.isclose(_rhs(row), bound(50.0), rel_tol=5e-3)
        images = lab.image_sources()
        assert len(images) >= 3 and all(src.startswith("blob:") for src in images[:2])

        lab.set_slider("k_x", 120)
        new_row = lab.wait("the table to follow the slider", lambda: (r := lab.check_row("kI_nominal"))
                           and r != row and r)
        assert math.isclose(_rhs(new_row), bound(120.0), rel_tol=5e-3)
        # both the region and the pole map are redrawn (they may arrive one after the other)
        new_images = lab.wait("the figures to be redrawn",
                              lambda: (i := lab.image_sources())[0] != images[0] and i[1] != images[1] and i)
        assert new_images[0] != images[0] and new_images[1] != images[1]
        assert lab.errors() == []
        shot = lab.screenshot(tmp_path / "tuning.png")
        assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        if os.environ.get("NANOFB_UPDATE_SCREENSHOT") == "1":  # python -m nanofb._dev browser-screenshot
            lab.screenshot(Path(__file__).resolve().parents[1] / "docs" / "img" / "tuning.png")
