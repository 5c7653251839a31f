"""``nanofb export``: the JSON document (schema, exact numbers) and its reload into python-control.

* The document's numbers are the compiled kernel's: every slot of the parameter array the
  simulator builds for the same controller (``ControllerEntry.compiled_setup``) is found, equal,
  in the document (JSON writes float reprs, which round-trip exactly).
* ``load_statespace`` (the linear part: no lattice terms) against the C of the same document's
  linear part (:func:`nanofb.export.linear_part`, the reference arithmetic), on a force trace
  recorded from a run: per sample from the C's own state (the stand-alone ``direct`` and
  ``kalman`` replays are unstable, ``u_k`` depending on ``u_{k-1}`` with gain about ``-k_x/k_c``,
  so a free run would amplify rounding), and, for the stable ``paper`` window, over the whole
  trace with ``control.forced_response``. Bound 1e-12 relative (1e-15 nm floor).
"""

import json
from dataclasses import replace

import control
import numpy as np
import pytest
from test_export_c import PN, WF, WN, build, needs_cc, record, run

from nanofb import PRESETS, DesignError
from nanofb.export import (
    SCHEMA,
    SCHEMA_VERSION,
    c_source,
    check_document,
    controller_document,
    export_controller,
    linear_matrices,
    linear_part,
    load_statespace,
)
from nanofb.sim import controller_factory

PRESETS_WN = PRESETS["weak-noise"]


def _entry(name, options):
    return controller_factory(name, **options)


@pytest.mark.parametrize("design, name, options", [
    (PN, "paper", {}), (PN, "paper-zoh", {}), (WN, "direct", {"tau": 1e-3}), (WF, "kalman", {}),
    (WN, "kalman", {"disturbance": 1e-3, "feedforward": False}),
])
def test_document_holds_the_kernel_numbers(tmp_path, design, name, options):
    entry = _entry(name, options)
    path = tmp_path / "c.json"
    export_controller(design, path, controller=entry)
    doc = json.loads(path.read_text())
    assert doc == controller_document(design, controller=entry)  # exact round trip
    assert doc["schema"] == SCHEMA and doc["schema_version"] == SCHEMA_VERSION
    assert doc["sample_period"] == {"value": design.controller.sample_period, "unit": "s"}
    assert [i["unit"] for i in doc["inputs"]] == ["nN", "1"] and doc["outputs"][0]["unit"] == "nm"
    params, _ = entry.compiled_setup(design, Ts=design.controller.sample_period)
    numbers = []

    def walk(v):
        if isinstance(v, dict):
            for w in v.values():
                walk(w)
        elif isinstance(v, list):
            for w in v:
                walk(w)
        elif isinstance(v, float | int) and not isinstance(v, bool):
            numbers.append(float(v))

    walk({k: doc[k] for k in ("law", "estimator_parameters", "initial", "sample_period")})
    have = set(numbers)
    # the root-count constants (H, period) feed a diagnostic only, not the command
    skip = {10 + 5, 10 + 6} if name in ("paper", "paper-zoh") else set()
    missing = [(i, p) for i, p in enumerate(params) if i not in skip and float(p) not in have]
    assert not missing


def test_exact_literals_in_the_c():
    doc = controller_document(WF, controller="kalman")
    src = c_source(doc)
    for v in doc["estimator_parameters"]["L"]:
        assert f"NFB_LIT({v!r})" in src


