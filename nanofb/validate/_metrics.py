"""Trajectory metrics used by ``reproduce`` and ``validate``: stick-slip criterion, linear predictions."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._params import Design
from ..sim import SimResult
from ..symbolic import lyapunov_covariance, numeric_function

__all__ = ["StickSlip", "stick_slip", "stick_slip_window", "linear_prediction", "STICK_SLIP_THRESHOLD",
           "PathSlips", "path_slips", "path_slips_of", "FULL_SITE_INDEX"]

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
    per_path = _windowed_velocity(t, xs, w, t0, t1)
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


def _windowed_velocity(t: np.ndarray, xs: np.ndarray, w: float, t0: float, t1: float) -> np.ndarray:
    """Per-path ``(x(t + w) - x(t)) / w`` on the criterion's grid over ``(t0, t1 - w)``."""
    if not t1 - t0 > 9.0 * w / 8.0:
        raise ValueError(f"window ({t0:g}, {t1:g}) s shorter than 9/8 of the stick-slip window {w:g} s")
    grid = np.arange(t0, t1 - w, max(min(w / 8.0, (t1 - t0) / 64.0), (t1 - t0 - w) / _MAX_GRID))
    if grid.size < 2:
        raise ValueError(f"window ({t0:g}, {t1:g}) s shorter than 9/8 of the stick-slip window {w:g} s")
    return np.array([(np.interp(grid + w, t, x) - np.interp(grid, t, x)) / w for x in xs])


#: A path that slips one lattice site within one window ``a/(4 v*)`` has a windowed velocity of at
#: least ``4 v*``: the per-path criterion cannot decide when its noise alone reaches that excess.
FULL_SITE_INDEX = 4.0
#: ``1 / Phi^-1(3/4)``: the median absolute deviation of a normal sample times this is its sigma.
_MAD_TO_SIGMA = 1.482602218505602


@dataclass(frozen=True)
class PathSlips:
    """Stick-slip judged on every path, and the per-path slip measures (docs/design.md).

    The per-path index is ``max v_w / v*`` of each path's own windowed velocity (the window
    ``w = a/(4 v*)`` of :class:`StickSlip`): slips at different times on different paths, which
    cancel in the ensemble mean, each show on their path. A single path jitters by its noise floor
    ``f``, in ``v*``: the robust spread ``1.4826 median |r|`` of the residuals ``r = v_w - median over
    paths of v_w`` at each time, over all paths and times (the standard deviation for normal jitter;
    the slips, in a minority of windows, do not raise it, where the spread across paths that
    :class:`StickSlip` uses counts desynchronized slips as noise). Over ``N = n_paths (t1 - t0)/w``
    nearly independent windows, jitter alone reaches about ``1 + z f`` with ``z = sqrt(2 ln N)`` (the
    expected maximum of ``N`` standard normals). A path sticks and slips when its index exceeds
    ``threshold + z f`` (the threshold applies to the motion net of the noise); the test cannot
    decide (``present is None``) when ``z f >= FULL_SITE_INDEX - 1``, where jitter alone hides a
    slip over a whole site.

    Attributes
    ----------
    index : tuple of float
        Per path ``max v_w / v*``.
    noise_floor : float
        One path's jitter ``f`` of ``v_w / v*``.
    z : float
        Expected-maximum factor ``sqrt(2 ln N)`` (at least 1).
    detection_level : float
        ``threshold + z f``.
    present : bool or None
        Any path above ``detection_level``; ``None`` when noise-dominated.
    threshold : float
    slip_nm : tuple of float
        Per path, the largest slip [nm]: ``max_k max_{j=1,2} (x_{k+j} - x_k - v* (t_{k+j} - t_k))``
        over the outputs in the window (a slip shorter than one output interval lies inside some
        pair of intervals and counts whole).
    dissipation_per_site : tuple of float
        Per path, ``a (W - L) / (x(t1) - x(t0))`` [nN nm] with ``W = sum_k (F_k + F_{k+1})/2
        (x_{k+1} - x_k)`` the work the cantilever does on the tip (exact for a force linear in ``x``
        within an output interval, as in a slip under a held ``u``) and ``L = F_f2 a/(2 pi)
        (cos theta(t0) - cos theta(t1))``, ``theta = 2 pi x/a + Dphi``, the work stored in the lattice
        potential (zero over whole sites): the energy dissipated per site travelled; ``inf`` for a
        path that did not advance.
    dissipation_smooth : float
        ``F_f(v*) a`` [nN nm], ``F_f(v*) = F_f0 + F_f1 ln(v*/v_1)``: what smooth sliding at ``v*``
        dissipates per site (the lattice force does no work over a whole site).
    window_s : (float, float)
    """

    index: tuple[float, ...]
    noise_floor: float
    z: float
    detection_level: float
    present: bool | None
    threshold: float
    slip_nm: tuple[float, ...]
    dissipation_per_site: tuple[float, ...]
    dissipation_smooth: float
    window_s: tuple[float, float]

    @property
    def max_index(self) -> float:
        """Largest per-path index."""
        return max(self.index)

    @property
    def max_slip_nm(self) -> float:
        """Largest slip over the paths [nm]."""
        return max(self.slip_nm)

    @property
    def max_dissipation(self) -> float:
        """Largest dissipation per site over the paths [nN nm]."""
        return max(self.dissipation_per_site)

    def to_dict(self) -> dict[str, object]:
        """JSON-ready (nm, nN nm; per-path lists)."""
        def fin(v: float) -> float | None:
            return float(v) if math.isfinite(v) else None

        return {"index_per_path": [fin(v) for v in self.index], "noise_floor": self.noise_floor,
                "z": self.z, "detection_level": self.detection_level, "present": self.present,
                "threshold": self.threshold, "slip_nm_per_path": [fin(v) for v in self.slip_nm],
                "dissipation_per_site_nN_nm": [fin(v) for v in self.dissipation_per_site],
                "dissipation_smooth_nN_nm": self.dissipation_smooth, "window_s": list(self.window_s)}


