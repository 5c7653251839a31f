"""Report section: the noise level at which the paper's trajectory figures become possible.

A sweep (:func:`nanofb.sweep.sweep`) of the stick-slip index over ``D_xi`` for the two open-loop
presets and for the ``paper`` controller. The paper's open-loop figure shows a sawtooth at
``F_f2 = 15 nN`` beside smooth sliding at ``0.25 nN``; the noise levels at which the simulator
shows both bracket the noise of the paper's simulation, against its stated ``sqrt(D_xi) = 0.1
nN s^1/2``. Cells are stored in the report folder (:class:`nanofb.sweep.CellStore`), so a rerun
with the same settings reuses them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .._params import Design
from ..sweep import STICK_SLIP_FLAGS, SweepAxis, sweep
from ..validate import STICK_SLIP_THRESHOLD
from ._markdown import md_table

__all__ = [
    "NoiseSweepPlan",
    "NOISE_PLAN",
    "NOISE_PLAN_QUICK",
    "figure_verdicts",
    "effective_noise",
    "noise_section",
]


@dataclass(frozen=True)
class NoiseSweepPlan:
    """Grids and run sizes of the noise sweeps.

    Attributes
    ----------
    smooth, sticky, paper : tuple of float
        ``D_xi`` values [nN^2 s] of the ``F_f2 = 0.25 nN`` and ``15 nN`` open loops and of the
        ``paper`` controller.
    n_paths : int
        Paths per cell.
    t_end : dict
        Duration [s] per sweep; the window is its last ``window`` seconds.
    window : dict
        Length [s] of the stationary window per sweep (after the pinned start: the tip is pinned
        until the push reaches F_creep, ~3.7 s at 0.25 nN, ~8 s at 15 nN, 1.85 s under `paper`).
    """

    smooth: tuple[float, ...]
    sticky: tuple[float, ...]
    paper: tuple[float, ...]
    n_paths: int = 6
    t_end: tuple[tuple[str, float], ...] = (("smooth", 8.0), ("sticky", 12.0), ("paper", 4.0))
    window: tuple[tuple[str, float], ...] = (("smooth", 3.0), ("sticky", 3.0), ("paper", 2.0))

    def __post_init__(self) -> None:
        for name in ("smooth", "sticky", "paper"):
            vals = getattr(self, name)
            if (
                not vals
                or any(v <= 0 for v in vals)
                or any(b <= a for a, b in zip(vals, vals[1:], strict=False))
            ):
                raise ValueError(f"NoiseSweepPlan.{name}: need increasing positive D_xi values, got {vals!r}")
        if self.n_paths < 2:
            raise ValueError(f"NoiseSweepPlan.n_paths must be >= 2, got {self.n_paths!r}")

    def size(self, name: str) -> tuple[float, tuple[float, float]]:
        """``(t_end, window)`` of sweep ``name``."""
        t_end, w = dict(self.t_end)[name], dict(self.window)[name]
        return t_end, (t_end - w, t_end)


#: The report's default grids (cheap cells only: above ~1.5e-5 nN^2 s the 15 nN tip is "hot" and its
#: step drops to ~1e-8 s, thousands of times the cost of a cell here).
NOISE_PLAN = NoiseSweepPlan(
    smooth=(1e-9, 1e-8, 1e-7, 3e-7, 1e-6, 1e-5),
    sticky=(1e-8, 1e-7, 1e-6),
    paper=(1e-8, 1e-7, 1e-6, 1e-5),
)
#: ``--quick``: fewer cells.
NOISE_PLAN_QUICK = NoiseSweepPlan(smooth=(1e-7, 3e-7), sticky=(1e-7,), paper=(1e-6,))


def figure_verdicts(smooth: dict[float, int], sticky: dict[float, int]) -> dict[float, bool | None]:
    """Per ``D_xi``: whether the open-loop figure (sawtooth at 15 nN, smooth at 0.25 nN) appears.

    Parameters
    ----------
    smooth, sticky : dict
        ``D_xi`` -> stick-slip flag of :data:`nanofb.sweep.STICK_SLIP_FLAGS` (1 present, 0 absent,
        -1 undecided, -2 not evaluated).

    Returns
    -------
    dict
        ``True`` where the sticky case sticks and slips and the smooth one does not, ``False``
        where either contradicts the figure, ``None`` where neither contradicts but one is
        undecided; only at values of both grids, or where one alone already contradicts.
    """
    out: dict[float, bool | None] = {}
    for d in sorted(set(smooth) | set(sticky)):
        s, k = smooth.get(d), sticky.get(d)
        if s == 1 or k == 0:
            out[d] = False
        elif s == 0 and k == 1:
            out[d] = True
        elif s is not None and k is not None:
            out[d] = None
    return out


def effective_noise(verdicts: dict[float, bool | None]) -> dict[str, Any]:
    """The bracket of ``D_xi`` below which the paper's figure appears.

    ``below`` is the largest ``D_xi`` at which the figure appears with every smaller value of
    ``verdicts`` also showing it; ``above`` the next value (where it does not, or is undecided).
    The estimate is their geometric mean, its uncertainty the half-width of the bracket as a
    factor (``sqrt(above/below)``).

    Returns
    -------
    dict
        ``below``, ``above`` (None when the bracket is open), ``estimate``, ``factor``, and the
        same for ``sqrt(D_xi)`` (``sqrt_estimate``, ``sqrt_below``, ``sqrt_above``) [nN s^1/2].
    """
    below = above = None
    for d in sorted(verdicts):
        if verdicts[d] is True and above is None:
            below = d
        elif above is None:
            above = d
    out: dict[str, Any] = {"below": below, "above": above, "estimate": None, "factor": None}
    if below is not None and above is not None:
        out["estimate"] = math.sqrt(below * above)
        out["factor"] = math.sqrt(above / below)
    for k in ("below", "above", "estimate"):
        out[f"sqrt_{k}"] = None if out[k] is None else math.sqrt(out[k])
    return out


def _run(
    design: Design,
    controller: str,
    values: tuple[float, ...],
    plan: NoiseSweepPlan,
    name: str,
    seed: int,
    store: Path,
) -> list[dict[str, Any]]:
    t_end, window = plan.size(name)
    res = sweep(
        design,
        x=SweepAxis("plant.D_xi", values, log=True),
        controller=controller,
        n_paths=plan.n_paths,
        t_end=t_end,
        seed=seed,
        window=window,
        store=store,
        progress=False,
    )
    ds = res.ds
    cells = []
    for i, d in enumerate(values):
        c = ds.isel({"plant.D_xi": i})
        cells.append(
            {
                "D_xi": d,
                "index": float(c["stick_slip_index"]),
                "noise_floor": float(c["stick_slip_noise_floor"]),
                "flag": int(c["stick_slip"]),
                "mean_error_nm": float(c["mean_error"]),
                "failure": str(c["failure"].values),
                "wall_s": float(c["wall_time"]),
            }
        )
    return cells


def _flag_text(flag: int) -> str:
    return {1: "stick-slip", 0: "no stick-slip", -1: "undecidable", -2: "not evaluated"}[flag]


def _table_rows(
    cells: dict[str, list[dict[str, Any]]],
    extra_points: dict[str, dict[float, dict[str, Any]]],
    verdicts: dict[float, bool | None],
) -> list[list[str]]:
    """One row per ``D_xi`` of the sweeps and the regime runs: each sweep's index and the verdict."""
    rows = []
    all_d = sorted(
        {c["D_xi"] for cs in cells.values() for c in cs} | {d for pts in extra_points.values() for d in pts}
    )
    for d in all_d:
        row = [f"{d:.3g}", f"{math.sqrt(d):.3g}"]
        for name in ("sticky", "smooth", "paper"):
            c = next((c for c in cells[name] if c["D_xi"] == d), None)
            p = extra_points.get(name, {}).get(d)
            if c is not None and not c["failure"]:
                row.append(f"{c['index']:.3g} (floor {c['noise_floor']:.2g}): {_flag_text(c['flag'])}")
            elif c is not None:
                row.append(f"no statistics: {c['failure']}")
            elif p is not None:
                row.append(
                    f"{p['index']:.3g} (floor {p['noise_floor']:.2g}): {_flag_text(p['flag'])} [{p['note']}]"
                )
            else:
                row.append("-")
        v = verdicts.get(d)
        row.append({True: "**yes**", False: "no", None: "undecidable"}[v] if d in verdicts else "-")
        rows.append(row)
    return rows


