"""``GainTuner``: the ipywidgets app of ``notebooks/01_gain_tuning.ipynb``.

A thin shell: every widget change builds the design with
:func:`~nanofb.tuning.tuning_state` and calls the plain functions of this
package (:func:`check_table_html`, :func:`pole_map`, :func:`region_panel`,
:func:`short_sim`, :func:`save_design`, :func:`noisy_ensemble`). Figures are
rendered to PNG into ``ipywidgets.Image`` widgets, so each panel updates in
place and the app works (and is tested) without a browser.
"""

from __future__ import annotations

import functools
import time
import traceback
from contextlib import contextmanager
from typing import Any

import numpy as np

from .._params import Design, DesignError, Uncertainty
from .._presets import PRESETS
from .._schema import FILE_UNITS
from ..check import check_design
from ..sim import CONTROLLERS, MIN_STATIONARY_PATHS
from ._design_panel import DesignPanel
from ._figure import new_figure, render_png, tuning_figure
from ._html import check_table_html, error_html
from ._poles import pole_map
from ._region_panel import RegionCache, RegionGrid
from ._save import save_design
from ._sim import noisy_ensemble, short_sim
from ._state import SLIDERS, slider_bounds, tuning_state, uncertainty_values
from ._view import PoleView, RegionView

__all__ = ["GainTuner", "ANALYSIS_PARTS", "guarded_callback"]

#: Callbacks that must answer in under a second (``benchmarks/bench_tuning.py``).
ANALYSIS_PARTS = ("check", "poles", "region")
#: Failures a panel reports in the status line instead of raising.
_REPORTED = (DesignError, ValueError, ArithmeticError, np.linalg.LinAlgError)
_UNITS = FILE_UNITS  # the uncertainty box's units: the design file's (nanofb._schema)


