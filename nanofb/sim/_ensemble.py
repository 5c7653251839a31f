"""``simulate``: ensembles of the nonlinear SDE with a sampled-data controller."""

from __future__ import annotations

import math
import sys
import time
from typing import Any

import numba
import numpy as np

from .._config import cost_limits, open_progress_bar, progress_enabled, threads
from .._design_file import design_to_toml
from .._params import Design, DesignError
from ._closed_loop import DRIVERS, N_OUT, OUT_NAMES, apply_dac, run_compiled
from ._controllers import Measurement, PaperEstimator, PythonController, SampledController, loop_unique
from ._first_run import compile_note
from ._friction import FRICTION_LAWS
from ._integrators import MODELS, SCHEMES
from ._kernel import (
    FA_LSB,
    FA_QMAX,
    IP_BASE,
    IP_FIRST,
    IP_FRIC,
    IP_LEVELS,
    IP_MODEL,
    IP_NLAT,
    IP_NSUB,
    IP_SCHEME,
    IP_SEED,
    N_COUNTS,
    N_FPA,
    N_IP,
    advance,
    advance_serial,
    workspace,
)
from ._preflight import RUN_SECONDS, RunCost, RunGuard, check_cost
from ._result import SimResult, build_dataset
from ._settings import SimSettings
from ._step_choice import default_dt
from ._steps import (
    FP_A,
    FP_AVG,
    FP_DPHI,
    FP_DT,
    FP_F0,
    FP_F1,
    FP_F2,
    FP_KC,
    FP_LATNOISE,
    FP_M,
    FP_NOISELIN,
    FP_NSIG,
    FP_SECANT,
    FP_SHIFT,
    FP_SIG,
    FP_SIGETA,
    FP_STIFF,
    FP_TAUV,
    FP_TOLV,
    FP_TOLX,
    FP_V1,
    FP_VFLOOR,
    FP_VMAX,
    FP_VS,
    FP_XMAX,
    slaved_velocity,
)

__all__ = ["simulate", "default_dt", "simulation_cost", "SimSettings"]

#: Base steps per kernel call above which paths are integrated in parallel (Python controllers).
_PARALLEL_MIN_STEPS = 200
#: Progress-bar updates per compiled run (the block size never changes the results).
_BLOCKS = 100
#: Estimated seconds of integration (beyond the fixed ``RUN_SECONDS``) above which the pre-flight
#: measures the step refinement with a pilot run: the refinement can make a run estimated at
#: 0.02 s take 3 s (``benchmarks/bench_preflight.py``), and the pilot is at most a quarter of a path.
PILOT_ABOVE_SECONDS = 0.002
#: Base steps per path of the pilot (at most; at most a quarter of one path of the run), and its paths.
PILOT_STEPS = 20000
PILOT_PATHS = 2
#: Pilot runs made in this process so far (read by tests and ``benchmarks/bench_dask_pilot.py``).
PILOT_RUNS = 0


def _apply_threads() -> None:
    """Use :func:`nanofb._config.threads` threads in the parallel kernel, when set (else numba's default)."""
    n = threads()
    if n is not None:
        numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))


