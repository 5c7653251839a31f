"""Sensor noise as a datasheet gives it: ``force_noise_asd`` / ``deflection_noise_asd`` (one-sided
densities), ``D_eta = ASD**2/2``, against the closed form and a periodogram of the simulated
measurement noise."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.signal import welch

from nanofb import PRESETS, loads_design
from nanofb._design_file import design_to_toml
from nanofb.cli import main
from nanofb.sim import simulate

BASE = replace(PRESETS["weak-noise-quiet"], controller=replace(
    PRESETS["weak-noise-quiet"].controller, estimator="direct", k_x=100.0, k_I=10100.0, Ts=1e-5))


def _with(line: str, *, keep_D_eta: bool = False) -> str:
    lines = [ln for ln in design_to_toml(BASE).splitlines() if keep_D_eta or not ln.startswith("D_eta")]
    i = lines.index("[plant]")
    return "\n".join(lines[:i + 1] + [line] + lines[i + 1:]) + "\n"


def test_the_datasheet_densities_convert_by_the_stated_convention():
    # 0.14 pN/Hz**0.5 one-sided force noise: D_eta = (1.4e-4 nN)**2 s / 2 = 9.8e-9 nN**2 s (issue 20: ~1e-8)
    assert loads_design(_with('force_noise_asd = "0.14 pN/Hz**0.5"')).plant.D_eta == pytest.approx(9.8e-9)
    # 100 fm/Hz**0.5 of deflection through k_c = 1 N/m is 100 fN/Hz**0.5 of force: D_eta = 5e-9
    assert loads_design(_with('deflection_noise_asd = "100 fm/Hz**0.5"')).plant.D_eta == pytest.approx(5e-9)
    stiff = design_to_toml(replace(BASE, plant=replace(BASE.plant, k_c=2.0))).replace(
        'D_eta = "1e-12 nN**2*s"', 'deflection_noise_asd = "100 fm/Hz**0.5"')
    assert loads_design(stiff).plant.D_eta == pytest.approx(2e-8)  # (2 N/m x 100 fm)**2/2


def test_a_periodogram_of_the_simulated_measurement_noise_has_the_datasheet_level():
    """The direct estimate is xhat_k = u_{k-1} - F_m,k/k_c, so k_c (x - xhat) is the measurement noise
    eta_k (noise-free tip, D_xi = 0); its one-sided Welch density above 2 kHz is ASD**2 (seed 3)."""
    d = loads_design(_with('deflection_noise_asd = "1 fm/Hz**0.5"'))
    d = replace(d, plant=replace(d.plant, D_xi=0.0))
    Ts = d.controller.sample_period
    res = simulate(d, t_end=0.05, n_paths=2, seed=3, progress=False, save_every=Ts)
    assert res.n_ok == 2
    eta = d.plant.k_c * (res.ds["x"].values - res.ds["xhat"].values)[:, 1:]
    f, psd = welch(eta, fs=1.0 / Ts, nperseg=1024, axis=-1)
    asd_sq = (d.plant.k_c * 1e-6) ** 2  # (1 fm/Hz**0.5 = 1e-6 nm s**0.5, as force)**2
    assert float(np.mean(psd[:, f > 2e3])) == pytest.approx(asd_sq, rel=0.05)


@pytest.mark.parametrize("line, keep, words", [
    ('force_noise_asd = "0.1 pN/Hz**0.5"', True, "not both"),
    ('force_noise_asd = "-0.1 pN/Hz**0.5"', False, "plant.force_noise_asd"),
    ('deflection_noise_asd = "1 pN/Hz**0.5"', False, "plant.deflection_noise_asd"),
])
def test_bad_density_is_one_line_and_exit_2(tmp_path, capsys, line, keep, words):
    bad = tmp_path / "bad.toml"
    bad.write_text(_with(line, keep_D_eta=keep), encoding="utf-8")
    assert main(["check", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err and "Traceback" not in err


def test_check_prints_the_density(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text(_with('deflection_noise_asd = "100 fm/Hz**0.5"'), encoding="utf-8")
    main(["check", str(f)])
    assert "one-sided sensor noise density of 0.1 pN/Hz**0.5, or 100 fm/Hz**0.5" in capsys.readouterr().out
