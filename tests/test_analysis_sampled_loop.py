"""The sampled-loop analysis against the implementations, the continuous limit and the simulator.

* the assembled one-sample map reproduces the Python controllers (the simulator's estimator and law
  objects) run on the exact sampled plant, sample by sample;
* ``dlyap`` against an independent Smith doubling sum; the Kalman loop's estimation error equals the
  Riccati solution (separation);
* the sampled boundary in ``(k_x, k_I)`` tends to the continuous one, ``k_I = F_f1 (k_c+k_x)/(m v*)``,
  at a measured order 1 in ``Ts``;
* the discrete covariance against long weak-noise simulations of each realization (3 standard errors);
* a sampled instability (continuous analysis: stable) reproduced by the simulator at the predicted rate.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from nanofb import PRESETS
from nanofb.analysis import lattice_orbit, sampled_loop, sampled_region
from nanofb.analysis._sampled_region import sampled_radius
from nanofb.estimators import (
    Direct,
    FeedbackLaw,
    Ideal,
    Kalman,
    PaperWindow,
    dlyap_balanced,
    estimator_choice,
    frozen_maps,
    sample_tip,
)
from nanofb.sim import CONTROLLERS, Measurement, controller_factory, simulate

WEAK = PRESETS["weak-noise"]
FAST = PRESETS["weak-noise-fast"]
#: no lattice, loop poles near a double root at -31 1/s (short correlation times); exactly linear with
#: friction="linear"
LINEAR = replace(WEAK, plant=replace(WEAK.plant, F_f2=0.0)).with_gains(k_x=20.0, k_I=330.0, T=2e-3)
CASES = [
    ("ideal", {}),
    ("direct", {}),
    ("direct", {"tau": 2e-3}),
    ("kalman", {}),
    ("kalman", {"D_xi": 1e-6}),
    ("paper", {}),
]


def _run_exact_plant(design, name, options, Ts, n_samples, de0):
    """The registered controller (2 paths) on the exact sampled linear plant; path 1 starts de0 off."""
    p, vs = design.plant, design.motion.v_star
    ctrl = CONTROLLERS[name].python(design, Ts=Ts, n_paths=2, **options)
    c = p.F_f1 / vs
    F_mean = p.F_f0 + p.F_f1 * math.log(vs / p.v_1)
    st = sample_tip(m=p.m, c=c, K=p.k_c, D_xi=0.0, Ts=Ts)
    x = np.array([0.0, 0.0])
    u = np.asarray(ctrl.start(x.copy()), dtype=float)
    z = np.zeros((2, 2))  # (e, w) per path; path 1 perturbed after the controller started
    z[0, 1] = de0
    es, us = [], []
    for k in range(n_samples):
        xs = vs * k * Ts
        f0 = p.k_c * (u - xs) - F_mean  # held force on the reference, minus the friction at v*
        nxt = st.Phi @ np.vstack([z, np.zeros(2)]) + np.outer(st.Gamma, f0) + np.outer(st.Ramp, -p.k_c * vs)
        z = nxt[:2]
        xbar = xs + 0.5 * vs * Ts + nxt[2] / Ts
        x = vs * (k + 1) * Ts + z[0]
        u = np.asarray(
            ctrl.sample(Measurement(k + 1, (k + 1) * Ts, p.k_c * (u - xbar), x.copy())), dtype=float
        )
        es.append(z[0, 1] - z[0, 0])
        us.append(u[1] - u[0])
    return np.array(es), np.array(us)


@pytest.mark.parametrize("name, options", CASES)
def test_map_reproduces_the_python_controllers(name, options):
    d = LINEAR
    Ts, n, de0 = 1e-4, 400, 1e-2
    de, du = _run_exact_plant(d, name, options, Ts, n, de0)
    maps, _ = frozen_maps(d, estimator_choice(name, **options), FeedbackLaw(), Ts, np.zeros(1))
    M = maps.M[0]
    X = np.zeros(M.shape[0])
    X[0] = de0
    pred_e, pred_u = [], []
    for _ in range(n):
        X = M @ X
        pred_e.append(X[0])
        pred_u.append(X[-1])
    np.testing.assert_allclose(de, pred_e, rtol=0, atol=1e-9 * de0)
    # u is ~10 nm: its differences carry rounding of ~1e-15 nm
    np.testing.assert_allclose(du, pred_u, rtol=0, atol=1e-9 * np.abs(pred_u).max() + 1e-13)


def test_dlyap_against_smith_doubling():
    maps, _ = frozen_maps(LINEAR, Kalman(), FeedbackLaw(), 1e-4, np.zeros(1))
    M, V = maps.M[0], maps.N[0] @ maps.W[0] @ maps.N[0].T
    P, Mk = V.copy(), M.copy()
    for _ in range(40):  # P = sum_j M^j V M^jT, doubled
        P, Mk = P + Mk @ P @ Mk.T, Mk @ Mk
    Pd = dlyap_balanced(M, V)
    np.testing.assert_allclose(Pd[0, 0], P[0, 0], rtol=1e-8)
    np.testing.assert_allclose(np.diag(Pd), np.diag(P), rtol=1e-6, atol=1e-12 * np.abs(np.diag(P)).max())


def test_kalman_loop_estimation_error_is_the_riccati_solution():
    """With the filter's own model (no lattice), the closed-loop error of xhat is the designed P_post."""
    d = LINEAR
    for Ts in (1e-4, 1e-3):
        r = sampled_loop(d, estimator="kalman", Ts=Ts)
        post = Kalman().coefficients(d, Ts=Ts).P_post[0, 0]
        assert r.sigma_estimate == pytest.approx(math.sqrt(post), rel=1e-6)


