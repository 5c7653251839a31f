"""Controllers inside the kernel: compiled built-ins against their Python references, independence
of path count, chunking, blocks and threads, a user compiled controller end to end, bad registrations.

Bound: **bit for bit.** Each compiled built-in performs the same floating-point operations in the
same order as its Python reference (``nanofb/sim/_controllers.py``): the window filter's O(1)
update, its exact re-summation (both sum ``j = 0 .. N-1`` per path, in order), the loop equation's
right side, the closed-form root count, and the root search (the same njit function
``nearest_root``), the law, numpy's elementwise operations being IEEE operations like the kernel's
(numba without fastmath: no contraction into FMA). So the comparisons below are exact, even at
the paper's noise where paths are chaotic and any rounding difference would grow to nanometres
within ~0.1 s (that is what the BLAS re-summation did, issue 14). The horizons include several
window re-summations (every ``T = 0.1 s``). One documented difference: after a path fails, the
Python controller keeps being called on its frozen state, the compiled one stops, so the loop
diagnostics of failed paths are compared only up to that point (the test checks ok paths).
The same bound holds for the causal estimators ``direct`` and ``kalman`` (``_kestimators.py``
against ``_estimators_py.py``; the reference sums ``Phi z`` in order, elementwise, as the kernel).
"""

import math
from dataclasses import replace

import numba
import numpy as np
import pytest
from numba import njit

from nanofb import PRESETS, DesignError
from nanofb.sim import (
    CONTROLLERS,
    N_LAW_P,
    N_LAW_S,
    CompiledController,
    Estimator,
    _closed_loop,
    _ensemble,
    law_control,
    law_params,
    law_start,
    register_controller,
    simulate,
)
from nanofb.sim._loop import nearest_roots

PN = PRESETS["paper-feedback"]
WN = PRESETS["weak-noise"]
FIELDS = ("x", "v", "v_avg", "u", "xhat", "F_p", "steps", "splits", "status_code", "failure_time")


def _both(design, **kw):
    kw.setdefault("progress", False)
    return tuple(simulate(design, controller_impl=impl, **kw) for impl in ("compiled", "python"))


def _assert_same(a, b, diag=True):
    for name in FIELDS:
        np.testing.assert_array_equal(a.ds[name].values, b.ds[name].values, err_msg=name)
    ok = a.ds.status_code.values == 0
    for name in ("loop_roots_max", "loop_nonunique_fraction"):
        assert (name in a.ds) == (name in b.ds)
        if diag and name in a.ds:
            np.testing.assert_array_equal(a.ds[name].values[ok], b.ds[name].values[ok], err_msg=name)
    assert a.ds.attrs["controller_impl"] == "compiled" and b.ds.attrs["controller_impl"] == "python"
    for key in ("filter_dc_gain", "loop_unique_for_all_inputs"):
        assert a.ds.attrs.get(key) == b.ds.attrs.get(key)


@pytest.mark.parametrize("controller", ["paper", "ideal", "analysis", "open-loop"])
def test_compiled_equals_python_at_the_paper_noise(controller):
    # 0.25 s at Ts = 1 ms: two exact re-summations of the window (k = 100, 200); ideal and
    # analysis diverge at the paper's gains and noise (the settled-tip map, docs/simulator.md)
    a, b = _both(PN, controller=controller, t_end=0.25, n_paths=3, seed=11)
    assert a.success == (controller in ("paper", "open-loop"))
    _assert_same(a, b)


@pytest.mark.parametrize("controller, kw", [
    ("paper", dict(Ts=1e-4, t_end=0.25, save_every=5e-3)),              # N = 1000 taps, stride 50
    ("paper", dict(Ts=5e-3, t_end=0.5, dt=5e-4)),                       # N = 20, re-summed 4 times
    ("analysis", dict(model="overdamped", t_end=0.3)),
    ("open-loop", dict(model="overdamped", t_end=0.3, save_every=3e-3)),
    ("ideal", dict(scheme="exponential-trapezoid", t_end=0.2)),
])
def test_compiled_equals_python_weak_noise(controller, kw):
    d = replace(WN, initial=replace(WN.initial, dxhat0=0.2))
    a, b = _both(d, controller=controller, n_paths=2, seed=3, **kw)
    assert a.success
    _assert_same(a, b)


