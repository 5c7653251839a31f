"""One gate: ``check_design``, ``assert_design_ok`` and ``nanofb check`` judge the same rows.

Issue 21: the Python API evaluated only the continuous conditions while ``nanofb check`` added the
sampled ones, so a design could pass ``assert_design_ok`` and fail the CLI. Here every preset and
every ``examples/*.toml`` goes through both, and the rows (names, both sides, verdicts, sources)
must be identical; the sampled rows must be those of the analysis layer's own
:func:`nanofb.analysis.sampled_loop`.
"""

from __future__ import annotations

import json
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from nanofb import PRESETS, assert_design_ok
from nanofb._design_file import dump_design
from nanofb._inputs import resolve_design
from nanofb.analysis import sampled_loop
from nanofb.check import CheckResult, _check, check_design
from nanofb.cli import main

ROOT = Path(__file__).resolve().parents[1]
SOURCES = [f"preset:{name}" for name in PRESETS] + sorted(
    str(p.relative_to(ROOT)) for p in (ROOT / "examples").glob("*.toml")
)


@pytest.mark.parametrize("source", SOURCES)
def test_python_and_cli_judge_identical_rows(source: str, capsys: pytest.CaptureFixture[str],
                                             tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(ROOT)
    seen = []  # the result assert_design_ok judged (one evaluation serves both checks)

    def spy(*args: object, **kwargs: object) -> CheckResult:
        seen.append(check_design(*args, **kwargs))
        return seen[-1]

    monkeypatch.setattr(_check, "check_design", spy)
    try:
        assert_design_ok(source)
        passed = True
    except AssertionError as err:
        passed, message = False, str(err)
    (py,) = seen
    assert py.all_passed == passed
    if not passed:
        assert f"fails {len(py.failed)} condition(s)" in message
        named = [line.split(":")[0].strip() for line in message.splitlines()[1:]]
        assert named == [c.name for c in py.failed]
    junit = tmp_path / "check.xml"
    status = main(["check", source, "--json", "--junit", str(junit)])
    cli = json.loads(capsys.readouterr().out)
    assert cli == json.loads(py.to_json())
    assert status == (0 if passed else 1)
    cases = ET.parse(junit).getroot().iter("testcase")
    failed = {c.get("name"): c.find("failure") is not None for c in cases}
    assert failed == {c.name: not c.passed for c in py.conditions}


def test_sampled_rows_are_the_analysis_of_the_sampled_loop() -> None:
    for name in ("paper-feedback", "weak-noise"):
        design = PRESETS[name]
        c = design.controller
        ref = sampled_loop(design, estimator=c.estimator, feedforward=c.feedforward, n_phases=8,
                           periodic=False, covariance=False, **c.estimator_params())
        row = check_design(design)["sampled_loop_stable"]
        assert row.lhs == pytest.approx(ref.spectral_radius, rel=1e-12)
        assert row.passed == ref.stable


def test_integral_gain_past_the_sampled_limit_fails_everywhere(tmp_path: Path) -> None:
    """weak-noise-quiet-design at k_I = 1e8 N/(m*s): stable in continuous time, unstable sampled."""
    base = resolve_design(str(ROOT / "examples" / "weak-noise-quiet-design.toml"))
    assert check_design(base).all_passed
    design = base.with_gains(k_I=1e8)
    continuous = check_design(design, sampled=False)
    assert continuous.all_passed  # the gate that missed it
    c = design.controller
    ref = sampled_loop(design, estimator=c.estimator, feedforward=c.feedforward, n_phases=8,
                       periodic=False, covariance=False, **c.estimator_params())
    assert ref.spectral_radius > 1.0
    with pytest.raises(AssertionError, match=r"sampled_loop_stable: 1\.00\d+ < 1 does not hold"):
        assert_design_ok(design)
    path = tmp_path / "fast-integrator.toml"
    dump_design(design, path)
    with pytest.raises(AssertionError, match="sampled_loop_stable"):
        assert_design_ok(str(path))
    run = subprocess.run([sys.executable, "-m", "nanofb", "check", str(path), "--json"], cwd=ROOT,
                         capture_output=True, text=True, timeout=300, check=False)
    assert run.returncode == 1, run.stderr
    rows = {r["name"]: r for r in json.loads(run.stdout)["conditions"]}
    assert rows["sampled_loop_stable"]["passed"] is False
    assert rows["sampled_loop_stable"]["lhs"] == pytest.approx(ref.spectral_radius, rel=1e-12)


def test_check_plot_keeps_the_row_names_inside_the_figure() -> None:
    import matplotlib

    matplotlib.use("Agg")
    result = check_design(PRESETS["paper-uncertain"])
    h = result.plot()
    fig = h.figure
    fig.canvas.draw()
    box = fig.bbox
    labels = [t for t in h.axes.get_yticklabels() if t.get_text()]
    assert [t.get_text() for t in labels] == list(result.names())
    for t in labels:
        ext = t.get_window_extent()
        assert ext.x0 >= box.x0 - 0.5 and ext.x1 <= box.x1 + 0.5, t.get_text()
    import matplotlib.pyplot as plt

    plt.close(fig)