def simulate(design: Design, settings: SimSettings | None = None, **keywords: Any) -> SimResult:
    """Simulate an ensemble of paths of the plant under a sampled-data controller.

    Parameters
    ----------
    design : Design
        Plant (the true plant ``design.true_plant()`` is integrated), motion,
        controller gains, uncertainty and initial state.
    settings : SimSettings or None
        The run's settings, resolved for ``design`` (:meth:`SimSettings.resolve`); or ``None``
        and the keywords below, from which ``simulate`` resolves them.
    controller : str, ControllerEntry, CompiledController, callable or None
        ``None`` (default): the design's own choice, ``controller.estimator``,
        ``controller.feedforward``, ... (:func:`design_controller`; ``paper`` unless the design
        file chooses another). A key of :data:`CONTROLLERS` (``open-loop``, ``paper``, ``paper-zoh``,
        ``analysis``, ``ideal``, ``direct``, ``kalman``, or one added by
        :func:`register_controller`), a :class:`ControllerEntry` (one with options bound:
        :func:`controller_factory`, e.g. ``controller_factory("direct", tau=1e-3)``), a
        :class:`CompiledController` (runs inside the kernel), or a Python factory
        ``f(design, *, Ts, n_paths) -> PythonController`` (the slow path: one return to
        Python per sample).
    t_end : float
        Duration [s], a multiple of ``Ts`` (default 20 s).
    n_paths : int
        Number of independent paths (default 20).
    seed : int
        Non-negative seed; with the same seed, root step and nodes every
        random number is the same whatever the thread count.
    dt : float or None
        Base step [s], ``Ts / n`` for an integer ``n``; default
        :func:`~nanofb.sim._step_choice.choose_step` for this friction law, model, scheme and
        step control (``Ts/10`` unless the noise makes the tip hot).
    model : str
        ``inertial`` (default) or ``overdamped``.
    friction : str or None
        A key of :data:`FRICTION_LAWS` (``smooth``, ``paper``, ``linear``); default the design's
        ``[plant] friction`` (``smooth`` unless the file names another).
    save_every : float or None
        Output interval [s], a multiple of ``Ts``; default about 1000 outputs.
    Ts : float or None
        Controller sample period [s]; default the design's.
    progress : bool
        Show a tqdm bar (also off when the environment turns bars off, :mod:`nanofb._config`).
    scheme, step : str, StepControl or None
        A key of :data:`SCHEMES` (default ``exponential``); refinement tolerances and limits.
    brownian_dt : float or None
        Root step of the Brownian tree, ``dt * 2**b``; default ``dt``. Runs
        with the same ``brownian_dt`` and seed follow the same Brownian path,
        whatever their ``dt`` (used for strong convergence).
    first_path : int
        Index of the first path in the seed's path streams: path ``i`` of ``simulate(...,
        n_paths=n, first_path=f)`` is path ``f + i`` of ``simulate(..., n_paths=f + n)``, bit for
        bit (how a Dask scheduler splits an ensemble into chunks).
    scheduler : str, distributed.Client or None
        Run the paths as Dask tasks (``nanofb[dask]``, ``docs/scaling.md``): ``"local"`` or
        ``"local:N"`` (a ``LocalCluster`` of N worker processes, default one per core),
        ``"tcp://HOST:PORT"`` (a running scheduler) or a ``distributed.Client``. The result is
        bit-identical to the run without, except ``wall_time_s``. ``None`` (default): in
        process, Dask not imported.
    chunk_paths : int or None
        Paths per Dask task (default: one chunk per worker thread); needs ``scheduler``.
    controller_impl : str
        ``auto`` (default): the compiled implementation where the controller has one, else
        its Python one; ``compiled`` or ``python`` to insist (the built-ins have both; their
        Python versions are the reference implementations, identical in arithmetic).
    force : bool
        Run even when the cost pre-flight (:func:`simulation_cost`, limits in
        :mod:`nanofb._config`) finds the run absurdly long or large.

    Returns
    -------
    SimResult
        The ensemble, backed by an :class:`xarray.Dataset`.

    Raises
    ------
    CostError
        The estimated (or, while running, the measured) cost exceeds the limits
        and ``force`` is false.
    DesignError
        A setting that is out of range or does not fit the others, naming it.
    TypeError
        An unknown keyword, or both ``settings`` and keywords.
    """
    s = _settings(design, settings, keywords)
    if s.scheduler is not None:  # each chunk resolves the caller's arguments again
        if not s.keywords:
            raise TypeError("a SimSettings with a scheduler must come from SimSettings.resolve")
        from .dask_backend import simulate_distributed  # Dask is optional and heavy: only when asked for

        options = {k: v for k, v in s.keywords if k not in ("scheduler", "chunk_paths")}
        if options.get("controller") is None:  # the design's choice, as resolved here
            options["controller"] = s.controller

        def preflight(n_chunk: int) -> None:  # once, here: the largest chunk's, as each chunk's was
            chunk = SimSettings.resolve(design, **{**options, "n_paths": n_chunk, "progress": False})
            _preflight(design, chunk)

        return simulate_distributed(design, scheduler=s.scheduler, chunk_paths=s.chunk_paths,
                                    run=simulate_chunk, preflight=preflight, **options)
    if progress_enabled(s.progress):
        print(s.choice.line(), file=sys.stderr)
    _preflight(design, s)
    fp, ip = _kernel_arrays(design, s)
    return _run(design, s, fp, ip)