def test_compiled_equals_python_when_paths_fail():
    # paper-zoh diverges in a few samples (discrete pole -k_x/k_c); the paper law stops paths at v <= 0
    flat = replace(PN, plant=replace(PN.plant, F_f2=0.0))
    a, b = _both(flat, controller="paper-zoh", t_end=0.05, n_paths=2, seed=1)
    assert set(a.ds.status.values) == {"diverged"}
    _assert_same(a, b, diag=False)
    a, b = _both(PN, controller="paper", friction="paper", t_end=0.01, n_paths=3, seed=1)
    assert set(a.ds.status.values) == {"v<=0"}
    _assert_same(a, b, diag=False)


@pytest.mark.parametrize("impl", ["compiled", "python"])
def test_paper_does_not_depend_on_path_count_or_chunking(impl):
    # issue 14: the BLAS re-summation made path 0 of a 4-path and a 1-path run drift apart from t = 0.105 s
    kw = dict(controller="paper", controller_impl=impl, t_end=0.25, seed=0, progress=False)
    four = simulate(PN, n_paths=4, **kw)
    one = simulate(PN, n_paths=1, **kw)
    tail = simulate(PN, n_paths=2, first_path=2, **kw)
    for name in ("x", "v", "u", "xhat"):
        np.testing.assert_array_equal(one.ds[name].values[0], four.ds[name].values[0])
        np.testing.assert_array_equal(tail.ds[name].values, four.ds[name].values[2:])
    np.testing.assert_array_equal(tail.ds.loop_roots_max.values, four.ds.loop_roots_max.values[2:])


def test_blocks_and_threads_do_not_change_the_result(monkeypatch):
    kw = dict(controller="paper", t_end=0.12, n_paths=3, seed=4, progress=False, save_every=4e-3)
    ref = simulate(PN, **kw)
    monkeypatch.setattr(_ensemble, "_BLOCKS", 1)       # one kernel call for the whole run
    one_block = simulate(PN, **kw)
    monkeypatch.setattr(_ensemble, "_BLOCKS", 10**6)   # one call per output interval
    many = simulate(PN, **kw)
    n0 = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        serial = simulate(PN, **kw)
    finally:
        numba.set_num_threads(n0)
    for other in (one_block, many, serial):
        for name in ("x", "v", "u", "xhat", "steps"):
            np.testing.assert_array_equal(other.ds[name].values, ref.ds[name].values)


def test_nearest_root_from_a_warm_start():
    # the search starts Newton at the last estimate: right next to a root, at a piece edge, far off
    K, A, a = 6.0, 15.0, 0.25
    rng = np.random.default_rng(5)
    rhs = rng.uniform(-40, 40, 60)
    y0 = nearest_roots(rhs, rng.uniform(-8, 8, 60), K, A, a)
    y1 = math.acos(K / (A * 2 * math.pi / a)) / (2 * math.pi / a)
    starts = np.concatenate([y0 + 1e-9, y0 - 3e-6, np.round(y0 / a) * a + y1, y0 + 0.7])
    r4 = np.tile(rhs, 4)
    got = nearest_roots(r4, starts, K, A, a)
    for r, yp, yy in zip(r4, starts, got, strict=True):
        assert abs(K * yy - A * math.sin(2 * math.pi * yy / a) - r) < 1e-9
        grid = np.linspace((r - A) / K - 1e-9, (r + A) / K + 1e-9, 200_001)
        g = K * grid - A * np.sin(2 * np.pi * grid / a) - r
        roots = grid[:-1][np.sign(g[:-1]) != np.sign(g[1:])]
        assert abs(yy - yp) <= np.min(np.abs(roots - yp)) + 1e-4


# ------------------------------------------------------------------ a user compiled controller
# direct estimate xhat = u_{k-1} - F_m/k_c through a first-order low-pass, with the paper's law
K_C, ALPHA, DXHAT0 = N_LAW_P, N_LAW_P + 1, N_LAW_P + 2
XF = N_LAW_S
TAU = 2e-3


def lowpass_setup(design, *, Ts):
    extra = [design.plant.k_c, -math.expm1(-Ts / TAU), design.initial.dxhat0]
    return np.concatenate([law_params(design, Ts=Ts), extra]), N_LAW_S + 1


@njit
def lowpass_init(x0, state, params):
    xhat0 = x0 + params[DXHAT0]
    state[XF] = xhat0
    return law_start(xhat0, state, params), xhat0


@njit
def lowpass_step(k, t, F_m, x, u_prev, state, params):
    xf = state[XF] + params[ALPHA] * ((u_prev - F_m / params[K_C]) - state[XF])
    state[XF] = xf
    return law_control(t, xf, state, params), xf