@pytest.mark.parametrize("name", ["ideal", "direct"])
def test_sampled_boundary_tends_to_the_continuous_one(name):
    """``k_I*(Ts) -> F_f1 (k_c + k_x)/(m v*)`` at order 1 (paper lattice, feed-forward on, k_x = 5 N/m)."""
    d = WEAK
    p = d.plant
    exact = p.F_f1 * (p.k_c + d.controller.k_x) / (p.m * d.motion.v_star)
    choice = estimator_choice(name)
    errors = []
    steps = np.array([1.6e-11, 8e-12, 4e-12, 2e-12])
    for Ts in steps:
        lo, hi = 0.5 * exact, 1.5 * exact
        for _ in range(45):
            mid = 0.5 * (lo + hi)
            r, _ = sampled_radius(d, choice, True, {"k_I": np.array([mid])}, Ts=float(Ts), n_phases=4)
            lo, hi = (mid, hi) if r[0] < 1.0 else (lo, mid)
        errors.append(abs(mid / exact - 1.0))
    slope = np.polyfit(np.log(steps), np.log(errors), 1)[0]
    assert abs(slope - 1.0) < 0.1 and errors[-1] < 0.02


def test_continuous_region_beside_the_sampled_one():
    r = sampled_region(
        WEAK,
        estimator="ideal",
        k_x=np.geomspace(1.0, 1e4, 12),
        Ts=np.geomspace(1e-6, 1e-2, 10),
        n_phases=4,
        refine=False,
    )
    assert r.continuous_stable.all()  # k_I = 1 is far below the continuous bound at every k_x
    assert not r.stable.all() and r.stable[0].all()  # sampling limits k_x * Ts; Ts = 1e-6 is fine
    # monotone in Ts: once unstable at some Ts, unstable at every larger Ts (same k_x)
    assert np.all(np.diff(r.stable.astype(int), axis=0) <= 0)
    h = r.plot()
    assert "sampled-fill" in h.lines and "continuous-fill" in h.lines


def test_lattice_orbit_is_the_noise_free_mean_path():
    d = replace(FAST, plant=replace(FAST.plant, D_xi=0.0, D_eta=0.0)).with_gains(k_x=1000.0, k_I=1000.0)
    res = simulate(
        d,
        controller=controller_factory("ideal", feedforward=False),
        t_end=0.5,
        n_paths=1,
        progress=False,
        save_every=1e-3,
    )
    t = res.ds.time.values
    e = (res.ds.x - res.ds.x_star).values[0]
    off, _, ok = lattice_orbit(d, False, 2 * np.pi * d.motion.v_star * t / d.plant.a)
    late = t > 0.25
    assert ok and np.abs(e[late] - off[late]).max() < 0.05 * np.abs(off).max()


def _compare(design, name, options, *, feedforward=True, t_end, window, n_paths, seed, friction="smooth"):
    r = sampled_loop(design, estimator=name, feedforward=feedforward, **options)
    res = simulate(
        design,
        controller=controller_factory(name, feedforward=feedforward, **options),
        t_end=t_end,
        n_paths=n_paths,
        seed=seed,
        progress=False,
        friction=friction,
        save_every=10 * design.controller.sample_period,
    )
    assert res.status_counts() == {"ok": n_paths}
    st = res.stationary(window)
    return r.sigma_x**2, st["var_x_nm2"], st["var_x_se_nm2"], r


