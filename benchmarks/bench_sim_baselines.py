"""Baseline integrators for ``bench_sim.py``: vectorized numpy Euler-Maruyama and diffrax (optional).

Both integrate the same open-loop plant as the kernel (``u = v* t``, smooth
friction law, lattice force, additive thermal noise) with a fixed step, and
return the positions at the output times, shape ``(n_paths, n_out + 1)``.
"""

from __future__ import annotations

import math

import numpy as np


def plant_constants(design) -> dict:
    p = design.true_plant()
    return dict(
        k=p.k_c,
        m=p.m,
        F0=p.F_f0,
        F1=p.F_f1,
        F2=p.F_f2,
        a=p.a,
        sig=math.sqrt(p.D_xi),
        vr=2.0 * p.v_1 * math.exp(-p.F_f0 / p.F_f1),
        vs=design.motion.v_star,
    )


def numpy_em(design, *, t_end, dt, n_paths, seed, out_every, fine_dt=None):
    """Straightforward vectorized Euler-Maruyama over paths (numpy, one Python loop over steps).

    With ``fine_dt`` the Brownian increments are drawn at ``fine_dt`` and summed,
    so that runs with different ``dt`` follow the same Brownian path.
    """
    c = plant_constants(design)
    rng = np.random.default_rng(seed)
    sub = 1 if fine_dt is None else int(round(dt / fine_dt))
    n = int(round(t_end / dt))
    stride = int(round(out_every / dt))
    x = np.zeros(n_paths)
    v = np.full(n_paths, design.v0)
    out = [x.copy()]
    sq = c["sig"] * math.sqrt(dt) / c["m"]
    two_pi_a = 2.0 * math.pi / c["a"]
    for i in range(n):
        t = i * dt
        f = c["k"] * (c["vs"] * t - x) - c["F1"] * np.arcsinh(v / c["vr"]) - c["F2"] * np.sin(two_pi_a * x)
        x = x + dt * v
        z = (
            rng.standard_normal((sub, n_paths)).sum(axis=0) / math.sqrt(sub)
            if sub > 1
            else rng.standard_normal(n_paths)
        )
        v = v + dt * f / c["m"] + sq * z
        if (i + 1) % stride == 0:
            out.append(x.copy())
    return np.array(out).T


def diffrax_available() -> bool:
    try:
        import diffrax  # noqa: F401
        import jax  # noqa: F401
    except ImportError:
        return False
    return True


def diffrax_run(design, *, t_end, dt, n_paths, seed, out_every, solver="Euler", tree_tol=None):
    """diffrax (JAX on CPU, float64) with a fixed step, vmapped over paths.

    ``tree_tol=None``: ``UnsafeBrownianPath`` (fastest, for timing); otherwise a
    ``VirtualBrownianTree`` of that tolerance, which gives the same Brownian
    path for every ``dt`` (for measuring the bias by step halving).
    """
    import jax

    jax.config.update("jax_enable_x64", True)
    jax.config.update("jax_platforms", "cpu")
    import diffrax as dfx
    import jax.numpy as jnp

    c = plant_constants(design)
    two_pi_a = 2.0 * math.pi / c["a"]

    def drift(t, y, args):
        x, v = y[0], y[1]
        f = c["k"] * (c["vs"] * t - x) - c["F1"] * jnp.arcsinh(v / c["vr"]) - c["F2"] * jnp.sin(two_pi_a * x)
        return jnp.stack([v, f / c["m"]])

    def diffusion(t, y, args):
        return jnp.array([[0.0], [c["sig"] / c["m"]]])

    ts = jnp.linspace(0.0, t_end, int(round(t_end / out_every)) + 1)
    solver_obj = {"Euler": dfx.Euler(), "Heun": dfx.Heun(), "ShARK": dfx.ShARK()}[solver]
    levy = dfx.SpaceTimeLevyArea if solver == "ShARK" else dfx.BrownianIncrement

    def one(key):
        if tree_tol is None:
            bm = dfx.UnsafeBrownianPath(shape=(1,), key=key, levy_area=levy)
        else:
            bm = dfx.VirtualBrownianTree(0.0, t_end, tol=tree_tol, shape=(1,), key=key, levy_area=levy)
        terms = dfx.MultiTerm(dfx.ODETerm(drift), dfx.ControlTerm(diffusion, bm))
        sol = dfx.diffeqsolve(
            terms,
            solver_obj,
            0.0,
            t_end,
            dt,
            jnp.array([0.0, design.v0]),
            saveat=dfx.SaveAt(ts=ts),
            max_steps=int(t_end / dt) + 10,
            adjoint=dfx.ForwardMode(),
        )
        return sol.ys[:, 0]

    keys = jax.random.split(jax.random.PRNGKey(seed), n_paths)
    run = jax.jit(jax.vmap(one))
    return run, keys


