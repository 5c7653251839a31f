"""The cost pre-flight: what a run will take, estimated before it starts, and a guard while it runs.

:func:`run_cost` estimates one ensemble from its resolved settings:

* controller samples per path ``t_end/Ts`` and base steps ``n_paths t_end/dt``;
* memory: the six output arrays ``(n_paths, n_save)`` three times over (the
  result is assembled from copies), plus the window filter of the ``paper``
  estimators, ``T/Ts`` samples per path (``Ts = 1e-12 s`` asked for 745 GiB);
* wall time: ``STEP_SECONDS`` per base step and path on each kernel thread (the
  noise-averaged regime's step, a 97-node quadrature, ``COST_AVERAGED_STEP_S`` of
  :mod:`._step_choice`), times the refinement (sub-steps per base step; 1 unless a
  pilot measured it, :func:`nanofb.sim.simulation_cost`), plus ``RUN_SECONDS`` for the
  set-up and the result, plus per controller sample: ``SAMPLE_SECONDS +
  PATH_SAMPLE_SECONDS n_paths`` of Python for a Python controller (the slow path),
  ``COMPILED_SAMPLE_SECONDS`` per path on each thread for a compiled one, which runs inside
  the kernel (``WINDOW_SAMPLE_SECONDS`` for the window filter's, whose loop solve dominates).
  Measured on this project's 2-core machine (``benchmarks/bench_preflight.py``, process CPU
  time, which the other users of a shared machine do not inflate): 0.3-0.5 us per step,
  40 us + 50-65 us per path per sample for the Python ``paper`` estimator, 40 us per path
  per sample for the compiled one (6 to 40 us, depending on the design: the constant is their
  geometric mean). Without the pilot the refinement is unknown and the
  estimate a lower bound (``k_c = 1e6 N/m``: 13 sub-steps per base step; ``F_f2 = 1e3 nN``:
  250); :class:`RunGuard` still measures the real rate;
* travel in lattice periods ``(|x0| + v* t_end)/a``: beyond 1e10 periods the
  phase ``2 pi x/a`` of the lattice force keeps fewer than 6 digits.

:func:`check_cost` compares a cost (one run, or the sum of the runs of a
``validate`` or ``reproduce``) with the limits of :func:`nanofb._config.cost_limits`
and raises :class:`~nanofb._config.CostError` unless ``force`` is set; a run
estimated above ``notice_run_seconds`` says so on stderr when its progress bar
is on. :class:`RunGuard` does the same while a run goes, from the measured
rate: after a second of wall time, a run whose remaining time exceeds
``max_run_seconds`` stops with a :class:`CostError` (the refinement made it
costlier than estimated), and one above the notice threshold says so once.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from dataclasses import dataclass

from .._config import CostError, cost_limits, progress_enabled
from ._step_choice import COST_AVERAGED_STEP_S, COST_STEP_S, StepChoice

__all__ = ["RunCost", "run_cost", "check_cost", "default_stride", "RunGuard", "STEP_SECONDS",
           "SAMPLE_SECONDS", "PATH_SAMPLE_SECONDS", "COMPILED_SAMPLE_SECONDS", "WINDOW_SAMPLE_SECONDS",
           "RUN_SECONDS"]

#: Wall time of one base step of one path on one kernel thread [s] (module notes).
STEP_SECONDS = COST_STEP_S
#: Python time per controller sample [s], plus this much per path (module notes).
SAMPLE_SECONDS = 40e-6
PATH_SAMPLE_SECONDS = 50e-6
#: A compiled controller's step and the measurement noise, per path and sample on one thread [s];
#: the window filter's controllers (``paper``, ``paper-zoh``: the loop's root count and solve at
#: each sample) take ``WINDOW_SAMPLE_SECONDS`` (both measured, ``benchmarks/bench_preflight.py``).
COMPILED_SAMPLE_SECONDS = 0.3e-6
WINDOW_SAMPLE_SECONDS = 15e-6
#: Set-up and result of one run [s]: controller set-up, output arrays, dataset and provenance.
RUN_SECONDS = 0.01
#: Controllers that keep ``T/Ts`` filter samples per path.
WINDOW_CONTROLLERS = frozenset({"paper", "paper-zoh"})


@dataclass(frozen=True)
class RunCost:
    """Estimated cost of one run or of several (``a + b``).

    Attributes
    ----------
    label : str
        What is estimated (``"simulate paper-feedback (paper)"``, ``"validate ..."``).
    n_paths : int
        Paths (summed over runs).
    samples_per_path : float
        Controller samples per path (the largest of the runs).
    base_steps : float
        Base steps over all paths, before refinement.
    bytes : float
        Peak memory of the largest run [bytes].
    seconds : float
        Estimated wall time [s] (summed; a lower bound, see the module notes).
    lattice_periods : float
        Largest travel in lattice constants.
    dt : float
        Base step of the run [s] (the smallest of the runs), the one the run takes.
    """

    label: str
    n_paths: int
    samples_per_path: float
    base_steps: float
    bytes: float
    seconds: float
    lattice_periods: float
    dt: float = math.nan

    def __add__(self, other: RunCost) -> RunCost:
        return RunCost(label=self.label, n_paths=self.n_paths + other.n_paths,
                       samples_per_path=max(self.samples_per_path, other.samples_per_path),
                       base_steps=self.base_steps + other.base_steps, bytes=max(self.bytes, other.bytes),
                       seconds=self.seconds + other.seconds,
                       lattice_periods=max(self.lattice_periods, other.lattice_periods),
                       dt=min(self.dt, other.dt))

    def relabel(self, label: str) -> RunCost:
        """The same cost under another label."""
        return dataclasses.replace(self, label=label)


def default_stride(n_samples: int, target: int = 1000) -> int:
    """Samples per output: ``round(n_samples/target)`` if it divides, else the nearest divisor in ratio.

    The default output interval must divide the run whatever ``t_end/Ts`` is
    (``T = 1e-300 s`` used to fail with a ``save_every`` error nobody asked for).
    """
    n = int(n_samples)
    if n <= target:
        return 1
    simple = max(1, round(n / target))
    if n % simple == 0:
        return simple  # the rule before this function: kept wherever it divides
    want = n / target
    best, best_err = 1, math.inf
    i = 1
    while i * i <= n and i <= 10**6:  # beyond 1e12 samples (forced runs only) small divisors suffice
        if n % i == 0:
            for d in (i, n // i):
                err = abs(math.log(d / want))
                if err < best_err or (err == best_err and d < best):
                    best, best_err = d, err
        i += 1
    return best


def run_cost(
    *,
    label: str,
    n_paths: int,
    t_end: float,
    Ts: float,
    dt: float,
    stride: int | None,
    window_samples: float,
    feedback: bool,
    threads: int,
    lattice_periods: float,
    compiled: bool = False,
    choice: StepChoice | None = None,
    refinement: float = 1.0,
) -> RunCost:
    """Cost of one ensemble from its resolved settings (see the module notes).

    Parameters
    ----------
    label : str
        Names the run in messages.
    n_paths : int
    t_end, Ts, dt : float
        Duration, controller period and base step [s].
    stride : int or None
        Samples per output (``None``: about 1000 outputs).
    window_samples : float
        Filter samples the controller keeps per path (``T/Ts`` for ``paper``, else 0).
    feedback : bool
        Whether the controller runs at every sample (else once per output).
    threads : int
        Kernel threads.
    lattice_periods : float
        Travel ``(|x0| + v* t_end)/a``.
    compiled : bool
        Whether the controller runs compiled inside the kernel (else from Python at each sample).
    choice : StepChoice or None
        The step choice (its regime sets the cost of a step); ``None``: a plain step.
    refinement : float
        Steps taken per base step (measured by a pilot; 1: none known).
    """
    n_samples = t_end / Ts
    steps = n_paths * t_end / dt
    if stride is None:
        stride = max(1.0, n_samples / 1000.0)
    n_save = n_samples / stride + 1
    memory = 3 * 6 * 8.0 * n_paths * n_save + 8.0 * window_samples * (n_paths + 1)
    cores = max(1, min(int(threads), int(n_paths)))
    calls = n_samples if feedback else n_save
    averaged = choice is not None and choice.regime == "noise-averaged"
    per_step = COST_AVERAGED_STEP_S if averaged else STEP_SECONDS
    kernel = steps * max(1.0, refinement) * per_step
    if compiled:
        per_sample = WINDOW_SAMPLE_SECONDS if window_samples > 0 else COMPILED_SAMPLE_SECONDS
        control = calls * n_paths * per_sample / cores
    else:
        control = calls * (SAMPLE_SECONDS + PATH_SAMPLE_SECONDS * n_paths)
    seconds = RUN_SECONDS + kernel / cores + control
    return RunCost(label=label, n_paths=int(n_paths), samples_per_path=n_samples, base_steps=steps,
                   bytes=memory, seconds=seconds, lattice_periods=lattice_periods, dt=float(dt))


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.3g} s"
    if seconds < 7200:
        return f"{seconds / 60:.3g} min"
    if seconds < 2 * 86400:
        return f"{seconds / 3600:.3g} h"
    return f"{seconds / 86400:.3g} days"


def _size(n: float) -> str:
    for unit, scale in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{n:.0f} bytes"


def check_cost(cost: RunCost, *, force: bool = False, progress: bool | None = None) -> None:
    """Refuse a run whose estimated cost exceeds :func:`nanofb._config.cost_limits`, unless ``force``.

    Parameters
    ----------
    cost : RunCost
        One run, or the sum of the runs of a validation or reproduction.
    force : bool
        Run anyway (``--force``).
    progress : bool or None
        A run above ``notice_run_seconds`` says so on stderr when the progress
        bars are on (:func:`nanofb._config.progress_enabled`).

    Raises
    ------
    CostError
        Naming every limit exceeded and the override.
    """
    limits = cost_limits()
    over = []
    if cost.samples_per_path > limits["max_samples"]:
        over.append(f"{cost.samples_per_path:.3g} controller samples per path > {limits['max_samples']:.3g}")
    if cost.bytes > limits["max_run_bytes"]:
        over.append(f"{_size(cost.bytes)} of memory > {_size(limits['max_run_bytes'])}")
    if cost.seconds > limits["max_run_seconds"]:
        over.append(f"about {_duration(cost.seconds)} ({cost.base_steps:.3g} base steps) > "
                    f"{_duration(limits['max_run_seconds'])}")
    if cost.lattice_periods > limits["max_lattice_periods"]:
        over.append(f"a travel of {cost.lattice_periods:.3g} lattice periods > "
                    f"{limits['max_lattice_periods']:.3g} (the lattice phase loses its digits)")
    if over and not force:
        raise CostError(f"{cost.label} needs " + ", ".join(over))
    if cost.seconds > limits["notice_run_seconds"] and progress_enabled(progress):
        print(f"nanofb: {cost.label}: about {_duration(cost.seconds)} estimated "
              f"({cost.base_steps:.3g} base steps)", file=sys.stderr, flush=True)


class RunGuard:
    """The pre-flight while a run goes: stop or announce a run slower than its estimate.

    Call :meth:`tick` with the samples done so far (cheap: it looks at the
    clock at most once a second of wall time).
    """

    def __init__(self, label: str, n_samples: int, *, force: bool, progress: bool | None):
        self.label, self.n, self.force = label, n_samples, force
        self.progress = progress_enabled(progress)
        self.limits = cost_limits()
        self.t0 = time.perf_counter()
        self.next_check = self.t0 + 1.0
        self.noticed = False
        self.last: tuple[float, int] | None = None  # (time, samples done) at the previous check

    def tick(self, done: int) -> None:
        """Check the measured rate after ``done`` of the samples.

        Raises
        ------
        CostError
            When the remaining time exceeds ``max_run_seconds`` (unless forced).
        """
        now = time.perf_counter()
        if now < self.next_check or done <= 0:
            return
        self.next_check = now + 1.0
        elapsed = now - self.t0
        remaining = elapsed * (self.n - done) / done
        last, self.last = self.last, (now, done)
        if last is None or done <= last[1]:
            return  # the recent rate needs two checks (the first samples may be the slow ones)
        recent = (now - last[0]) * (self.n - done) / (done - last[1])
        remaining = min(remaining, recent)
        if remaining > self.limits["max_run_seconds"] and not self.force:
            raise CostError(f"{self.label}: {100 * done / self.n:.2g} % of the samples took "
                            f"{_duration(elapsed)}, the rest would take about {_duration(remaining)} > "
                            f"{_duration(self.limits['max_run_seconds'])} (step refinement)")
        if remaining > self.limits["notice_run_seconds"] and self.progress and not self.noticed:
            self.noticed = True
            print(f"nanofb: {self.label}: slower than estimated, about {_duration(remaining)} to go "
                  "(the steps are refined: a stiff lattice or fast slips)", file=sys.stderr, flush=True)