class LowPassDirect(Estimator):
    """The same estimator as a Python reference (slow path)."""

    def start(self, x0, xhat0, u0):
        self.alpha = -math.expm1(-self.Ts / TAU)
        self.xf = np.asarray(xhat0, dtype=float).copy()

    def update(self, y, u_prev):
        self.xf = self.xf + self.alpha * ((u_prev - y.F_m / self.design.plant.k_c) - self.xf)
        return self.xf


@pytest.fixture
def lowpass():
    cc = CompiledController(setup=lowpass_setup, init=lowpass_init, step=lowpass_step)
    entry = register_controller("lowpass-test", compiled=cc, estimator=LowPassDirect)
    yield entry
    CONTROLLERS.pop("lowpass-test", None)


def test_user_compiled_controller_end_to_end(lowpass):
    assert lowpass.compiled.name == "lowpass-test"
    d = WN.with_gains(k_x=0.5)
    kw = dict(controller="lowpass-test", t_end=0.3, n_paths=3, seed=2, progress=False)
    fast = simulate(d, **kw)
    slow = simulate(d, controller_impl="python", **kw)
    assert fast.success and fast.ds.attrs["controller"] == "lowpass-test"
    for name in FIELDS:
        np.testing.assert_array_equal(fast.ds[name].values, slow.ds[name].values, err_msg=name)
    # the estimate is the low-passed measurement: its error is the filtered measurement noise,
    # std sqrt(D_eta/Ts)/k_c sqrt(alpha/(2 - alpha)) (AR(1) with weight alpha), plus a lag v* (TAU + Ts/2)
    Ts = d.controller.sample_period
    alpha = -math.expm1(-Ts / TAU)
    pred = math.sqrt(d.plant.D_eta / Ts) / d.plant.k_c * math.sqrt(alpha / (2 - alpha))
    err = (fast.ds.xhat - fast.ds.x).values[:, 100:]
    n_eff = err.size * alpha / (2 - alpha)  # samples over the correlation time (1 + r)/(1 - r), r = 1 - alpha
    se = 1 / math.sqrt(2 * n_eff)
    assert abs(err.std() / pred - 1) < 3 * se
    assert abs(err.mean()) < 3 * pred / math.sqrt(n_eff) + d.motion.v_star * (TAU + Ts / 2)
    # per-path state rows: a path does not depend on the others
    alone = simulate(d, **{**kw, "n_paths": 1, "first_path": 1})
    np.testing.assert_array_equal(alone.ds.x.values[0], fast.ds.x.values[1])
    # the same controller passed directly, unregistered
    direct = simulate(d, controller=lowpass.compiled, t_end=0.3, n_paths=3, seed=2, progress=False)
    np.testing.assert_array_equal(direct.ds.x.values, fast.ds.x.values)


def test_one_driver_compilation_serves_every_controller(lowpass):
    # init/step are first-class function values of one signature: no per-controller driver
    for name in ("paper", "ideal", "lowpass-test"):
        simulate(WN, controller=name, t_end=0.01, n_paths=1, progress=False)
    assert len(_closed_loop.drive_sampled.signatures) == 1
    assert len(_closed_loop.init_paths.signatures) == 1


def test_progress_names_the_slow_path(monkeypatch, capsys, lowpass):
    monkeypatch.delenv("NANOFB_NO_PROGRESS", raising=False)
    simulate(WN, controller="lowpass-test", controller_impl="python", t_end=0.01, n_paths=1)
    assert "simulate lowpass-test (Python controller, slow path)" in capsys.readouterr().err
    simulate(WN, controller="lowpass-test", t_end=0.01, n_paths=1)
    err = capsys.readouterr().err
    assert "simulate lowpass-test" in err and "slow path" not in err


# ------------------------------------------------------------------ bad registrations and options
def _plain_step(k, t, F_m, x, u_prev, state, params):
    return 0.0, 0.0


@njit
def _three_args(k, t, F_m):
    return 0.0, 0.0


@njit
def _returns_one(k, t, F_m, x, u_prev, state, params):
    return 0.0


@njit
def _bad_types(k, t, F_m, x, u_prev, state, params):
    return state.shape, 1.0  # a tuple of ints is not a float64