def path_slips(
    t: np.ndarray,
    xs: np.ndarray,
    forces: np.ndarray,
    *,
    a: float,
    v_star: float,
    friction_at_v_star: float,
    window: tuple[float, float],
    threshold: float = STICK_SLIP_THRESHOLD,
    lattice_force: float = 0.0,
    phase: float = 0.0,
) -> PathSlips:
    """The per-path criterion and slip measures of :class:`PathSlips` from trajectories.

    Parameters
    ----------
    t : ndarray, shape (n_times,)
        Output times [s], increasing.
    xs, forces : ndarray, shape (n_paths, n_times)
        Positions ``x`` [nm] and pushing forces ``F_p`` [nN] of the paths.
    a : float
        Lattice constant [nm] (the true plant's).
    v_star : float
        Reference velocity [nm/s].
    friction_at_v_star : float
        ``F_f(v*)`` [nN] of the true plant.
    window : (float, float)
        Time window [s] (a validation's stationary window).
    threshold : float
        Multiple of ``v*`` a path's windowed velocity must exceed beyond its noise.
    lattice_force, phase : float
        ``F_f2`` [nN] and ``Dphi`` [rad] of the true plant's lattice force ``F_f2 sin(2 pi x/a + Dphi)``
        (the lattice's stored work is taken out of the dissipation).

    Returns
    -------
    PathSlips

    Raises
    ------
    ValueError
        A window shorter than ``9/8`` of ``a/(4 v*)``, or with fewer than 3 outputs.
    """
    t = np.asarray(t, dtype=float)
    xs = np.atleast_2d(np.asarray(xs, dtype=float))
    forces = np.atleast_2d(np.asarray(forces, dtype=float))
    t0, t1 = float(window[0]), float(window[1])
    w = a / (4.0 * v_star)
    vw = _windowed_velocity(t, xs, w, t0, t1) / v_star
    n = vw.shape[0]
    floor = float(_MAD_TO_SIGMA * np.median(np.abs(vw - np.median(vw, axis=0)))) if n >= 2 else 0.0
    z = max(1.0, math.sqrt(2.0 * math.log(max(n * (t1 - t0) / w, 1.0))))
    index = vw.max(axis=1)
    level = threshold + z * floor
    present = None if z * floor >= FULL_SITE_INDEX - 1.0 else bool(index.max() > level)
    sel = (t >= t0) & (t <= t1)
    ts, xw, fw = t[sel], xs[:, sel], forces[:, sel]
    if ts.size < 3:
        raise ValueError(f"window ({t0:g}, {t1:g}) s holds {ts.size} outputs; the slip measures need 3")
    slips = np.full(n, -np.inf)
    for j in (1, 2):
        jump = xw[:, j:] - xw[:, :-j] - v_star * (ts[j:] - ts[:-j])
        slips = np.maximum(slips, jump.max(axis=1))
    work = (0.5 * (fw[:, 1:] + fw[:, :-1]) * np.diff(xw, axis=1)).sum(axis=1)
    theta0, theta1 = 2 * np.pi * xw[:, 0] / a + phase, 2 * np.pi * xw[:, -1] / a + phase
    work -= lattice_force * a / (2 * np.pi) * (np.cos(theta0) - np.cos(theta1))
    travel = xw[:, -1] - xw[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        per_site = np.where(travel > 0, a * work / np.where(travel > 0, travel, 1.0), np.inf)
    return PathSlips(index=tuple(float(v) for v in index), noise_floor=floor, z=z, detection_level=level,
                     present=present, threshold=float(threshold), slip_nm=tuple(float(v) for v in slips),
                     dissipation_per_site=tuple(float(v) for v in per_site),
                     dissipation_smooth=float(friction_at_v_star * a), window_s=(t0, t1))


def path_slips_of(
    res: SimResult,
    design: Design,
    *,
    window: tuple[float, float] | None = None,
    threshold: float = STICK_SLIP_THRESHOLD,
) -> PathSlips:
    """:func:`path_slips` of a simulation result (paths that reached ``t_end``; default the second half).

    ``a``, ``F_f(v*)``, ``F_f2`` and ``Dphi`` are the true plant's (``design.true_plant()``).
    """
    if res.n_ok < 1:
        raise ValueError("no path reached t_end: per-path stick-slip criterion undefined")
    t = res.ds["time"].values
    if window is None:
        window = (0.5 * t[-1], t[-1])
    p = design.true_plant()
    v_star = design.motion.v_star
    ff = p.F_f0 + p.F_f1 * math.log(v_star / p.v_1)
    phase = design.uncertainty.Dphi if design.uncertainty is not None else 0.0
    return path_slips(t, _ok(res, "x"), _ok(res, "F_p"), a=p.a, v_star=v_star, friction_at_v_star=ff,
                      window=window, threshold=threshold, lattice_force=p.F_f2, phase=phase)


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
