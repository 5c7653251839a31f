"""Figures of the reproduction: the paper's two trajectory figures, regenerated."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .._io import atomic_savefig

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ..sim import SimResult

__all__ = ["open_loop_figure", "feedback_figure", "regime_figure", "save"]

_COLORS = {"open-loop": "tab:green", "paper": "tab:blue", "analysis": "tab:orange", "ideal": "tab:purple"}


def _ok_mean(res: SimResult, name: str) -> np.ndarray:
    """Mean over the paths that reached t_end (callers skip ensembles without any)."""
    return res.ds[name].values[res.ok].mean(axis=0)


def _alive(runs: dict[str, Any]) -> dict[str, Any]:
    """Ensembles with at least one surviving path; stopped ones are reported in the legend."""
    return {k: v for k, v in runs.items() if v.n_ok >= 1}


def _label(name: str, res: SimResult) -> str:
    n, n_ok = int(res.ds.attrs["n_paths"]), res.n_ok
    return name if n_ok == n else f"{name} ({n - n_ok} of {n} paths stopped)"


def _ideal(ax: Any, t: np.ndarray, y: np.ndarray) -> None:
    step = max(1, t.size // 25)
    ax.plot(t, y, color="tab:red", lw=1.0)
    ax.plot(t[::step], y[::step], "+", color="tab:red", ms=6, label="ideal x* = v* t")


def open_loop_figure(runs: dict[str, Any], v_star: float) -> Any:
    """Position, velocity and pushing force under ``u = v* t`` for each open-loop run.

    Parameters
    ----------
    runs : dict
        Label -> SimResult.
    v_star : float
        Desired velocity [nm/s].

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt  # matplotlib is slow to import: only when drawing

    fig, axes = plt.subplots(3, 1, figsize=(7.5, 8.5), sharex=True)
    styles = ["-", "-"]
    for (label, res), ls, color in zip(_alive(runs).items(), styles, ["tab:green", "tab:blue"], strict=False):
        label = _label(label, res)
        t = res.ds["time"].values
        axes[0].plot(t, _ok_mean(res, "x"), ls, color=color, lw=1.2, label=label)
        axes[1].plot(t, _ok_mean(res, "v_avg"), ls, color=color, lw=0.8, label=label)
        axes[2].plot(t, _ok_mean(res, "F_p"), ls, color=color, lw=0.8, label=label)
    t = next(iter(runs.values())).ds["time"].values
    _ideal(axes[0], t, v_star * t)
    _ideal(axes[1], t, np.full_like(t, v_star))
    axes[0].set_ylabel("position x [nm]")
    axes[1].set_ylabel("velocity (output-interval mean) [nm/s]")
    axes[1].set_yscale("symlog", linthresh=10.0)
    axes[2].set_ylabel("pushing force F_p [nN]")
    axes[2].set_xlabel("time t [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper left", fontsize=8)
    fig.suptitle("Open loop u = v* t (ensemble means)", fontsize=11)
    fig.tight_layout()
    return fig


