"""``nanofb export``: the exported C controller, driven by a force trace recorded from a nanofb run,
reproduces the simulator's command sequence; the float32 build's deviation is bounded.

Recording: the per-sample Python reference controllers (bit-identical to the compiled kernel,
``tests/test_sim_kernel_controllers.py``) are wrapped to record each measurement ``F_m,k`` and
command ``u_k``; the test also requires the recorded commands to equal the compiled kernel's
(``save_every = Ts``), so the trace is the kernel's. Bound for the double build: 1e-12 relative
with a 1e-15 nm floor (in practice the C performs the kernel's operations in its order, compiled
with ``-ffp-contract=off``, and agrees bit for bit). The stand-alone replay of ``direct``,
``kalman`` and ``paper-zoh`` is unstable (``u_k`` depends on ``u_{k-1}`` with gain about
``-k_x/k_c = -5``; the plant closes that loop in a run), so a float32 build cannot follow a long
recorded trace; its deviation is measured per sample, from the double state (lockstep): the
bound is float32 epsilon times the signal's scale times the law's gain (module ``_bound``).
"""

import functools
import math
import shutil
import subprocess
from dataclasses import replace

import numpy as np
import pytest

from nanofb import PRESETS
from nanofb.export import c_source, controller_document
from nanofb.sim import CONTROLLERS, controller_factory, simulate

CC = shutil.which("cc") or shutil.which("gcc")
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler (cc) on this machine")
PN = PRESETS["paper-feedback"]
WN = replace(PRESETS["weak-noise"], initial=replace(PRESETS["weak-noise"].initial, dxhat0=0.2))
WF = PRESETS["weak-noise-fast"]

DRIVER = r"""
#include <stdio.h>
#include <string.h>
#include "controller.h"
int main(int argc, char **argv)
{
    int lock = argc > 1 && strcmp(argv[1], "lockstep") == 0;
    nanofb_state s;
    double F, v;
    long k;
    nanofb_real u = nanofb_init(&s);
    printf("%.17g", (double)u);
    for (int i = 0; i < NANOFB_NX; ++i) printf(" %.17g", (double)s.x[i]);
    printf("\n");
    while (scanf("%lf", &F) == 1) {
        if (lock) {
            for (int i = 0; i < NANOFB_NX; ++i) {
                if (scanf("%lf", &v) != 1) return 2;
                s.x[i] = (nanofb_real)v;
            }
            if (scanf("%ld", &k) != 1) return 2;
            s.k = k;
        }
        u = nanofb_step(&s, (nanofb_real)F);
        printf("%.17g", (double)u);
        for (int i = 0; i < NANOFB_NX; ++i) printf(" %.17g", (double)s.x[i]);
        printf("\n");
    }
    return 0;
}
"""


def record(design, name, *, t_end, seed=5, **options):
    """``(F_m[1..n], u[0..n])`` of one path: the Python reference recorded, checked against the kernel."""
    return _record(design, name, t_end, seed, tuple(options.items()))


@functools.lru_cache(maxsize=32)
def _record(design, name, t_end, seed, items):
    options = dict(items)
    entry = controller_factory(name, **options) if options else CONTROLLERS[name]
    F, U = [], []

    def factory(design, *, Ts, n_paths):
        ctrl = entry.python_controller(design, Ts=Ts, n_paths=n_paths)
        start, sample = ctrl.start, ctrl.sample

        def rec_start(x0):
            u = start(x0)
            U.append(float(u[0]))
            return u

        def rec_sample(y):
            F.append(float(y.F_m[0]))
            u = sample(y)
            U.append(float(u[0]))
            return u

        ctrl.start, ctrl.sample = rec_start, rec_sample
        return ctrl

    Ts = design.controller.sample_period
    kw = dict(t_end=t_end, n_paths=1, seed=seed, save_every=Ts, progress=False)
    rec = simulate(design, controller=factory, **kw)
    kernel = simulate(design, controller=entry, controller_impl="compiled", **kw)
    assert rec.success and kernel.success
    u_kernel = kernel.ds["u"].values[0]
    np.testing.assert_array_equal(np.array(U), u_kernel)  # the recorded commands are the kernel's
    return np.array(F), u_kernel