# ---------------------------------------------------------------- closed loop (ideal estimator), diffrax


def diffrax_closed_loop(design, *, t_end, Ts, n_sub, n_paths, seed, out_every):
    """diffrax closed loop: ``ideal`` estimator and the paper's law sampled at ``Ts``, zero-order hold.

    Linear friction (tangent at ``v*``), no lattice force, error coordinates
    ``e = x - v* t``, ``w = v - v*``. The hold is realized by integrating
    sample by sample: ``lax.scan`` over the samples, one ``diffeqsolve`` per
    sample with ``n_sub`` fixed steps of diffrax's ``ImplicitEuler`` (Newton;
    drift-implicit Euler for this additive noise: the explicit solvers need
    ``dt < 2 m v*/F_f1 = 3e-10 s``), the control as ``args``; the integral ``q``
    by the trapezoidal rule as in :class:`nanofb.sim.PaperLaw`. Brownian
    increments: an ``UnsafeBrownianPath`` per sample, keyed by the sample index.
    Returns ``(run, keys)``; ``run(keys)`` gives ``e`` at every ``out_every``-th sample,
    shape ``(n_paths, n_samples // out_every)``.
    """
    import warnings

    import jax

    jax.config.update("jax_enable_x64", True)
    jax.config.update("jax_platforms", "cpu")
    import diffrax as dfx
    import jax.numpy as jnp
    import optimistix as optx

    p, g = design.plant, design.controller
    vs = design.motion.v_star
    m, kc, kx, kI, cf = p.m, p.k_c, g.k_x, g.k_I, p.F_f1 / vs
    sig = math.sqrt(p.D_xi)
    n_samples = int(round(t_end / Ts))

    def drift(t, y, args):
        tk, hold = args  # hold = -k_x e_k - k_I q_k; the stage ramp lags by v* (t - t_k) inside the hold
        return jnp.stack([y[1], (-kc * y[0] - kc * vs * (t - tk) + hold - cf * y[1]) / m])

    def diffusion(t, y, args):
        return jnp.array([[0.0], [sig / m]])

    # the drift is linear: Newton converges in one iteration; the step test alone (no Cauchy test on the
    # residual, whose rounding is ~1e-16 gamma dt |w| in these raw units) decides convergence
    solver = dfx.ImplicitEuler(root_finder=optx.Newton(rtol=1e-8, atol=1e-13, cauchy_termination=False))

    def one(key):
        def sample(carry, k):
            y, q, e_prev = carry
            tk = k * Ts
            e = y[0]
            q = jnp.where(k == 0, 0.0, q + 0.5 * Ts * (e_prev + e))
            hold = -kx * e - kI * q
            bm = dfx.UnsafeBrownianPath(shape=(1,), key=jax.random.fold_in(key, k))
            terms = dfx.MultiTerm(dfx.ODETerm(drift), dfx.ControlTerm(diffusion, bm))
            sol = dfx.diffeqsolve(terms, solver, tk, tk + Ts, Ts / n_sub, y, args=(tk, hold),
                                  saveat=dfx.SaveAt(t1=True), max_steps=n_sub + 2, adjoint=dfx.ForwardMode())
            y1 = sol.ys[0]
            return (y1, q, e), y1[0]

        y0 = jnp.array([design.initial.x0, design.v0 - vs])
        _, es = jax.lax.scan(sample, (y0, 0.0, y0[0]), jnp.arange(n_samples))
        return es[out_every - 1 :: out_every]

    keys = jax.random.split(jax.random.PRNGKey(seed), n_paths)
    with warnings.catch_warnings():  # ImplicitEuler is "not marked as converging to Ito or Stratonovich"
        warnings.simplefilter("ignore", UserWarning)
        run = jax.jit(jax.vmap(one))
    return run, keys