@pytest.mark.parametrize("name, options", CASES)
def test_discrete_covariance_matches_simulation_linear_plant(name, options):
    """No lattice, the paper's friction linearized (exactly linear loop), weak thermal noise, D_eta = 1e-4."""
    d = replace(LINEAR, controller=replace(LINEAR.controller, Ts=1e-4))
    pred, var, se, _ = _compare(
        d, name, options, t_end=2.0, window=(0.5, 2.0), n_paths=32, seed=21, friction="linear"
    )
    assert abs(var - pred) < 3.0 * se


@pytest.mark.parametrize(
    "name, feedforward, gains",
    [("kalman", True, {}), ("direct", True, {}), ("kalman", False, {"k_x": 1000.0, "k_I": 1000.0})],
)
def test_discrete_covariance_matches_simulation_with_the_lattice(name, feedforward, gains):
    """``weak-noise-fast`` (paper lattice, smooth friction), D_eta = 1e-12 nN^2 s: the loop is linear."""
    d = replace(FAST, plant=replace(FAST.plant, D_eta=1e-12)).with_gains(**gains)
    pred, var, se, r = _compare(
        d, name, {}, feedforward=feedforward, t_end=1.0, window=(0.3, 1.0), n_paths=8, seed=31
    )
    assert r.stable and r.sigma_v < 0.5 * d.motion.v_star  # linear friction range: the comparison is fair
    assert abs(var - pred) < 3.0 * se


def test_sampled_instability_reproduced_by_the_simulator():
    """No noise, no lattice, k_x = 800 N/m at Ts = 1 ms: continuous analysis stable, the sampled map has a
    real eigenvalue near -1.4; the simulated error alternates in sign and grows by |z| per sample."""
    d = replace(
        WEAK, plant=replace(WEAK.plant, F_f2=0.0, D_xi=0.0, D_eta=0.0), initial=replace(WEAK.initial, x0=1e-6)
    ).with_gains(k_x=800.0)
    r = sampled_loop(d, estimator="ideal", covariance=False)
    assert r.continuous_stable and not r.stable
    z = r.eigenvalues[np.argmax(np.abs(r.eigenvalues))]
    assert abs(z.imag) < 1e-12 and z.real < -1.0
    res = simulate(
        d, controller="ideal", t_end=0.05, n_paths=1, progress=False, save_every=1e-3, friction="linear"
    )
    e = (res.ds.x - res.ds.x_star).values[0]
    ratio = e[36:51] / e[35:50]  # after the other modes' transient (the next eigenvalue is -0.9): 1e-6 left
    np.testing.assert_allclose(ratio, z.real, rtol=1e-4)
    assert abs(e[-1]) > 1e5 * abs(e[5])  # the loop the continuous analysis calls stable diverges


def test_result_summary_and_plot():
    r = sampled_loop(FAST, estimator="direct", n_phases=8)
    info = r.to_dict()
    assert info["stable"] is True and info["continuous_stable"] is True
    assert r.worst_phase == pytest.approx(math.pi) and r.period_samples == 5000 and r.period_exact
    assert r.sigma_v > 100 * FAST.motion.v_star  # D_eta = 1e-4: far outside the linear friction range
    h = r.plot()
    assert {"radius", "eigenvalues", "periodic"} <= set(h.lines)
    p = FAST.plant  # the held command misses (2 pi F_f2/a + k_c) v* Ts of force within a sample
    missed = (2 * math.pi * p.F_f2 / p.a + p.k_c) * FAST.motion.v_star * 5e-5
    assert r.hold_ratio == pytest.approx(missed / p.F_f1)
    assert any("sigma_v/v*" in n for n in r.notes) and not any("within a sample" in n for n in r.notes)
    slow = sampled_loop(WEAK, estimator="ideal", n_phases=4, covariance=False)  # Ts = 1 ms: ratio 1.13
    assert slow.stable and slow.hold_ratio > 1 and any("within a sample" in n for n in slow.notes)
    soft = sampled_loop(FAST, estimator="ideal", feedforward=False, n_phases=4, covariance=False)
    assert not soft.continuous_stable and not soft.stable and soft.notes


def test_paper_estimator_rule_and_unknown_options():
    r = sampled_loop(LINEAR, estimator="paper", Ts=1e-4, covariance=False)
    assert r.stable and r.loop_unique.all()
    with pytest.raises(TypeError):
        sampled_loop(LINEAR, estimator="direct", bogus=1.0)
    with pytest.raises(ValueError):
        sampled_region(LINEAR, estimator="ideal", k_x=np.linspace(1, 2, 3))
    assert isinstance(estimator_choice(PaperWindow(rule="zoh")), PaperWindow)
    assert (
        Ideal().linear_model(LINEAR, Ts=1e-3).n_states == 0
        and Direct().linear_model(LINEAR, Ts=1e-3).D[0, 0] == 1
    )