def test_bad_compiled_controllers_are_clear_errors():
    with pytest.raises(TypeError, match="step must be a numba.njit function"):
        CompiledController(setup=lowpass_setup, init=lowpass_init, step=_plain_step)
    with pytest.raises(TypeError, match="step takes 3 arguments, needs 7"):
        CompiledController(setup=lowpass_setup, init=lowpass_init, step=_three_args)
    with pytest.raises(TypeError, match="init must be a numba.njit function"):
        CompiledController(setup=lowpass_setup, init=None, step=lowpass_step)
    with pytest.raises(TypeError, match="setup must be callable"):
        CompiledController(setup=3, init=lowpass_init, step=lowpass_step)
    for bad in (_returns_one, _bad_types):
        cc = CompiledController(setup=lowpass_setup, init=lowpass_init, step=bad)
        with pytest.raises(TypeError, match="'bad-test': step does not compile") as err:
            register_controller("bad-test", compiled=cc)
        assert "\n" not in str(err.value)
    assert "bad-test" not in CONTROLLERS
    good = CompiledController(setup=lowpass_setup, init=lowpass_init, step=lowpass_step)
    with pytest.raises(ValueError, match="'paper' is built in"):
        register_controller("paper", compiled=good)
    with pytest.raises(TypeError, match="CompiledController"):
        register_controller("bad-test", compiled=lowpass_step)
    with pytest.raises(TypeError, match="needs a compiled controller"):
        register_controller("bad-test")
    with pytest.raises(TypeError, match="non-empty string"):
        register_controller("", compiled=good)


@pytest.mark.parametrize("setup, match", [
    (lambda design, *, Ts: np.zeros(3), "setup must return"),
    (lambda design, *, Ts: (np.zeros((2, 2)), 1), "one-dimensional"),
    (lambda design, *, Ts: (np.zeros(3), -1), "non-negative integer"),
])
def test_bad_setup_is_a_clear_error(setup, match):
    cc = CompiledController(setup=setup, init=lowpass_init, step=lowpass_step, name="bad-setup")
    with pytest.raises(TypeError, match=match):
        simulate(WN, controller=cc, t_end=0.01, n_paths=1, progress=False)


def test_controller_impl_errors():
    with pytest.raises(DesignError, match="controller_impl") as err:
        simulate(WN, controller="paper", controller_impl="gpu", t_end=0.01, n_paths=1, progress=False)
    assert err.value.key == "controller_impl"
    cc = CompiledController(setup=lowpass_setup, init=lowpass_init, step=lowpass_step, name="only-compiled")
    with pytest.raises(DesignError, match="'only-compiled' has no Python implementation"):
        simulate(WN, controller=cc, controller_impl="python", t_end=0.01, n_paths=1, progress=False)
    factory = CONTROLLERS["paper"].python
    with pytest.raises(DesignError, match="no compiled implementation"):
        simulate(WN, controller=factory, controller_impl="compiled", t_end=0.01, n_paths=1, progress=False)
    with pytest.raises(TypeError, match="controller must be"):
        simulate(WN, controller=3.0, t_end=0.01, n_paths=1, progress=False)


def test_options_bind_to_one_entry_and_design_keys_map_to_it():
    from nanofb.sim import ControllerEntry, controller_factory, design_controller

    e = controller_factory("direct", tau=0.01, feedforward=False)
    assert isinstance(e, ControllerEntry) and e.name == "direct(tau=0.01, feedforward=off)"
    assert e.kwargs == {"tau": 0.01, "feedforward": False}
    assert e.with_options(tau=0.02).name == "direct(tau=0.02, feedforward=off)"
    assert design_controller() is CONTROLLERS["paper"]
    assert design_controller("direct", lowpass_tau=0.01, feedforward=False) == e
    assert design_controller("kalman", kalman_design_phase=1.0).kwargs == {"design_phase": 1.0}
    for kw, key in ((dict(estimator="magic"), "controller.estimator"),
                    (dict(estimator="paper", lowpass_tau=1e-3), "controller.lowpass_tau"),
                    (dict(estimator="direct", kalman_disturbance=1.0), "controller.kalman_disturbance"),
                    (dict(estimator="direct", feedforward="no"), "controller.feedforward")):
        with pytest.raises(DesignError, match=key):
            design_controller(**kw)
    with pytest.raises(DesignError, match="controller.feedforward"):
        controller_factory("paper", feedforward=1)
    with pytest.raises(DesignError, match="controller"):
        controller_factory("magic")
    for impl in ("compiled", "python"):  # an unknown option fails in either implementation
        with pytest.raises(TypeError):
            simulate(WN, controller=controller_factory("ideal", bogus=1.0), controller_impl=impl, t_end=0.01,
                     n_paths=1, progress=False)