def _window_stats(e: np.ndarray) -> dict:
    """Stationary mean error and Var x over a window, SEs from the per-path spread (paths x times)."""
    P = e.shape[0]
    per_mean = e.mean(axis=1)
    dev2 = ((e - e.mean(axis=0)) ** 2 * P / (P - 1)).mean(axis=1)
    return {"mean": per_mean.mean(), "mean_se": per_mean.std(ddof=1) / math.sqrt(P),
            "var": dev2.mean(), "var_se": dev2.std(ddof=1) / math.sqrt(P)}


def closed_loop_comparison(*, n_paths=200, t_end=3.0, window=(1.0, 3.0), Ts=1e-4, n_subs=(1, 10), seed=0):
    """Kernel against diffrax on the linear closed loop (``ideal``, weak noise, F_f2 = 0, k_I = 27).

    Same design as ``tests/test_sim_linear.py`` (double closed-loop pole at
    -9 1/s), exact reference: the Lyapunov solution of the continuous loop
    (the hold at ``Ts = 1e-4 s`` changes Var x by ~1e-3 relative).
    """
    import time
    import warnings
    from dataclasses import replace

    from scipy.linalg import solve_continuous_lyapunov

    from nanofb import PRESETS
    from nanofb.sim import StepControl, simulate

    d = PRESETS["weak-noise"]
    d = replace(d, plant=replace(d.plant, F_f2=0.0, D_eta=0.0)).with_gains(k_I=27.0)
    p, c = d.plant, d.controller
    cf, K = p.F_f1 / d.motion.v_star, p.k_c + c.k_x
    # overdamped (e, q) reduction: exact to O(m K/c^2) = 3e-9 (checked in tests/test_sim_linear.py)
    P2 = solve_continuous_lyapunov(np.array([[-K / cf, -c.k_I / cf], [1.0, 0.0]]),
                                   -np.diag([p.D_xi / cf**2, 0.0]))
    var_ref = P2[0, 0]
    out_every = 10
    rows = []
    for n_sub in n_subs:
        dt = Ts / n_sub
        t0 = time.perf_counter()
        res = simulate(d, controller="ideal", friction="linear", t_end=t_end, n_paths=n_paths, seed=seed + 1,
                       Ts=Ts, dt=dt, save_every=out_every * Ts, progress=False, step=StepControl(max_level=0))
        wall = time.perf_counter() - t0
        t = res.ds.time.values
        sel = (t >= window[0] - 1e-12) & (t <= window[1] + 1e-12)
        e = res.ds.x.values[:, sel] - res.ds.x_star.values[sel]
        rows.append(dict(method="kernel exponential", dt=dt, wall=wall, **_window_stats(e)))

        run, keys = diffrax_closed_loop(d, t_end=t_end, Ts=Ts, n_sub=n_sub, n_paths=n_paths, seed=seed,
                                        out_every=out_every)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            t0 = time.perf_counter()
            es = np.asarray(run(keys).block_until_ready())
            wall_first = time.perf_counter() - t0
            t0 = time.perf_counter()
            es = np.asarray(run(keys).block_until_ready())
            wall = time.perf_counter() - t0
        ts = Ts * out_every * np.arange(1, es.shape[1] + 1)
        sel = (ts >= window[0] - 1e-12) & (ts <= window[1] + 1e-12)
        rows.append(dict(method="diffrax ImplicitEuler", dt=dt, wall=wall, wall_first=wall_first,
                         **_window_stats(es[:, sel])))
    return var_ref, rows


if __name__ == "__main__":
    var_ref, rows = closed_loop_comparison()
    print(f"closed loop, ideal estimator, weak noise, F_f2 = 0, k_I = 27; Lyapunov sigma_x = "
          f"{math.sqrt(var_ref):.4e} nm")
    print("| method | dt [s] | sigma_x / Lyapunov | mean error [nm] | wall [s] |")
    print("|---|---|---|---|---|")
    for r in rows:
        s = math.sqrt(r["var"] / var_ref)
        s_se = 0.5 * r["var_se"] / var_ref / s
        extra = f" (first call, with compile: {r['wall_first']:.1f} s)" if "wall_first" in r else ""
        print(f"| {r['method']} | {r['dt']:.1e} | {s:.4f} +- {s_se:.4f} "
              f"| {r['mean']:.2e} +- {r['mean_se']:.1e} | {r['wall']:.2f}{extra} |")