def _preflight(design: Design, s: SimSettings) -> None:
    """What a run checks before it starts: the paper law's ``v0``, and the cost (with its pilot)."""
    if s.friction == "paper" and s.model == "inertial" and not design.v0 > 0:
        raise DesignError("initial.v0", "the paper friction law needs v0 > 0")
    check_cost(estimate(design, s), force=s.force, progress=s.progress)


def simulate_chunk(design: Design, **keywords: Any) -> SimResult:
    """One Dask chunk of a :func:`simulate` (the task body's ``run``): the run without its pre-flight.

    The caller made the pre-flight once, for the largest chunk, before submitting any
    (:func:`~nanofb.sim.dask_backend.simulate_distributed`); a chunk neither repeats its pilot nor
    checks its cost again (its :class:`RunGuard` still watches the measured rate).
    """
    s = SimSettings.resolve(design, **keywords)
    return _run(design, s, *_kernel_arrays(design, s))


def estimate(design: Design, s: SimSettings, *, pilot: bool = True) -> RunCost:
    """The pre-flight's cost of a run: :meth:`SimSettings.cost`, with the refinement a pilot measures.

    A run estimated above :data:`PILOT_ABOVE_SECONDS` but within the limit on its duration gets a
    pilot (:func:`pilot_refinement`), because the refinement of its steps, which no formula knows,
    may multiply its cost (``k_c = 1e6 N/m``: 13 sub-steps per base step, ``F_f2 = 1e3 nN``: 250,
    ``benchmarks/bench_preflight.py``).
    """
    cost = s.cost(design)
    if not pilot or not RUN_SECONDS + PILOT_ABOVE_SECONDS < cost.seconds <= cost_limits()["max_run_seconds"]:
        return cost
    return s.cost(design, refinement=pilot_refinement(design, s))