def _statement(eff: dict[str, Any], paper_D_xi: float) -> str:
    """The bracket of the paper's effective noise in one sentence."""
    if eff["below"] is not None and eff["above"] is not None:
        return (
            f"The paper's open-loop figure (a sawtooth at 15 nN beside smooth sliding at 0.25 nN) "
            f"appears for D_xi <= {eff['below']:.3g} nN^2 s and not from {eff['above']:.3g} nN^2 s on: "
            f"its simulation had sqrt(D_xi) ~ {eff['sqrt_estimate']:.2g} nN s^1/2 (between "
            f"{eff['sqrt_below']:.2g} and {eff['sqrt_above']:.2g}), "
            f"{math.sqrt(paper_D_xi) / eff['sqrt_estimate']:.3g} times below the stated "
            f"{math.sqrt(paper_D_xi):.2g} nN s^1/2."
        )
    if eff["below"] is not None:
        return (
            f"The paper's open-loop figure appears at every swept D_xi up to {eff['below']:.3g} nN^2 s; "
            "the sweep finds no upper end (more cells are needed)."
        )
    return "The paper's open-loop figure appears at no swept D_xi > 0."


def noise_section(
    designs: dict[str, Design],
    extra_points: dict[str, dict[float, dict[str, Any]]],
    plan: NoiseSweepPlan,
    *,
    seed: int,
    store: Path,
    paper_D_xi: float,
) -> tuple[str, dict[str, Any]]:
    """Sweep the stick-slip index over ``D_xi`` and bracket the noise of the paper's figures.

    Parameters
    ----------
    designs : dict
        ``smooth``, ``sticky`` (open-loop presets) and ``feedback`` (the ``paper`` controller's).
    extra_points : dict
        Per sweep name, ``D_xi`` -> ``{"index", "noise_floor", "flag", "n_paths", "note"}`` from the
        report's own regime runs (weak noise, the paper's noise), shown in the same table.
    plan : NoiseSweepPlan
    seed : int
    store : Path
        Cell store folder (reused by a rerun with the same settings).
    paper_D_xi : float
        The paper's stated ``D_xi`` (of its presets) [nN^2 s].

    Returns
    -------
    (str, dict)
        Markdown and the numbers: ``cells`` per sweep, ``verdicts``, ``effective`` (of
        :func:`effective_noise`).
    """
    specs = {
        "smooth": ("smooth", "open-loop", plan.smooth),
        "sticky": ("sticky", "open-loop", plan.sticky),
        "paper": ("feedback", "paper", plan.paper),
    }
    cells = {
        name: _run(designs[key], ctrl, vals, plan, name, seed, store)
        for name, (key, ctrl, vals) in specs.items()
    }
    flags = {name: {c["D_xi"]: c["flag"] for c in cs} for name, cs in cells.items()}
    for name, pts in extra_points.items():
        for d, p in pts.items():
            flags[name].setdefault(d, p["flag"])
    verdicts = figure_verdicts(flags["smooth"], flags["sticky"])
    eff = effective_noise({d: v for d, v in verdicts.items() if d > 0})
    rows = _table_rows(cells, extra_points, verdicts)
    t_s, w_s = plan.size("sticky")
    t_m, w_m = plan.size("smooth")
    t_p, w_p = plan.size("paper")
    stated = _statement(eff, paper_D_xi)
    ends = _bracket_ends(cells, eff)
    md = [
        '<a id="noise"></a>',
        "## The paper's effective noise",
        "",
        "At the paper's stated noise every stick-slip verdict is undecidable, yet the paper's figures show a "
        "clean sawtooth and smooth sliding. A sweep of the stick-slip index over D_xi (`nanofb.sweep`, "
        f"{plan.n_paths} paths per cell, seed {seed}, common random numbers) finds where they appear. "
        "Windows: "
        f"15 nN open loop {w_s[0]:g}-{w_s[1]:g} s of {t_s:g} s, 0.25 nN {w_m[0]:g}-{w_m[1]:g} s of {t_m:g} "
        "s, "
        f"`paper` controller {w_p[0]:g}-{w_p[1]:g} s of {t_p:g} s (each after its pinned start). "
        f"Index: max windowed velocity of the mean path / v* (stick-slip above {STICK_SLIP_THRESHOLD:g}); "
        "floor: its standard error from the spread between paths. Rows in [brackets] are the report's own "
        "regime runs.",
        "",
        md_table(
            [
                "D_xi [nN^2 s]",
                "sqrt(D_xi) [nN s^1/2]",
                "15 nN open loop",
                "0.25 nN open loop",
                "`paper` controller",
                "paper's figure?",
            ],
            rows,
        ),
        "",
        stated + ends,
        "",
        *_observations(cells),
        "Cells above ~1.5e-5 nN^2 s are not run: the 15 nN tip is hot there and the simulator's step "
        "drops to ~1e-8 s (`nanofb.sim.choose_step`), thousands of times the cost of a cell here.",
        "",
    ]
    numbers = {
        "cells": cells,
        "verdicts": {str(k): v for k, v in verdicts.items()},
        "effective": eff,
        "paper_D_xi": paper_D_xi,
        "statement": stated,
        "flags": {k: {str(d): f for d, f in v.items()} for k, v in flags.items()},
        "flag_meanings": STICK_SLIP_FLAGS,
    }
    return "\n".join(md), numbers