class GainTuner:
    """Interactive gain tuning: sliders, preset, uncertainty box; check table, poles, region, run.

    Parameters
    ----------
    design : Design or str, optional
        Starting design or preset name (default ``"paper-uncertain"``).
    grid : RegionGrid, optional
        Axes of the region panel.
    controller : str, optional
        Controller of the runs (default: the design's ``controller.estimator``, the one
        ``nanofb validate`` runs; the dropdown offers every key of ``nanofb.sim.CONTROLLERS``).
    sim_t_end : float, optional
        Duration of the noise-free run [s] (default 0.3 s: the fast transient, and short enough
        to re-run on every change; a diverging path costs the simulator far more steps).
    live_sim : bool, optional
        Re-run the noise-free run on every change (else only on demand).
    ensemble_paths, ensemble_t_end : optional
        Size of the noisy ensemble the button runs.
    save_path : str, optional
        Default file name of "save design".
    progress : bool, optional
        Progress bar of the noisy ensemble (also off when ``NANOFB_NO_PROGRESS`` is set).

    Attributes
    ----------
    widget : ipywidgets.VBox
        The app (displaying the tuner displays it).
    design : Design
        The design shown.
    check, poles, region, sim, ensemble :
        The latest results of each panel (``None`` until computed).
    timings : dict
        Seconds spent by each part of the latest update.
    """

    def __init__(self, design: Design | str = "paper-uncertain", *, grid: RegionGrid | None = None,
                 controller: str | None = None, sim_t_end: float = 0.3, live_sim: bool = True,
                 ensemble_paths: int = 8, ensemble_t_end: float = 0.5, save_path: str = "tuned-design.toml",
                 progress: bool = True):
        try:
            import ipywidgets as w  # ipywidgets is slow to import and only needed in Jupyter
        except ImportError:
            raise ImportError("GainTuner needs ipywidgets (and ipykernel to run in Jupyter): "
                              'pip install "nanofb[notebook]"') from None

        base = tuning_state(design)
        self._base = base
        self.grid = grid or RegionGrid()
        self.cache = RegionCache()
        self.sim_t_end = float(sim_t_end)
        self.ensemble_t_end = float(ensemble_t_end)
        self.progress = bool(progress)
        self.design: Design = base
        self.check = self.poles = self.region = self.sim = self.ensemble = self.saved = None
        self.timings: dict[str, float] = {}
        self._figs = {"sim": new_figure(5.6, 3.4)}
        self.region_view = RegionView(self.grid, self.cache)
        self.pole_view = PoleView()
        self._muted = False

        self._bases: dict[str, Design] = {**PRESETS, base.name: base}
        self.preset = w.Dropdown(options=list(self._bases), value=base.name, description="plant preset")
        self.sliders: dict[str, Any] = {}
        for name, spec in SLIDERS.items():
            lo, hi = slider_bounds(spec, getattr(base.controller, name))
            self.sliders[name] = w.FloatLogSlider(
                value=getattr(base.controller, name), base=10, min=np.log10(lo), max=np.log10(hi),
                step=spec.step, description=f"{spec.label} [{spec.unit}]", readout_format=".3g",
                continuous_update=False, style={"description_width": "110px"},
                layout=w.Layout(width="480px"))
        box0 = uncertainty_values(base if base.uncertainty is not None else PRESETS["paper-uncertain"])
        self.uncertain = w.Checkbox(value=base.uncertainty is not None, description="uncertainty box")
        self.box = {k: w.FloatText(value=v, description=f"{k} [{_UNITS[k]}]",
                                   style={"description_width": "90px"}, layout=w.Layout(width="200px"))
                    for k, v in box0.items()}
        if controller is None:  # the estimator the design file chooses: what nanofb validate runs
            controller = base.controller.estimator
        self.controller = w.Dropdown(options=list(CONTROLLERS), value=controller, description="controller")
        self.live = w.Checkbox(value=bool(live_sim), description="live noise-free run")
        self.run_button = w.Button(description="run noise-free", icon="play")
        self.ensemble_button = w.Button(description="run noisy ensemble", icon="random")
        self.paths = w.BoundedIntText(value=int(ensemble_paths), min=2, max=1000, description="paths")
        self.save_path = w.Text(value=save_path, description="file")
        self.save_button = w.Button(description="save design", icon="save")

        self.table = w.HTML()
        self.status = w.HTML()
        self.errors = w.Output()  # tracebacks of failed callbacks (else only JupyterLab's log shows them)
        self.last_error: BaseException | None = None
        self.save_status = w.HTML()
        # natural size (a flex column would stretch a lone image); the ensemble's shows once it has one
        self.images = {k: w.Image(format="png", layout=w.Layout(align_self="flex-start"))
                       for k in ("region", "poles", "sim", "ensemble")}
        self.images["ensemble"].layout.display = "none"
        self.ensemble_out = w.Output()
        self.ensemble_text = w.HTML()

        on_change, guard = self._guard(self._on_change), self._guard
        for s in self.sliders.values():
            s.observe(on_change, names="value")
        for f in self.box.values():
            f.observe(on_change, names="value")
        self.uncertain.observe(on_change, names="value")
        self.controller.observe(guard(self._on_sim_change), names="value")
        self.preset.observe(guard(self._on_preset), names="value")
        self.run_button.on_click(guard(lambda _: self.run_sim()))
        self.ensemble_button.on_click(guard(lambda _: self.run_ensemble()))
        self.save_button.on_click(guard(lambda _: self.save()))
        # "design and validate" on the chosen preset (nanofb design --validate)
        self.design_panel = DesignPanel(lambda: self._bases[self.preset.value], guard=guard)

        gains = w.VBox(list(self.sliders.values()))
        keys = list(self.box)
        unc = w.VBox([self.uncertain, w.HBox([self.box[k] for k in keys[:4]]),
                      w.HBox([self.box[k] for k in keys[4:]])])
        runs = w.HBox([self.controller, self.live, self.run_button])
        ens = w.HBox([self.paths, self.ensemble_button])
        save = w.HBox([self.save_path, self.save_button])
        self.widget = w.VBox([
            w.HBox([w.VBox([self.preset, gains]), unc]), self.status, self.errors,
            w.HBox([self.images["region"], self.images["poles"]]),
            self.table,
            runs, self.images["sim"],
            ens, self.ensemble_out, self.ensemble_text, self.images["ensemble"],
            save, self.save_status,
            self.design_panel.widget,
        ])
        self.refresh()

    def _guard(self, callback: Any) -> Any:
        """``callback`` wrapped by :func:`guarded_callback` into this app's error area."""
        return guarded_callback(callback, output=self.errors, status=self.status, on_error=self._record_error)

    def _record_error(self, exc: BaseException) -> None:
        self.last_error = exc

    # ------------------------------------------------------------------ display
    def _repr_mimebundle_(self, **kwargs: Any) -> Any:
        return self.widget._repr_mimebundle_(**kwargs)

    # ------------------------------------------------------------------ state
    def current_design(self) -> Design:
        """The design the widgets describe (raises :class:`DesignError` for an invalid value)."""
        unc = {k: float(f.value) for k, f in self.box.items()} if self.uncertain.value else None
        gains = {k: float(s.value) for k, s in self.sliders.items()}
        return tuning_state(self._base, **gains, uncertainty=unc)

    def set_design(self, design: Design | str) -> None:
        """Load a design or preset into the widgets (one update)."""
        base = tuning_state(design)
        self._base = base
        self._muted = True
        try:
            if base.name not in self._bases or self._bases[base.name] != base:
                self._bases[base.name] = base
                self.preset.options = list(self._bases)
            self.preset.value = base.name
            for name, s in self.sliders.items():
                v = getattr(base.controller, name)
                lo, hi = slider_bounds(SLIDERS[name], v)
                s.min, s.max = min(s.min, np.log10(lo)), max(s.max, np.log10(hi))
                s.value = v
            self.uncertain.value = base.uncertainty is not None
            if base.uncertainty is not None:
                for k, v in uncertainty_values(base).items():
                    self.box[k].value = v
        finally:
            self._muted = False
        self.refresh()

    def _on_preset(self, change: dict) -> None:
        if not self._muted:
            self.set_design(self._bases[change["new"]])

    def _on_change(self, _change: dict) -> None:
        if not self._muted:
            self.refresh()

    def _on_sim_change(self, _change: dict) -> None:
        if self.live.value:
            self.run_sim()

    @contextmanager
    def _timed(self, part: str):
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.timings[part] = time.perf_counter() - t0

    # ------------------------------------------------------------------ updates
    def refresh(self) -> None:
        """Recompute every panel for the current widget values."""
        self.timings = {}
        try:
            self.design = self.current_design()
        except DesignError as exc:
            self.status.value = error_html(str(exc))
            return
        errors = []
        for part, fn in (("check", self._update_check), ("poles", self._update_poles),
                         ("region", self._update_region)):
            with self._timed(part):
                try:
                    fn()
                except _REPORTED as exc:
                    errors.append(f"{part}: {exc}")
        if self.live.value:
            problem = self._run_sim()
            if problem:
                errors.append(problem)
        self._show_status(errors)

    def _show_status(self, errors: list[str]) -> None:
        if errors:
            self.status.value = error_html("; ".join(e for e in errors if e))
            return
        ms = ", ".join(f"{k} {1e3 * v:.0f} ms" for k, v in self.timings.items())
        self.status.value = f'<div style="font-size:11px;color:#555">{self.design.name}: updated ({ms})</div>'

    def _update_check(self) -> None:
        self.check = check_design(self.design)
        self.table.value = check_table_html(self.check)

    def _update_poles(self) -> None:
        self.poles = pole_map(self.design)
        self.images["poles"].value = self.pole_view.update(self.poles)

    def _update_region(self) -> None:
        self.images["region"].value = self.region_view.update(self.design)
        self.region = self.region_view.region

    def run_sim(self) -> None:
        """Run and draw the noise-free run of the current design (the button)."""
        problem = self._run_sim()
        if problem:
            self.status.value = error_html(problem)

    def _run_sim(self) -> str | None:
        with self._timed("sim"):
            try:
                self.sim = short_sim(self.design, t_end=self.sim_t_end, controller=self.controller.value)
            except _REPORTED as exc:
                self.sim = None
                return f"sim: {exc}"
            self.images["sim"].value = _draw(self._figs["sim"], self.sim.plot)
        return None

    def run_ensemble(self) -> None:
        """Run the small noisy ensemble (the button) with a progress bar; show its statistics."""
        self.ensemble_out.clear_output()
        try:
            with self.ensemble_out:
                res = noisy_ensemble(self.design, n_paths=int(self.paths.value), t_end=self.ensemble_t_end,
                                     controller=self.controller.value, progress=self.progress)
        except _REPORTED as exc:
            self.ensemble_text.value = error_html(f"ensemble: {exc}")
            return
        self.ensemble = res
        counts = ", ".join(f"{k}: {v}" for k, v in res.status_counts().items())
        text = f"{res.ds.attrs['n_paths']} paths, {res.ds.attrs['t_end']:g} s, status {counts}"
        if res.n_ok >= MIN_STATIONARY_PATHS:
            st = res.stationary()
            text += (f"; second half: mean error {st['mean_error_nm']:.3g} +- "
                     f"{st['mean_error_se_nm']:.2g} nm, sigma_x {st['sigma_x_nm']:.3g} +- "
                     f"{st['sigma_x_se_nm']:.2g} nm")
        self.ensemble_text.value = f'<div style="font-family:monospace;font-size:12px">{text}</div>'
        handle = res.plot()
        self.images["ensemble"].value = render_png(handle.figure)
        self.images["ensemble"].layout.display = None
        import matplotlib.pyplot as plt  # matplotlib is slow to import: only when drawing

        plt.close(handle.figure)

    def save(self) -> None:
        """Write the current design to the file named in the widget (the button)."""
        try:
            saved = save_design(self.design, self.save_path.value)
        except DesignError as exc:
            self.save_status.value = error_html(str(exc))
            return
        self.saved = saved
        self.save_status.value = f'<div style="font-family:monospace;font-size:12px">{saved.message}</div>'

    def snapshot(self) -> Any:
        """The current state as one static matplotlib figure (region, poles, run, check ratios)."""
        if self.check is None or self.poles is None or self.region is None:
            raise RuntimeError(f"nothing to draw: {self.status.value}")
        return tuning_figure(self.design, check=self.check, poles=self.poles, region=self.region,
                             sim=self.sim)

    @property
    def box_uncertainty(self) -> Uncertainty:
        """The uncertainty the box fields describe (whether or not the box is on)."""
        return Uncertainty(**{k: float(f.value) for k, f in self.box.items()})


