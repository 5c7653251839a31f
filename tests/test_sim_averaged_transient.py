"""The noise-averaged step must not average a deterministic transient (issue 15).

Stick-slip plant at weak noise (``D_xi = 1e-10 nN^2 s``, the ``noise-averaged`` regime): after a slip
the tip rings down in its new lattice well at ~1e5 nm/s, far outside the velocity law ``p(v | F)``
(spread ~0.1 nm/s). Before the thermalization test in ``_steps.step_inertial_exp`` a non-stiff
step of that ring-down could be replaced by the averaged step, and where the tip came to rest
jumped by up to 7e-3 nm (3 % of ``a``) at base steps ``1.6e-6 .. 6e-6 s`` (docs/benchmarks.md,
"Noise range"). The landing must now converge under step halving on one Brownian path.
"""

from dataclasses import replace

import numpy as np
import pytest

from nanofb import PRESETS, Initial
from nanofb.sim import simulate
from nanofb.sim._step_choice import choose_step, operating_force

TS, T, P = 1e-3, 0.25, 4


@pytest.fixture(scope="module")
def runs():
    d = PRESETS["paper-open-loop-stickslip"]
    d = replace(d, plant=replace(d.plant, D_xi=1e-10))
    d = replace(d, initial=Initial(x0=-operating_force(d) / d.plant.k_c))
    assert choose_step(d, TS).regime == "noise-averaged"
    kw = dict(controller="open-loop", t_end=T, n_paths=P, seed=3, Ts=TS, brownian_dt=TS / 10, progress=False)
    return d, {k: simulate(d, dt=TS / k, **kw) for k in (160, 640, 2560)}


def test_every_path_slips(runs):
    d, rs = runs
    e = rs[2560].ds.x.values  # tracking error x - v* t
    assert np.all(np.max(np.diff(e, axis=1), axis=1) > d.plant.a / 2)  # one slip forward per path at least


@pytest.mark.parametrize("k", [160, 640])
def test_landing_converges_under_halving(runs, k):
    # after the slip the tip rests where the ring-down ends; against the 2560-step reference the
    # landing must be far inside the 1e-3 - 7e-3 nm the averaged ring-down gave: 1e-4 a
    d, rs = runs
    ref, r = rs[2560], rs[k]
    assert ref.success and r.success
    err = np.abs(r.ds.x.values[:, -1] - ref.ds.x.values[:, -1])
    assert err.max() < 1e-4 * d.plant.a, err