def build(tmp_path, doc, *, float32=False):
    (tmp_path / "controller.h").write_text(c_source(doc))
    (tmp_path / "driver.c").write_text(DRIVER)
    exe = tmp_path / ("ctrl32" if float32 else "ctrl64")
    cmd = [CC, "-O2", "-ffp-contract=off", "-std=c99", "-Wall", "-Werror", "-o", str(exe),
           str(tmp_path / "driver.c"), "-lm"] + (["-DNANOFB_FLOAT32"] if float32 else [])
    subprocess.run(cmd, check=True, capture_output=True, text=True, cwd=tmp_path)
    return exe


def run(exe, lines, *args):
    out = subprocess.run([str(exe), *args], input="\n".join(lines) + "\n", capture_output=True, text=True,
                         check=True, timeout=60)
    rows = np.array([[float(v) for v in ln.split()] for ln in out.stdout.splitlines()])
    return rows[:, 0], rows[:, 1:]


def assert_close(u_c, u_kernel):
    err = np.abs(u_c - u_kernel)
    assert np.all(err <= np.maximum(1e-12 * np.abs(u_kernel), 1e-15)), float(err.max())


# runs that stay up for the horizon (paper-zoh diverges within samples, direct with the held
# feed-forward at Ts = 1 ms too: docs/analysis.md section 9; their C is built in test_export_json)
CASES = [
    ("paper", PN, {}),                      # the loop with ~40 roots: the nearest-root search in C
    ("paper", WN, {"feedforward": False}),
    ("direct", WN, {"feedforward": False}),
    ("direct", WN, {"tau": 5e-3, "feedforward": False}),
    ("kalman", WF, {}),                     # Ts = 50 us (0.05 s: 1000 samples)
    ("kalman", WN, {"disturbance": 1e-3, "feedforward": False}),
]


@needs_cc
@pytest.mark.parametrize("name, design, options", CASES)
def test_c_export_reproduces_the_kernel(tmp_path, name, design, options):
    t_end = 0.05 if design is WF else 0.15  # a window re-summation at k = 100 (Ts = 1 ms)
    F, u_kernel = record(design, name, t_end=t_end, **options)
    entry = controller_factory(name, **options) if options else name
    doc = controller_document(design, controller=entry)
    exe = build(tmp_path, doc)
    u_c, _ = run(exe, [repr(float(f)) for f in F])
    assert u_c.shape == u_kernel.shape
    assert_close(u_c, u_kernel)


def _bound(doc, F, u, states):
    """Per-sample float32 deviation bound: ``c eps32 G S`` [nm].

    ``S``: the scale of the positions one sample combines, the largest of ``|u|``, ``|xhat|``,
    ``|F_m|/k_c``, ``x* = v* t`` and ``F_mean/k_c``; ``G = 1 + (k_x + k_I Ts + 2 pi F_ff/a)/k_c``, the
    law's gain from the estimate to the command (a rounding of the estimate reaches ``u``
    through it); ``c = 64`` roundings (the Kalman prediction sums 3 products of 3 terms plus 2
    inputs; the window's O(1) update 3 terms, its re-summation N terms with weights below 1
    and the gain ``Ts c/T`` scaling the sum back to a force, so again a few roundings of ``|F_m|``).
    """
    law = doc["law"]
    kc = law["k_c"]
    G = 1.0 + (law["k_x"] + law["k_I"] * law["Ts"] + 2 * math.pi * law["F_ff"] / law["a"]) / kc
    t_end = len(F) * law["Ts"]
    S = max(np.abs(u).max(), np.abs(states[:, 3]).max(), np.abs(F).max() / kc, law["v_star"] * t_end,
            abs(law["F_mean"]) / kc)
    return 64 * np.finfo(np.float32).eps * G * S


@needs_cc
@pytest.mark.parametrize("name, design, options", [CASES[0], CASES[1], CASES[2], CASES[4], CASES[5]])
def test_float32_build_per_sample_deviation(tmp_path, name, design, options):
    F, u_kernel = record(design, name, t_end=0.05 if design is WF else 0.15, **options)
    entry = controller_factory(name, **options) if options else name
    doc = controller_document(design, controller=entry)
    u64, states = run(build(tmp_path, doc), [repr(float(f)) for f in F])
    lines = [" ".join([repr(float(F[k]))] + [repr(float(v)) for v in states[k]] + [str(k)])
             for k in range(len(F))]
    u32, _ = run(build(tmp_path, doc, float32=True), lines, "lockstep")
    dev = np.abs(u32[1:] - u64[1:])
    bound = _bound(doc, F, u64, states)
    print(f"{name} {options}: float32 per-sample deviation max {dev.max():.3g} nm, bound {bound:.3g} nm")
    assert dev.max() <= bound
    assert dev.max() > 0  # the float32 build does compute in float32