def pilot_refinement(design: Design, s: SimSettings) -> float:
    """Steps per base step of a pilot: the open loop of the same plant, step, law, model and scheme.

    :data:`PILOT_PATHS` paths over :data:`PILOT_STEPS` base steps or a quarter of one path of the
    run, whichever is fewer (a sample period of at most 256 base steps), compiled; the open loop
    pushes the tip at ``v*`` as the closed loop does on average, and slips where a stick-slip plant
    slips, so a feedback run's refinement is not underestimated. 1.0 when the pilot cannot run.
    (Its time is not used: on a shared machine the wall time of so short a run measures the load.)
    """
    global PILOT_RUNS
    PILOT_RUNS += 1
    m = min(s.n_sub, 256)
    steps = max(m, min(PILOT_STEPS, s.n_samples * s.n_sub // 4))
    try:
        p = SimSettings.resolve(design, controller="open-loop", t_end=s.dt * m * -(-steps // m),
                                Ts=s.dt * m, dt=s.dt, n_paths=PILOT_PATHS, seed=s.seed, model=s.model,
                                friction=s.friction, scheme=s.scheme, step=s.step, progress=False, force=True)
        res = _run(design, p, *_kernel_arrays(design, p))
    except (DesignError, ValueError):
        return 1.0
    ds = res.ds
    done = np.where(ds["status_code"].values == 0, p.t_end, ds["failure_time"].values)
    base = float(np.sum(np.maximum(done, p.dt) / p.dt))
    return max(1.0, float(ds["steps"].sum()) / base)


def _settings(design: Design, settings: SimSettings | None, keywords: dict[str, Any]) -> SimSettings:
    if settings is None:
        return SimSettings.resolve(design, **keywords)
    if keywords:
        raise TypeError(f"pass a SimSettings or keywords, not both (got {', '.join(sorted(keywords))})")
    if not isinstance(settings, SimSettings):
        raise TypeError(f"settings must be a SimSettings, got {type(settings).__name__}")
    if not isinstance(design, Design):
        raise TypeError(f"design must be a Design, got {type(design).__name__}")
    return settings


def _kernel_arrays(design: Design, s: SimSettings) -> tuple[np.ndarray, np.ndarray]:
    """The kernel's float and integer parameter vectors ``(fp, ip)`` for a run."""
    tp, step = design.true_plant(), s.step
    vs = design.motion.v_star
    fp = np.zeros(N_FPA)
    fp[FP_KC], fp[FP_M], fp[FP_F0], fp[FP_F1], fp[FP_F2] = tp.k_c, tp.m, tp.F_f0, tp.F_f1, tp.F_f2
    fp[FP_V1], fp[FP_A] = tp.v_1, tp.a
    fp[FP_DPHI] = design.uncertainty.Dphi if design.uncertainty is not None else 0.0
    fp[FP_SIG], fp[FP_VS] = math.sqrt(tp.D_xi), vs
    fp[FP_TOLX], fp[FP_TOLV] = step.tol_x, step.tol_v
    fp[FP_VFLOOR] = step.v_floor if step.v_floor is not None else vs
    fp[FP_VMAX], fp[FP_XMAX], fp[FP_SIGETA] = step.v_max, step.x_max, math.sqrt(tp.D_eta / s.Ts)
    fp[FP_DT], fp[FP_STIFF], fp[FP_NOISELIN] = s.dt, step.stiff, step.noise_lin
    fp[FP_NSIG], fp[FP_LATNOISE], fp[FP_SECANT] = step.n_sigma, step.lat_noise, float(step.secant)
    fp[FP_AVG], fp[FP_TAUV] = ((step.separation, s.choice.timescale("velocity")) if s.choice.averaging
                               else (0, 0))
    fp[FP_SHIFT] = float(step.average)
    ip = np.zeros(N_IP, dtype=np.int64)
    ip[IP_SCHEME], ip[IP_MODEL] = SCHEMES[s.scheme].code, MODELS[s.model]
    ip[IP_FRIC] = FRICTION_LAWS[s.friction].code
    ip[IP_BASE], ip[IP_LEVELS], ip[IP_NSUB] = s.brownian_level, step.max_level, s.n_sub
    ip[IP_SEED], ip[IP_FIRST] = s.seed, s.first_path
    ip[IP_NLAT], fp[FA_LSB], fp[FA_QMAX] = actuator_slots(design, s)
    return fp, ip


def actuator_slots(design: Design, s: SimSettings) -> tuple[int, float, float]:
    """``(latency in base steps, LSB [nm], largest DAC code)`` of a run; ``(0, 0, 0)``: ideal actuator.

    The latency is applied on the base-step grid: ``round(latency/dt)`` steps (within ``dt/2``;
    the run's ``latency_applied`` attribute says how much); it must stay below one sample.
    """
    c = design.controller
    n_lat = int(round(c.delay / s.dt))
    if c.delay > 0 and not n_lat < s.n_sub:
        raise DesignError("controller.latency", f"{c.delay:g} s must be less than the sample period "
                          f"Ts = {s.Ts:g} s")
    if c.dac_bits is None:
        return n_lat, 0.0, 0.0
    return n_lat, c.dac_lsb, 2.0**c.dac_bits - 1.0


def _run(design: Design, s: SimSettings, fp: np.ndarray, ip: np.ndarray) -> SimResult:
    """Integrate the ensemble with the compiled drivers or the Python slow path, and assemble the result."""
    P, n_samples, stride, Ts = s.n_paths, s.n_samples, s.stride, s.Ts
    x = np.full(P, design.initial.x0)
    v = np.full(P, design.v0)
    status = np.zeros(P, dtype=np.int64)
    tfail = np.full(P, np.nan)
    counts = np.zeros((P, N_COUNTS), dtype=np.int64)
    ws, wi = workspace(P)
    out = np.empty((N_OUT, P, s.n_save))
    v_init = None
    if s.model == "overdamped":
        code = FRICTION_LAWS[s.friction].code

        def v_init(u):
            return [slaved_velocity(xi, ui, code, fp) for xi, ui in zip(x, u, strict=True)]

    cc, entry = s.compiled, s.controller
    if cc is not None:
        params, n_state = entry.compiled_setup(design, Ts=Ts)
    else:
        ctrl = entry.python_controller(design, Ts=Ts, n_paths=P)
    _apply_threads()
    note = compile_note(DRIVERS if cc is not None else (advance, advance_serial)) if progress_enabled(
        s.progress) else None
    if note:
        print(note, file=sys.stderr, flush=True)
    desc = f"simulate {s.name}" + (" (Python controller, slow path)" if cc is None else "")
    bar = open_progress_bar(total=n_samples, desc=desc, enabled=s.progress, unit="sample")
    guard = RunGuard(s.label(design), n_samples, force=s.force, progress=s.progress)
    arrays = dict(x=x, v=v, status=status, tfail=tfail, counts=counts, fp=fp, ip=ip, Ts=Ts, stride=stride,
                  n_samples=n_samples, out=out, ws=ws, wi=wi, v_init=v_init, bar=bar, guard=guard)
    wall0 = time.perf_counter()
    if cc is not None:
        block = stride * max(1, -(-n_samples // (_BLOCKS * stride)))
        state = run_compiled(cc, params, n_state, block=block, **arrays)
        report = cc.report(state, params) if cc.report is not None else {}
        info_extra = cc.info(design, Ts=Ts, **entry.kwargs) if cc.info is not None else {}
    else:
        report = _run_python(ctrl, n_sub=s.n_sub, **arrays)
        info_extra = _python_info(ctrl)
    bar.close()
    wall = time.perf_counter() - wall0
    diag = {"steps": counts[:, 0], "splits": counts[:, 1], "unresolved": counts[:, 2],
            "lattice_frozen": counts[:, 3]}
    diag.update(report)
    info = {"design": design.name, "controller": s.name, "model": s.model, "friction": s.friction,
            "scheme": s.scheme, "dt": s.dt, "Ts": Ts, "brownian_dt": s.brownian_dt or s.dt,
            "seed": s.seed, "t_end": n_samples * Ts, "n_paths": P, "first_path": s.first_path,
            "wall_time_s": wall, "step": s.step, "v_floor": fp[FP_VFLOOR], **s.choice.attrs(),
            "design_toml": design_to_toml(design), "controller_impl": s.impl}
    info.update(info_extra)
    if ip[IP_NLAT] or fp[FA_LSB]:
        info.update({"latency_applied": int(ip[IP_NLAT]) * s.dt, "dac_lsb": float(fp[FA_LSB])})
    ds = build_dataset(dict(zip(OUT_NAMES, out, strict=True)), np.arange(s.n_save) * stride * Ts,
                       design.motion.v_star, status, tfail, diag, info)
    return SimResult(ds)


def _run_python(ctrl: PythonController, *, x, v, status, tfail, counts, fp, ip, Ts, n_sub, stride, n_samples,
                out, ws, wi, v_init, bar, guard) -> dict:
    """The slow path: the kernel integrates each sample interval, the Python controller runs in between."""
    P = x.shape[0]
    fint = np.zeros(P)
    eta = np.zeros(P)
    u = np.asarray(ctrl.start(x.copy()), dtype=float)
    n_lat, n_sub_f = int(ip[IP_NLAT]), float(n_sub)
    actuated = bool(ctrl.feedback and (n_lat or fp[FA_LSB]))  # the open loop's ramp is ideal
    ua = apply_dac(u, fp, status, tfail) if actuated else u  # the applied command (module _closed_loop)
    uo = ua.copy()
    if v_init is not None:
        v[:] = v_init(ua)
    kc = fp[FP_KC]

    def store(i: int, x_prev: np.ndarray) -> None:
        v_avg = v if i == 0 else (x - x_prev) / (stride * Ts)
        for q, arr in enumerate((x, v, v_avg, ua, ctrl.xhat, kc * (ua - x))):
            out[q, :, i] = arr

    store(0, x)
    step_size = max(1, n_samples // 200)
    x_prev = x.copy()
    u_rate = float(ctrl.u_rate)
    # a parallel launch costs ~10 us (much more on a loaded machine): only worth it for long calls
    work_per_call = P * n_sub * (1 if ctrl.feedback else stride)
    kernel = advance if (P >= 2 and work_per_call >= _PARALLEL_MIN_STEPS) else advance_serial
    if ctrl.feedback:
        for k in range(n_samples):
            kernel(x, v, status, tfail, counts, ua, uo, u_rate, k * n_sub, k, 1, fp, ip, fint, eta, ws, wi)
            u_read = (n_lat * uo + (n_sub_f - n_lat) * ua) / n_sub_f if actuated else None
            u = np.asarray(ctrl.sample(Measurement(k + 1, (k + 1) * Ts, fint + eta, x.copy(), u_read)),
                           dtype=float)
            if actuated:
                uo, ua = ua, apply_dac(u, fp, status, tfail, (k + 1) * Ts)
            else:
                ua = u
            if (k + 1) % stride == 0:
                store((k + 1) // stride, x_prev)
                x_prev = x.copy()
            if (k + 1) % step_size == 0:
                bar.update(step_size)
            guard.tick(k + 1)
            if not (status == 0).any():  # every path has failed: nothing left to integrate
                out[:, :, (k + 1) // stride + 1:] = np.nan
                break
    else:
        for i in range(1, n_samples // stride + 1):
            k = (i - 1) * stride
            kernel(x, v, status, tfail, counts, u, u, u_rate, k * n_sub, k, stride, fp, ip, fint, eta, ws, wi)
            u = np.asarray(ctrl.sample(Measurement(k + stride, (k + stride) * Ts, fint + eta, x.copy())),
                           dtype=float)
            ua = u
            store(i, x_prev)
            x_prev = x.copy()
            bar.update(stride)
            guard.tick(k + stride)
            if not (status == 0).any():
                out[:, :, i + 1:] = np.nan
                break
    return ctrl.report()


def _python_info(ctrl: PythonController) -> dict:
    if not (isinstance(ctrl, SampledController) and isinstance(ctrl.est, PaperEstimator)):
        return {}
    feedforward = getattr(ctrl.law, "feedforward", True)
    return {"filter_dc_gain": ctrl.est.dc_gain,
            "loop_unique_for_all_inputs": loop_unique(ctrl.design, feedforward=feedforward)}
def simulation_cost(design: Design, settings: SimSettings | None = None, *, pilot: bool = True,
                    **keywords: Any) -> RunCost:
    """Estimated cost of :func:`simulate` with these settings or keywords (the pre-flight, ``._preflight``).

    The settings are resolved exactly as :func:`simulate` resolves them (:meth:`SimSettings.resolve`:
    the same base step for the same friction law, model, scheme and step control), and validated;
    the estimate is the one ``simulate`` checks (:func:`estimate`: with ``pilot``, a run estimated
    above :data:`PILOT_ABOVE_SECONDS` has its step refinement measured by a short pilot run).
    ``validate`` and ``reproduce`` sum the costs of their runs and pass the sum to ``check_cost``.
    """
    return estimate(design, _settings(design, settings, keywords), pilot=pilot)