# ------------------------------------------------------------------ compiled direct and kalman
# weak noise with a quiet force sensor (D_eta = 1e-12 nN^2 s): the causal loops work there (at the
# presets' D_eta = 1e-4 no causal estimator holds the tip, MODEL notes), so the comparisons run over
# working closed loops, not only over failing ones
QUIET = replace(WN, plant=replace(WN.plant, D_eta=1e-12), initial=replace(WN.initial, dxhat0=0.05))
ESTIMATORS = [("direct", {}), ("direct", dict(tau=2e-3)), ("direct", dict(feedforward=False)),
              ("kalman", {}), ("kalman", dict(disturbance=1.0)), ("kalman", dict(feedforward=False)),
              ("kalman", dict(design_phase=1.0)), ("paper", dict(feedforward=False))]


@pytest.mark.parametrize("name, options", ESTIMATORS)
def test_compiled_estimators_equal_python(name, options):
    from nanofb.sim import controller_factory

    c = controller_factory(name, **options)
    for design, kw in ((QUIET, dict(Ts=1e-4, t_end=0.25, save_every=5e-3)),  # 2500 samples, working loops
                       (QUIET, dict(Ts=1e-3, t_end=0.3)),
                       (PN, dict(Ts=1e-3, t_end=0.1))):                         # paper noise: most fail
        a, b = _both(design, controller=c, n_paths=3, seed=7, **kw)
        _assert_same(a, b, diag=False)
        assert a.ds.attrs["controller"] == c.name
    q = simulate(QUIET, controller=c, Ts=1e-4, t_end=0.25, n_paths=3, seed=7, progress=False)
    assert q.success and q.ds.attrs["controller_impl"] == "compiled"  # compiled by default


def test_design_controller_runs_compiled_by_default():
    from nanofb.sim import design_controller

    for entry in (design_controller("direct", lowpass_tau=1e-3), design_controller("direct"),
                  design_controller("kalman", feedforward=False),
                  design_controller("kalman", kalman_disturbance=0.5)):
        res = simulate(QUIET, controller=entry, Ts=1e-4, t_end=0.02, n_paths=1, progress=False)
        assert res.ds.attrs["controller_impl"] == "compiled"
        assert res.ds.attrs["controller"] == entry.name


@pytest.mark.parametrize("name, options", [("direct", dict(tau=1e-3)), ("kalman", dict(disturbance=1.0))])
def test_compiled_estimators_do_not_read_the_true_position(name, options):
    from nanofb.sim import controller_factory

    entry = controller_factory(name, **options)
    cc = entry.compiled
    params, n_state = entry.compiled_setup(QUIET, Ts=1e-4)
    noise = 1e-3 * np.random.default_rng(2).standard_normal(300)
    rows = [np.zeros(n_state), np.zeros(n_state)]
    outs = [[], []]
    for row, out, xs in zip(rows, outs, (lambda k: 3e-4 * k, lambda k: math.nan), strict=True):
        u = cc.init(0.0, row, params)[0]
        for k in range(1, 300):
            t = k * 1e-4
            F_m = 1.0 * (u - 3.0 * t) + 0.1 * math.sin(k) + noise[k]
            u, xhat = cc.step(k, t, F_m, xs(k), u, row, params)
            out.append((u, xhat))
    assert np.isfinite(outs[0]).all()
    np.testing.assert_array_equal(outs[0], outs[1])


def test_kalman_does_not_depend_on_paths_chunks_or_threads(monkeypatch):
    from nanofb.sim import controller_factory

    c = controller_factory("kalman", disturbance=1.0)
    kw = dict(controller=c, Ts=1e-4, t_end=0.1, seed=5, progress=False, save_every=2e-3)
    four = simulate(QUIET, n_paths=4, **kw)
    one = simulate(QUIET, n_paths=1, **kw)
    tail = simulate(QUIET, n_paths=2, first_path=2, **kw)
    monkeypatch.setattr(_ensemble, "_BLOCKS", 10**6)
    n0 = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        serial = simulate(QUIET, n_paths=4, **kw)
    finally:
        numba.set_num_threads(n0)
    for name in ("x", "v", "u", "xhat"):
        np.testing.assert_array_equal(one.ds[name].values[0], four.ds[name].values[0])
        np.testing.assert_array_equal(tail.ds[name].values, four.ds[name].values[2:])
        np.testing.assert_array_equal(serial.ds[name].values, four.ds[name].values)
