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
