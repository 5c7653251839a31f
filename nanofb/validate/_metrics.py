"""Trajectory metrics used by ``reproduce`` and ``validate``: stick-slip criterion, linear predictions."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._params import Design
from ..sim import SimResult
from ..symbolic import lyapunov_covariance, numeric_function

__all__ = ["StickSlip", "stick_slip", "stick_slip_window", "linear_prediction", "STICK_SLIP_THRESHOLD"]

#: A path sticks and slips when its windowed velocity exceeds this multiple of v*.
STICK_SLIP_THRESHOLD = 2.0
#: Most points of the windowed-velocity grid (a finer grid than the outputs adds nothing).
_MAX_GRID = 20000


def stick_slip_window(design: Design) -> float:
    """The window ``w = a/(4 v*)`` [s] of :class:`StickSlip` (true lattice constant).

    A stationary window must be longer than ``9 w / 8`` for the criterion to be
    defined (:func:`stick_slip` raises ``ValueError`` otherwise).
    """
    return design.true_plant().a / (4.0 * design.motion.v_star)


@dataclass(frozen=True)
class StickSlip:
    """Stick-slip criterion on the ensemble-mean trajectory.

    The windowed velocity ``v_w(t) = (xbar(t + w) - xbar(t)) / w`` of the
    ensemble-mean position ``xbar`` over ``w = a / (4 v*)`` (a quarter of the
    lattice period) filters the thermal jitter but keeps every slip, which
    covers a lattice site in far less than ``w``. The motion sticks and slips
    when ``max v_w > STICK_SLIP_THRESHOLD * v*``: in a slip the tip covers a
    whole site within one window, ``v_w >= 4 v*``, while smooth sliding keeps
    ``v_w`` near ``v*``.

    Attributes
    ----------
    index : float
        ``max v_w / v*`` over the window.
    stuck_fraction : float
        Fraction of the window with ``v_w < v*/3``.
    force_peak_to_peak : float
        Peak-to-peak of the ensemble-mean pushing force [nN].
    noise_floor : float
        Median standard error of the mean path's windowed velocity, in units
        of ``v*`` (from the spread of the per-path windowed velocities).
    present : bool or None
        ``index > threshold``; ``None`` when the criterion is noise-dominated
        (``3 * noise_floor >= threshold``): thermal jitter of the mean path
        then exceeds the threshold by itself and the test cannot decide.
    threshold : float
    window_s : tuple of float
    """

    index: float
    stuck_fraction: float
    force_peak_to_peak: float
    noise_floor: float
    present: bool | None
    threshold: float
    window_s: tuple[float, float]


def _ok(res: SimResult, name: str) -> np.ndarray:
    return res.ds[name].values[res.ok]


def stick_slip(
    res: SimResult,
    design: Design,
    *,
    window: tuple[float, float] | None = None,
    threshold: float = STICK_SLIP_THRESHOLD,
) -> StickSlip:
    """Evaluate the stick-slip criterion of :class:`StickSlip` on a simulation result.

    Parameters
    ----------
    res : nanofb.sim.SimResult
        The ensemble (only paths that reached ``t_end`` are used).
    design : Design
        Gives ``a`` (true plant) and ``v*``.
    window : (float, float) or None
        Time window [s]; default the second half of the run.
    threshold : float
        Multiple of ``v*`` that a windowed velocity must exceed.

    Returns
    -------
    StickSlip
    """
    t = res.ds["time"].values
    if window is None:
        window = (0.5 * t[-1], t[-1])
    if res.n_ok < 1:
        raise ValueError("no path reached t_end: stick-slip criterion undefined")
    xs = _ok(res, "x")
    fbar = _ok(res, "F_p").mean(axis=0)
    v_star = design.motion.v_star
    w = stick_slip_window(design)
    t0, t1 = float(window[0]), float(window[1])
    if not t1 - t0 > 9.0 * w / 8.0:
        raise ValueError(f"window ({t0:g}, {t1:g}) s shorter than 9/8 of the stick-slip window {w:g} s")
    grid = np.arange(t0, t1 - w, max(min(w / 8.0, (t1 - t0) / 64.0), (t1 - t0 - w) / _MAX_GRID))
    if grid.size < 2:
        raise ValueError(f"window ({t0:g}, {t1:g}) s shorter than 9/8 of the stick-slip window {w:g} s")
    per_path = np.array([(np.interp(grid + w, t, x) - np.interp(grid, t, x)) / w for x in xs])
    vw = per_path.mean(axis=0)
    n = per_path.shape[0]
    floor = float(np.median(per_path.std(axis=0, ddof=1)) / np.sqrt(n) / v_star) if n >= 2 else 0.0
    sel = (t >= t0) & (t <= t1)
    index = float(vw.max() / v_star)
    return StickSlip(
        index=index,
        stuck_fraction=float(np.mean(vw < v_star / 3.0)),
        force_peak_to_peak=float(np.ptp(fbar[sel])),
        noise_floor=floor,
        present=None if 3.0 * floor >= threshold else bool(index > threshold),
        threshold=threshold,
        window_s=(float(t0), float(t1)),
    )


def linear_prediction(design: Design) -> dict[str, float]:
    """Linear-theory stationary statistics of the nominal error system.

    From the derived Lyapunov solutions (:func:`nanofb.symbolic.lyapunov_covariance`):
    ``sigma_x_paper`` / ``sigma_v_paper`` of the paper's two-state model
    (``Stationary variances under the white noise``) and ``sigma_x_full`` of
    the full system with ``k_I``. The stationary mean tracking error of the
    nominal linear system is zero (integral action).

    Returns
    -------
    dict
        Values in nm and nm/s; ``nan`` where the Lyapunov solution is not a
        variance (negative or not finite: the linearization is unstable).
    """
    vals = design.nominal().values()
    vals.update(theta=0.0, theta_p=0.0)
    paper = lyapunov_covariance("paper")
    full = lyapunov_covariance("full")
    vx = float(numeric_function(paper.variance("dx"))(vals))
    vv = float(numeric_function(paper.variance("dv"))(vals))
    vxf = float(numeric_function(full.variance("dx"))(vals))
    return {
        "sigma_x_paper_nm": _std(vx),
        "sigma_v_paper_nm_per_s": _std(vv),
        "sigma_x_full_nm": _std(vxf),
        "mean_error_nm": 0.0,
    }


def _std(variance: float) -> float:
    return math.sqrt(variance) if math.isfinite(variance) and variance >= 0 else math.nan
