"""The result of :func:`nanofb.design.tradeoff`: the limiting quantities, points, the :class:`Tradeoff`.

See :mod:`._tradeoff` for how each point is computed, docs/design.md ("The trade-off view").
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from .._inputs import InputError
from .._params import Design
from .._schema import K_B
from ..html import result_html
from ..plot import plot_tradeoff
from ._screen import Candidate

__all__ = ["QUANTITIES", "Tradeoff", "TradeoffPoint", "ValidatedPoint"]


@dataclass(frozen=True)
class _Quantity:
    unit: str
    label: str
    own: Callable[[Design], float]  # the design's own value
    default_span: tuple[float, float]  # decades below and above it


def _temperature(d: Design) -> float:
    p = d.plant
    return p.temperature if p.temperature is not None else p.D_xi * d.motion.v_star / (2.0 * K_B * p.F_f1)


def _rel_kc(d: Design) -> float:
    return 0.0 if d.uncertainty is None else abs(d.uncertainty.Dk_c) / d.plant.k_c


#: The limiting quantities: unit (internal = design-file numbers), axis label, the design's value.
QUANTITIES: dict[str, _Quantity] = {
    "D_eta": _Quantity("nN**2*s", "sensor noise D_eta [nN**2*s]", lambda d: d.plant.D_eta, (3, 3)),
    "force_noise_asd": _Quantity("nN/Hz**0.5", "sensor noise density [nN/Hz**0.5]",
                                 lambda d: math.sqrt(2.0 * d.plant.D_eta), (1.5, 1.5)),
    "D_xi": _Quantity("nN**2*s", "thermal noise D_xi [nN**2*s]", lambda d: d.plant.D_xi, (3, 3)),
    "temperature": _Quantity("K", "tip temperature (D_xi = 2 k_B T F_f1/v*) [K]", _temperature, (3, 3)),
    "Dk_c": _Quantity("1", "relative calibration error |Dk_c|/k_c", _rel_kc, (3, 3)),
    "Ts": _Quantity("s", "sample period Ts [s]", lambda d: d.controller.sample_period, (2, 2)),
}


@dataclass(frozen=True)
class TradeoffPoint:
    """One value of the quantity for one estimator and feed-forward choice (``nan`` when none qualifies).

    ``sigma_x`` [nm], ``score`` and ``worst`` (the item of the worst ratio: ``sigma_x``,
    ``velocity_noise``, ``stick_slip``, ``hold``) belong to ``sigma_candidate``; ``slip_index`` to
    ``slip_candidate``. ``ruled_out``: candidates the calibration limit excludes (``Dk_c`` only).
    """

    estimator: str
    feedforward: bool
    value: float
    sigma_x: float
    score: float
    sigma_candidate: Candidate | None
    slip_index: float
    slip_candidate: Candidate | None
    candidates: int
    ruled_out: int = 0
    worst: str = ""


@dataclass(frozen=True)
class ValidatedPoint:
    """A simulated design: the quantity's value, measured ``sigma_x`` upper bound [nm] and index.

    ``predicted_sigma_x``: the validation's sampled-loop (``dlyap``) prediction [nm], ``nan`` if none.
    """

    estimator: str
    feedforward: bool
    value: float
    sigma_x: float
    slip_index: float
    validated: bool
    predicted_sigma_x: float = math.nan


@dataclass(frozen=True)
class Tradeoff:
    """Result of :func:`tradeoff` (values in ``unit``; ``sigma_x`` in nm).

    Attributes
    ----------
    design, quantity, unit, label : str
    own_value : float
        The design's own value of the quantity.
    values : tuple of float
    points : tuple of TradeoffPoint
        Per estimator, feed-forward choice and value.
    sigma_x_max, stick_slip_threshold : float
        The spec's lines.
    validated : tuple of ValidatedPoint
    seconds : float
        Wall time of the analysis.
    """

    design: str
    quantity: str
    unit: str
    label: str
    own_value: float
    values: tuple[float, ...]
    points: tuple[TradeoffPoint, ...]
    sigma_x_max: float
    stick_slip_threshold: float
    validated: tuple[ValidatedPoint, ...] = ()
    seconds: float = math.nan

    _repr_html_ = result_html  # Jupyter: a table of the fields

    def __post_init__(self) -> None:
        if self.quantity not in QUANTITIES:
            raise InputError("quantity", f"unknown {self.quantity!r}; known: {', '.join(QUANTITIES)}")
        if not self.values or not all(math.isfinite(v) and v > 0 for v in self.values):
            raise InputError("values", f"need finite values > 0, got {self.values!r}")

    def series(self) -> dict[tuple[str, bool], list[TradeoffPoint]]:
        """The points by ``(estimator, feedforward)``, in the order of :attr:`values`."""
        out: dict[tuple[str, bool], list[TradeoffPoint]] = {}
        for p in self.points:
            out.setdefault((p.estimator, p.feedforward), []).append(p)
        return out

    def rows(self) -> list[dict[str, Any]]:
        """One flat dict per point (the CSV's rows; candidates as labels, non-finite as ``None``)."""
        def fin(v: float) -> float | None:
            return v if math.isfinite(v) else None

        return [{self.quantity: p.value, "estimator": p.estimator, "feedforward": p.feedforward,
                 "sigma_x_nm": fin(p.sigma_x), "score": fin(p.score), "worst_item": p.worst,
                 "sigma_candidate": p.sigma_candidate.label() if p.sigma_candidate else None,
                 "slip_index": fin(p.slip_index),
                 "slip_candidate": p.slip_candidate.label() if p.slip_candidate else None,
                 "candidates": p.candidates, "ruled_out": p.ruled_out} for p in self.points]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the quantity, the spec's lines, the rows, the validated points."""
        return {"design": self.design, "quantity": self.quantity, "unit": self.unit,
                "own_value": self.own_value, "values": list(self.values),
                "sigma_x_max_nm": self.sigma_x_max, "stick_slip_threshold": self.stick_slip_threshold,
                "rows": self.rows(),
                "validated": [{k: (None if isinstance(x, float) and not math.isfinite(x) else x)
                               for k, x in vars(v).items()} for v in self.validated],
                "seconds": self.seconds}

    def to_csv(self) -> str:
        """The rows as CSV text (a header line, empty cells for non-finite numbers)."""
        rows = self.rows()
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
        return buf.getvalue()

    def table(self) -> str:
        """Text table: per value and series, best ``sigma_x`` (its score) and lowest slip index."""
        head = (f"trade-off of {self.design!r} against {self.quantity} [{self.unit}] (design's own "
                f"{self.own_value:.3g}; spec sigma_x_max {self.sigma_x_max:.3g} nm, stick-slip threshold "
                f"{self.stick_slip_threshold:g}; {self.seconds:.1f} s)")
        lines = [head, f"{self.quantity:>12s}  {'estimator':9s} {'ff':3s} {'sigma_x nm':>10s} {'score':>7s} "
                 f"{'worst item':14s} {'slip idx':>8s}  best sigma_x candidate"]
        for p in self.points:
            cand = (p.sigma_candidate.label() if p.sigma_candidate else
                    "none meets the stick-slip and hold items")
            lines.append(f"{p.value:12.4g}  {p.estimator:9s} {'on' if p.feedforward else 'off':3s} "
                         f"{p.sigma_x:10.3g} {p.score:7.3g} {p.worst or '-':14s} {p.slip_index:8.3g}  {cand}")
        lines += [f"simulated: {v.estimator}, ff {'on' if v.feedforward else 'off'}, {self.quantity} = "
                  f"{v.value:.4g}: sigma_x <= {v.sigma_x:.3g} nm (predicted {v.predicted_sigma_x:.3g} nm), "
                  f"index {v.slip_index:.3g} "
                  f"({'VALIDATED' if v.validated else 'NOT validated'})" for v in self.validated]
        return "\n".join(lines)

    def plot(self, ax: Any = None) -> Any:
        """Best ``sigma_x`` and slip index against the quantity (:func:`nanofb.plot.plot_tradeoff`).

        ``ax``: two Axes (``sigma_x``, index) or one (``sigma_x`` only). Returns a
        :class:`~nanofb.plot.PlotHandle` with layers ``"sigma_x"``, ``"slip_index"``, ``"spec"``,
        ``"threshold"``, ``"own"``, ``"validated"``.
        """
        return plot_tradeoff(self, ax=ax)