def feedback_figure(nominal: dict[str, Any], uncertain: dict[str, Any], v_star: float) -> Any:
    """The paper's feedback figure: (a) x, (b) v, (c) F_p, (d) x with the uncertain plant.

    Parameters
    ----------
    nominal, uncertain : dict
        Controller name -> SimResult (``open-loop`` and the estimator realizations).
    v_star : float
        Desired velocity [nm/s].

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt  # matplotlib is slow to import: only when drawing

    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5))
    ax_x, ax_v, ax_f, ax_u = axes.ravel()
    for name, res in _alive(nominal).items():
        t = res.ds["time"].values
        c = _COLORS.get(name, None)
        name = _label(name, res)
        ax_x.plot(t, _ok_mean(res, "x") - v_star * t, color=c, lw=1.0, label=name)
        ax_v.plot(t, _ok_mean(res, "v_avg"), color=c, lw=0.7, label=name)
        ax_f.plot(t, _ok_mean(res, "F_p"), color=c, lw=0.7, label=name)
    for name, res in _alive(uncertain).items():
        t = res.ds["time"].values
        err = _ok_mean(res, "x") - v_star * t
        ax_u.plot(t, err, color=_COLORS.get(name), lw=1.0, label=_label(name, res))
    for name in set(nominal) - set(_alive(nominal)):
        ax_x.plot([], [], color=_COLORS.get(name), label=f"{name}: every path stopped")
    for name in set(uncertain) - set(_alive(uncertain)):
        ax_u.plot([], [], color=_COLORS.get(name), label=f"{name}: every path stopped")
    t = next(iter(nominal.values())).ds["time"].values
    for ax in (ax_x, ax_u):
        _ideal(ax, t, np.zeros_like(t))
        ax.set_ylabel("tracking error E(x) - x* [nm]")
    _ideal(ax_v, t, np.full_like(t, v_star))
    ax_v.set_yscale("symlog", linthresh=10.0)
    ax_v.set_ylabel("velocity (output-interval mean) [nm/s]")
    ax_f.set_ylabel("pushing force F_p [nN]")
    ax_x.set_title("(a) position, nominal plant", fontsize=10)
    ax_v.set_title("(b) velocity, nominal plant", fontsize=10)
    ax_f.set_title("(c) pushing force, nominal plant", fontsize=10)
    ax_u.set_title("(d) position, plant with the paper's uncertainties", fontsize=10)
    for ax in axes.ravel():
        ax.set_xlabel("time t [s]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    n = next(iter(nominal.values())).n_ok
    fig.suptitle(f"Feedback (three estimator realizations) vs open loop: means of {n} paths", fontsize=11)
    fig.tight_layout()
    return fig


#: Curve styles of the regime figures, after the paper's: the ideal trajectory red with plus signs, the
#: open loop (or F_f2 = 0.25 nN) green with triangles, the feedback (or F_f2 = 15 nN) blue solid;
#: the idealized estimators dashed and dotted, drawn thinner and on top so that none hides another.
_STYLES = {
    "F_f2 = 0.25 nN": {"color": "tab:green", "ls": "--", "marker": "^", "lw": 1.4, "zorder": 4},
    "F_f2 = 15 nN": {"color": "tab:blue", "ls": "-", "marker": None, "lw": 1.0, "zorder": 3},
    "open-loop": {"color": "tab:green", "ls": "--", "marker": "^", "lw": 1.2, "zorder": 4},
    "paper": {"color": "tab:blue", "ls": "-", "marker": None, "lw": 1.2, "zorder": 5},
    "analysis": {"color": "tab:orange", "ls": "--", "marker": None, "lw": 0.9, "zorder": 3},
    "ideal": {"color": "tab:purple", "ls": ":", "marker": None, "lw": 1.3, "zorder": 2},
    "this design": {"color": "black", "ls": "-", "marker": None, "lw": 1.2, "zorder": 5},
    "paper's design": {"color": "tab:blue", "ls": "--", "marker": "s", "lw": 1.1, "zorder": 4},
}
_NAMES = {"open-loop": "open loop u = v* t", "paper": "paper estimator",
          "analysis": "analysis estimator", "ideal": "ideal estimator (xhat = x)"}
_ROWS = {"x": "position x [nm]", "v_avg": "velocity [nm/s]\n(output-interval mean)",
         "F_p": "pushing force F_p [nN]", "err": "x - x* [nm]"}


def _running_mean(t: np.ndarray, y: np.ndarray, width: float) -> np.ndarray:
    """Centred running mean of ``y`` over ``width`` [s] (uniform output grid)."""
    n = max(1, int(round(width / (t[1] - t[0])))) if t.size > 1 else 1
    if n <= 1 or n >= y.size:
        return y
    c = np.cumsum(np.insert(y, 0, 0.0))
    inner = (c[n:] - c[:-n]) / n
    pad = n // 2
    return np.concatenate([np.full(pad, inner[0]), inner, np.full(y.size - inner.size - pad, inner[-1])])


def _curve(ax: Any, t: np.ndarray, y: np.ndarray, style: dict[str, Any], label: str | None,
           smooth: float | None = None) -> None:
    """One curve in its style; with ``smooth`` [s], thin and faint, under its running mean drawn bold."""
    marker = style["marker"]
    every = max(1, t.size // 14)
    kw = {"color": style["color"], "zorder": style["zorder"]}
    if smooth:  # the faint raw means all lie below every bold curve
        ax.plot(t, y, lw=0.4, alpha=0.25, color=style["color"], zorder=1)
        y = _running_mean(t, y, smooth)
    # smoothed curves coincide statistically: the lower a curve lies, the wider it is drawn (a halo)
    lw = 1.0 + 0.9 * (6 - style["zorder"]) if smooth else style["lw"]
    ax.plot(t, y, ls=style["ls"], lw=lw, marker=marker,
            markevery=(every // 2, every) if marker else None, ms=5, mfc="none", label=label, **kw)


def regime_figure(columns: dict[str, dict[str, Any]], v_star: float, *,
                  rows: tuple[str, ...] = ("x", "v_avg", "F_p"), title: str = "",
                  smooth: dict[str, float] | None = None) -> Any:
    """The paper's trajectory layout (rows: position, velocity, pushing force) once per noise regime.

    Parameters
    ----------
    columns : dict
        Column title (a regime) -> {curve label -> SimResult}; labels of :data:`_STYLES` get the
        paper's styles. Ensembles without a surviving path appear in the legend only.
    v_star : float
        Desired velocity [nm/s] (the ideal trajectory, red with plus signs).
    rows : tuple of str
        ``x``, ``v_avg``, ``F_p`` or ``err`` (``x - x*``), top to bottom.
    title : str
    smooth : dict or None
        Column -> width [s] of a running mean drawn bold over the faint ensemble mean (for columns
        where thermal jitter would hide one curve behind another; the title says so).

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt  # matplotlib is slow to import: only when drawing

    nc = len(columns)
    height = 2.7 * len(rows) + (0.8 if len(rows) == 1 else 0.0)
    fig, axes = plt.subplots(len(rows), nc, figsize=(4.6 * nc, height), sharex="col", squeeze=False)
    for j, (col, runs) in enumerate(columns.items()):
        t_ref = None
        drawn: dict[str, np.ndarray] = {}
        for label, res in runs.items():
            style = _STYLES.get(label, {"color": None, "ls": "-", "marker": None, "lw": 1.0, "zorder": 2})
            if res.n_ok < 1:
                axes[0, j].plot([], [], color=style["color"], ls=style["ls"],
                                label=f"{_NAMES.get(label, label)}: every path stopped")
                continue
            t = res.ds["time"].values
            t_ref = t if t_ref is None or t[-1] > t_ref[-1] else t_ref
            name = _label(_NAMES.get(label, label), res)
            xm = _ok_mean(res, "x")
            same = [k for k, v in drawn.items() if v.shape == xm.shape and np.array_equal(v, xm)]
            if same:  # identical runs lie on top of each other: say so rather than hide one silently
                name += f" (same run as {same[0]})"
            drawn[label] = xm
            for i, row in enumerate(rows):
                y = (xm - v_star * t) if row == "err" else _ok_mean(res, row)
                _curve(axes[i, j], t, y, style, name if i == 0 else None, (smooth or {}).get(col))
        if t_ref is not None:
            ideal = {"x": v_star * t_ref, "v_avg": np.full_like(t_ref, v_star), "err": np.zeros_like(t_ref)}
            for i, row in enumerate(rows):
                if row in ideal:
                    _ideal(axes[i, j], t_ref, ideal[row])
        n = max((int(r.ds.attrs["n_paths"]) for r in runs.values()), default=0)
        width = (smooth or {}).get(col)
        note = f";\nbold: running mean over {width:.3g} s" if width else ""
        axes[0, j].set_title(f"{col} ({n} paths, means{note})", fontsize=10)
        axes[-1, j].set_xlabel("time t [s]")
        for i, row in enumerate(rows):
            ax = axes[i, j]
            ax.grid(alpha=0.3)
            if row == "v_avg":
                ax.set_yscale("symlog", linthresh=10.0)
            if j == 0:
                ax.set_ylabel(_ROWS[row], fontsize=9)
        handles: dict[str, Any] = {}
        for ax in axes[:, j]:
            for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
                handles.setdefault(lab, h)
        axes[-1, j].legend(handles.values(), handles.keys(), fontsize=7, loc="upper center",
                           bbox_to_anchor=(0.5, -0.28 if len(rows) > 1 else -0.5), ncol=1,
                           frameon=False)
    if title:
        fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    return fig


def save(fig: Figure, path: Path) -> Path:
    """Save a figure as PNG (dpi 110) and close it."""
    import matplotlib.pyplot as plt  # matplotlib is slow to import: only when drawing

    atomic_savefig(fig, path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path