def test_unrealizable_and_bad_documents_are_one_line_errors(tmp_path):
    for name in ("ideal", "analysis", "open-loop"):
        with pytest.raises(DesignError, match="cannot be exported"):
            controller_document(PN, controller=name)
    doc = controller_document(PN)
    with pytest.raises(DesignError, match="schema_version 2 is not supported"):
        check_document({**doc, "schema_version": 2}, "f.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(DesignError, match="bad.json: is not JSON") as err:
        load_statespace(bad)
    assert "\n" not in str(err.value)
    (tmp_path / "other.json").write_text(json.dumps({"schema": "x"}))
    with pytest.raises(DesignError, match="is not a nanofb.controller document"):
        load_statespace(tmp_path / "other.json")


def _ss_state(doc, cstate, k):
    """The StateSpace state (``linear_matrices`` order) from the C state after ``k`` samples."""
    est, base = doc["estimator_parameters"], doc["estimator"]
    head = list(cstate[:3])
    if base == "paper":
        N = int(est["N"])
        buf = cstate[5:5 + N]
        extra = [buf[(k - (j - 1)) % N] for j in range(1, N)]
    elif base == "direct":
        extra = [cstate[4]] if est["beta"] != 0.0 else []
    else:
        extra = list(cstate[4:4 + int(est["n"])])
    return np.array(head + extra + [1.0])


LINEAR = [
    (PN, "paper", {}),                                   # the linear part drops the feed-forward
    (WN, "direct", {"feedforward": False}),
    (WN, "direct", {"tau": 5e-3, "feedforward": False}),
    (WN, "kalman", {"disturbance": 1e-3, "feedforward": False}),  # and the filter's lattice input
]


@needs_cc
@pytest.mark.parametrize("design, name, options", LINEAR)
def test_statespace_reload_matches_the_linear_part(tmp_path, design, name, options):
    F, _ = record(design, name, t_end=0.15, **options)
    doc = controller_document(design, controller=_entry(name, options))
    path = tmp_path / "c.json"
    export_controller(design, path, controller=_entry(name, options), format="python-control")
    sys_, x0, u0 = load_statespace(path, initial=True)
    assert isinstance(sys_, control.StateSpace) and sys_.dt == design.controller.sample_period
    assert sys_.input_labels == ["F_m", "x_star"] and sys_.output_labels == ["u"]
    assert not set(sys_.state_labels) & {"F_m", "x_star", "u", "x"}
    lin = linear_part(doc)
    u_c, states = run(build(tmp_path, lin), [repr(float(f)) for f in F])
    Ts, vs = lin["law"]["Ts"], lin["law"]["v_star"]
    xs = vs * (np.arange(1, len(F) + 1) * Ts)
    assert u0 == u_c[0]
    np.testing.assert_allclose(x0, _ss_state(lin, states[0], 0), rtol=0, atol=0)
    A, B, C, D = (np.asarray(getattr(sys_, k)) for k in "ABCD")

    def close(a, b):
        assert np.all(np.abs(a - b) <= np.maximum(1e-12 * np.abs(b), 1e-15)), float(np.abs(a - b).max())

    for k in range(len(F)):  # one sample from the C's state
        z, w = _ss_state(lin, states[k], k), np.array([F[k], xs[k]])
        close((C @ z + D @ w)[0], u_c[k + 1])
        close(A @ z + B @ w, _ss_state(lin, states[k + 1], k + 1))
    if name == "paper":  # stable stand-alone: the whole trace in one forced response
        resp = control.forced_response(sys_, T=np.arange(len(F)) * Ts, U=np.vstack([F, xs]), X0=x0)
        close(np.asarray(resp.outputs).ravel(), u_c[1:])


def test_linear_matrices_in_closed_form():
    # direct without low-pass and without feed-forward, by hand: state (u_prev, q, e_prev, one)
    d = WN
    doc = controller_document(d, controller=controller_factory("direct", feedforward=False))
    m = linear_matrices(doc)
    kc, kx, kI, Ts = d.plant.k_c, d.controller.k_x, d.controller.k_I, d.controller.sample_period
    Fm = doc["law"]["F_mean"]
    # e = u_prev - F/kc - x*; q' = q + Ts/2 (e_prev + e); u = x* + (F_mean - kx e - kI q')/kc
    g = -(kx + kI * Ts / 2) / kc
    C = [g, -kI / kc, -kI * Ts / 2 / kc, Fm / kc]
    D = [-g / kc, 1 - g]
    np.testing.assert_allclose(m["C"][0], C, rtol=1e-14)
    np.testing.assert_allclose(m["D"][0], D, rtol=1e-14)
    assert m["states"] == ["u_prev", "q", "e_prev", "one"]
    np.testing.assert_allclose(m["A"][2], [1, 0, 0, 0], rtol=1e-14)  # e_prev' = e
    np.testing.assert_allclose(m["B"][2], [-1 / kc, -1], rtol=1e-14)


@needs_cc
def test_paper_zoh_and_float32_sources_compile(tmp_path):
    for design, name in ((PN, "paper-zoh"), (replace(WN, name="w"), "kalman")):
        doc = controller_document(design, controller=name)
        for f32 in (False, True):
            u, _ = run(build(tmp_path, doc, float32=f32), ["10.0", "10.5"])
            assert u.shape == (3,) and np.all(np.isfinite(u))


def test_cli_export_formats_and_errors(tmp_path, capsys):
    from nanofb.cli import main

    for fmt in ("json", "c", "python-control"):
        out = tmp_path / f"ctrl.{fmt}"
        assert main(["export", "preset:weak-noise", "--format", fmt, "-o", str(out)]) == 0
        text = out.read_text()
        assert ("nanofb_step" in text) == (fmt == "c")
    doc = json.loads((tmp_path / "ctrl.json").read_text())
    assert doc == controller_document(PRESETS_WN)
    assert isinstance(load_statespace(tmp_path / "ctrl.python-control"), control.StateSpace)
    capsys.readouterr()
    assert main(["export", "preset:weak-noise"]) == 0  # stdout
    assert json.loads(capsys.readouterr().out)["design"] == "weak-noise"
    assert main(["export", "preset:nope"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("nanofb export: error:") and "nope" in err and "\n" not in err
    assert main(["export", "preset:weak-noise", "-o", str(tmp_path / "no" / "dir.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("nanofb export: error: -o:") and "\n" not in err
