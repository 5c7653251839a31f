"""The closed-form k_c calibration limit against the simulator: where the simulated loop breaks.

Break criterion (cheaper than the full spec, documented in docs/conditions.md#calibration-limits):
at either corner ``Dk_c = +-|Dk_c|`` of the box, a path diverges (stopped at ``|x - v* t| > 1 nm``
or ``|v| > 1e5 nm/s``) or slips: its velocity averaged over a fortieth of the lattice period
(second half of the run) exceeds ``10 v*``. That is the event the closed form predicts (the tip
loses its stiffness and jumps). The spec's stick-slip index (a quarter period, ``2 v*``) is softer:
on a stiff loop without feed-forward it trips at about 0.6 of the limit (``v/v* = K/(K - K')`` on the
quasi-static orbit passes 2 when the effective lattice stiffness ``K'`` passes half the loop's). The
mean error is left out: the offset ``|delta| F(v*)`` has its own closed form
(``calibration_offset``). Two paths, seed 0, 2.4 lattice periods, the ``direct`` estimator (the
estimate ``u_{k-1} - F_m/k_c`` the derivation assumes). The loop must survive ``|Dk_c|`` at
``1/1.5`` of the limit and break at ``1.5`` times it: the break lies within a factor 1.5.

Not covered: a stiff loop without feed-forward (estimator-loop limit ``k_c/(k_x + k_I Ts/2)``)
breaks in the simulation at 0.57-0.77 of it, at engagement: the first estimate carries the whole
offset ``-delta F`` as a step that ``k_x`` turns into a force kick and a slip within 6 samples
(docs/conditions.md#calibration-limits); the sliding orbit itself is stable up to the limit.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from nanofb import PRESETS
from nanofb._params import Design, Uncertainty
from nanofb.sim import StepControl, simulate
from nanofb.symbolic import calibration_limits

#: A path slips when its velocity over a fortieth of the lattice period exceeds this multiple of v*.
SLIP_SPEED = 10.0
_STEP = StepControl(x_max=1.0, v_max=1e5)  # stop a diverged path at once (cost: seconds, not minutes)


def _plant(feedforward: bool, F_f2: float) -> Design:
    d = PRESETS["weak-noise-quiet"]
    return replace(d, plant=replace(d.plant, F_f2=F_f2),
                   controller=replace(d.controller, estimator="direct", feedforward=feedforward,
                                      k_x=100.0, k_I=100.0 * (d.plant.k_c + 100.0), Ts=1e-5))


#: (design, the limit that binds): the quiet plant with its feed-forward (lattice 377 N/m through a
#: 1 N/m spring: the loop stiffness on the biased estimate), and a third of its lattice (126 N/m),
#: where the offset's turn of the feed-forward phase binds first.
PLANTS = {"stiffness": (_plant(True, 15.0), "stiffness"),
          "feedforward_phase": (_plant(True, 5.0), "feedforward_phase")}


def breaks(design: Design, Dk_c: float, *, t_end: float = 0.2) -> bool:
    """The break criterion of the module docstring at both corners ``+-Dk_c``."""
    for sign in (1.0, -1.0):
        d = replace(design, uncertainty=Uncertainty(Dk_c=sign * Dk_c))
        res = simulate(d, t_end=t_end, n_paths=2, seed=0, progress=False, step=_STEP)
        if res.n_ok < 2:
            return True
        t, x = res.ds["time"].values, res.ds["x"].values
        v_star, w = d.motion.v_star, d.true_plant().a / (40.0 * d.motion.v_star)
        grid = np.arange(t[-1] / 2, t[-1] - w, w / 4)
        slip = max(float(np.max(np.interp(grid + w, t, xx) - np.interp(grid, t, xx))) / (w * v_star)
                   for xx in x)
        if slip > SLIP_SPEED:
            return True
    return False


@pytest.mark.parametrize("name", sorted(PLANTS))
def test_the_simulated_loop_breaks_within_a_factor_1_5_of_the_closed_form(name):
    design, binding = PLANTS[name]
    lim = calibration_limits(design.values(), feedforward=design.controller.feedforward, travel=5.0)
    assert lim.kc_binding == binding
    k_c = design.plant.k_c
    assert not breaks(design, lim.kc_rel * k_c / 1.5)
    assert breaks(design, lim.kc_rel * k_c * 1.5)
