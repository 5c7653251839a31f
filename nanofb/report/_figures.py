"""Figures of the reproduction: the paper's two trajectory figures, regenerated."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .._io import atomic_savefig

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ..sim import SimResult

__all__ = ["open_loop_figure", "feedback_figure", "save"]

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


def save(fig: Figure, path: Path) -> Path:
    """Save a figure as PNG (dpi 110) and close it."""
    import matplotlib.pyplot as plt  # matplotlib is slow to import: only when drawing

    atomic_savefig(fig, path, dpi=110)
    plt.close(fig)
    return path