def _draw(fig: Any, plot: Any) -> bytes:
    """Clear ``fig``, draw ``plot(ax=...)`` on one axes with fixed margins, return PNG bytes."""
    fig.clf()
    ax = fig.add_subplot()
    fig.subplots_adjust(left=0.16, right=0.97, bottom=0.14, top=0.9)
    plot(ax=ax)
    return render_png(fig)


def guarded_callback(callback: Any, *, output: Any, status: Any = None, on_error: Any = None) -> Any:
    """A widget callback that shows its exceptions in the notebook instead of only in JupyterLab's log.

    ipywidgets runs ``observe``/``on_click`` callbacks outside any cell, so an exception there
    reaches only the browser console and JupyterLab's log pane. The wrapper catches it, appends
    the traceback to ``output`` (an ``ipywidgets.Output``, as stderr) and writes a one-line
    message into ``status`` (an ``ipywidgets.HTML``).

    Parameters
    ----------
    callback : callable
    output : ipywidgets.Output
    status : ipywidgets.HTML, optional
    on_error : callable, optional
        Called with the exception after it is shown.

    Returns
    -------
    callable
        Same arguments as ``callback``; returns its result, or ``None`` after an exception.
    """

    @functools.wraps(callback)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return callback(*args, **kwargs)
        except Exception as exc:  # noqa: BLE001 - a widget callback must never fail silently
            output.append_stderr("".join(traceback.format_exception(exc)))
            if status is not None:
                status.value = error_html(f"{type(exc).__name__}: {exc} (traceback below)")
            if on_error is not None:
                on_error(exc)
            return None

    return wrapper