def _bracket_ends(cells: dict[str, list[dict[str, Any]]], eff: dict[str, Any]) -> str:
    """How far the deciding indices at the bracket's ends lie from the threshold, in noise floors."""
    parts, dists = [], []
    for key in ("below", "above"):
        for name, label in (("smooth", "0.25 nN"), ("sticky", "15 nN")):
            c = next((c for c in cells[name] if c["D_xi"] == eff[key] and not c["failure"]), None)
            if c is not None and c["noise_floor"] > 0:
                dists.append(abs(c["index"] - STICK_SLIP_THRESHOLD) / c["noise_floor"])
                parts.append(f"{label} at {c['D_xi']:.3g}: index {c['index']:.3g}, {dists[-1]:.3g} noise "
                             "floors "
                             "from the threshold")
    if not parts:
        return ""
    verdict = ("so the seed cannot change a verdict there and the bracket is the uncertainty"
               if min(dists) >= 3 else "so another seed may move the bracket by one grid step")
    return f" At the bracket's ends ({'; '.join(parts)}), {verdict}."


def _observations(cells: dict[str, list[dict[str, Any]]]) -> list[str]:
    """Sentences on what the sweep shows, each only when its cells show it."""
    out = []
    slipping = [c["D_xi"] for c in cells["smooth"] if c["flag"] == 1]
    if slipping:
        out.append(
            f"At 0.25 nN the tip sticks and slips from D_xi = {min(slipping):.3g} nN^2 s on, the "
            "paths in step (small noise floor): noise-induced stick-slip of the simulated model, "
            "absent without noise. "
        )
    sticky = [c for c in cells["sticky"] if not c["failure"]]
    if sticky and all(c["flag"] == 1 for c in sticky):
        lo, hi = min(c["index"] for c in sticky), max(c["index"] for c in sticky)
        span = f"{lo:.3g}" if f"{lo:.3g}" == f"{hi:.3g}" else f"{lo:.3g} to {hi:.3g}"
        out.append(f"At 15 nN the sawtooth stays in the mean path over the whole grid (index {span}). ")
    return ["".join(out).strip(), ""] if out else []


def regime_point(st: Any, n_paths: int, note: str) -> dict[str, Any]:
    """A regime run's stick-slip criterion as an extra point of the noise table."""
    flag = -2 if st is None else (-1 if st.present is None else int(st.present))
    return {
        "index": float(st.index) if st is not None else float("nan"),
        "noise_floor": float(st.noise_floor) if st is not None else float("nan"),
        "flag": flag,
        "n_paths": n_paths,
        "note": note,
    }
