"""nanofb's settings in one place (as python-control's ``config.defaults``).

:data:`defaults` holds the package-wide settings; every layer reads them through
the functions here, never from ``os.environ`` itself:

``"progress"`` (default ``True``)
    Progress bars. Off when ``NANOFB_NO_PROGRESS`` is set to a true value, or
    when tqdm's own ``TQDM_DISABLE`` is set to anything non-empty (tqdm reads it
    as ``bool(text)``). A caller's explicit ``progress=False`` always wins; an
    explicit ``True`` does not override the environment (tests and CI set it).
``"cache"`` (default ``True``)
    The on-disk caches (derived expressions, pint's parsed definitions). Off
    when ``NANOFB_NO_CACHE`` is set to a true value.
``cache_dir()``
    Where the caches live: ``$NANOFB_CACHE_DIR``, else ``$XDG_CACHE_HOME/nanofb``, else
    ``~/.cache/nanofb``.
``"threads"`` (default ``None``: numba's own default)
    Threads of the simulator's parallel kernel; ``NANOFB_THREADS`` sets it.
    Results do not depend on it (counter-based random numbers).
``"debug"`` (default ``False``)
    The command line prints the traceback of an internal error; ``NANOFB_DEBUG``
    (or ``--debug``) turns it on.
``"max_run_seconds"``, ``"max_run_bytes"``, ``"max_samples"``, ``"max_lattice_periods"``
    The cost pre-flight (:func:`nanofb.sim.run_cost`): a ``simulate``, ``validate``
    or ``reproduce`` whose estimated wall time, memory, controller samples per
    path or travel in lattice periods exceeds these refuses to start with a
    :class:`CostError` unless called with ``force=True`` (``--force``). Defaults:
    1 hour, 8 GiB, 1e9 samples, 1e10 periods (beyond that ``sin(2 pi x/a)`` keeps
    fewer than 6 digits of its phase).
``"notice_run_seconds"`` (default 120)
    A run estimated to take longer says so on stderr before it starts (when its
    progress bar is on).

A true value is anything but ``""``, ``0``, ``false``, ``no``, ``off`` (case and
surrounding spaces ignored), so ``NANOFB_NO_PROGRESS=0`` means progress *on*.
The environment is read at each call, so a test may set it with
``monkeypatch.setenv``; assigning ``defaults[...]`` changes the default for
the rest of the process.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Protocol

from ._params import DesignError

__all__ = ["defaults", "env_flag", "progress_enabled", "open_progress_bar", "progress_bar", "cache_enabled",
           "cache_dir", "threads", "debug_enabled", "cost_limits", "CostError", "FALSE_WORDS"]

#: Spellings of "false" in an environment flag (anything else non-empty is true).
FALSE_WORDS = frozenset({"", "0", "false", "no", "off"})

#: Package-wide defaults (see the module notes).
defaults: dict[str, object] = {
    "progress": True,
    "cache": True,
    "threads": None,
    "debug": False,
    "max_run_seconds": 3600.0,
    "max_run_bytes": 8 * 2**30,
    "max_samples": 1e9,
    "max_lattice_periods": 1e10,
    "notice_run_seconds": 120.0,
}

_COST_KEYS = ("max_run_seconds", "max_run_bytes", "max_samples", "max_lattice_periods", "notice_run_seconds")


class CostError(DesignError):
    """A run refused by the cost pre-flight: ``str(err)`` says what is too large and how to override.

    Attributes
    ----------
    problem : str
        What exceeds which limit.
    """

    def __init__(self, problem: str):
        super().__init__("run cost", f"{problem}; pass force=True to run it anyway")
        self.reason = problem

    def text(self, flag: str = "force=True") -> str:
        """The message with the override spelled as ``flag`` (``--force`` on the command line)."""
        return f"run cost: {self.reason}; pass {flag} to run it anyway"


def cost_limits() -> dict[str, float]:
    """The pre-flight limits of :data:`defaults` (``max_run_seconds``, ...) as floats.

    Raises
    ------
    DesignError
        If one is not a positive number.
    """
    out = {}
    for key in _COST_KEYS:
        value = defaults[key]
        if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
            raise DesignError(f"nanofb._config.defaults[{key!r}]",
                              f"must be a positive number, got {value!r}")
        out[key] = float(value)
    return out


def debug_enabled() -> bool:
    """Whether internal errors print their traceback (:data:`defaults` ``["debug"]`` or ``NANOFB_DEBUG``)."""
    return bool(defaults["debug"]) or env_flag("NANOFB_DEBUG")


def env_flag(name: str) -> bool:
    """Whether the environment variable ``name`` is set to a true value (see the module notes)."""
    return os.environ.get(name, "").strip().lower() not in FALSE_WORDS


def progress_enabled(requested: bool | None = None) -> bool:
    """Whether to show a progress bar.

    Parameters
    ----------
    requested : bool or None
        The caller's ``progress=`` argument; ``None`` means the default
        (:data:`defaults` ``["progress"]``).

    Returns
    -------
    bool
        ``False`` if ``requested`` is false, ``NANOFB_NO_PROGRESS`` is true or
        ``TQDM_DISABLE`` is non-empty; else ``requested`` or the default.
    """
    if requested is not None and not requested:
        return False
    if env_flag("NANOFB_NO_PROGRESS") or os.environ.get("TQDM_DISABLE", "") != "":
        return False
    return bool(defaults["progress"]) if requested is None else True


class ProgressBar(Protocol):
    """What :func:`progress_bar` yields: a tqdm bar or a stand-in that ignores updates."""

    def update(self, n: int = 1) -> object:
        """Advance by ``n`` items."""

    def close(self) -> object:
        """Remove the bar."""


class _NoBar:
    def update(self, n: int = 1) -> None:
        """No-op."""

    def close(self) -> None:
        """No-op."""


def open_progress_bar(*, total: int, desc: str, enabled: bool | None = None, unit: str = "it") -> ProgressBar:
    """A tqdm bar over ``total`` items, or a no-op stand-in when :func:`progress_enabled` says no.

    The caller closes it (``bar.close()``); :func:`progress_bar` does that itself.
    """
    if not progress_enabled(enabled):
        return _NoBar()
    from tqdm.auto import tqdm  # tqdm.auto probes for Jupyter widgets: only when a bar is shown

    return tqdm(total=total, desc=desc, unit=unit, leave=False)


@contextmanager
def progress_bar(*, total: int, desc: str, enabled: bool | None = None,
                 unit: str = "it") -> Iterator[ProgressBar]:
    """:func:`open_progress_bar` as a context manager that closes the bar."""
    bar = open_progress_bar(total=total, desc=desc, enabled=enabled, unit=unit)
    try:
        yield bar
    finally:
        bar.close()


def cache_enabled() -> bool:
    """Whether the on-disk caches are used (:data:`defaults` ``["cache"]`` and not ``NANOFB_NO_CACHE``)."""
    return bool(defaults["cache"]) and not env_flag("NANOFB_NO_CACHE")


def cache_dir() -> Path:
    """Root folder of the caches (``$NANOFB_CACHE_DIR``, ``$XDG_CACHE_HOME/nanofb``, ``~/.cache/nanofb``)."""
    explicit = os.environ.get("NANOFB_CACHE_DIR")
    if explicit:
        return Path(explicit).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "nanofb"


def threads() -> int | None:
    """Threads of the simulator kernel: ``NANOFB_THREADS``, else :data:`defaults` ``["threads"]``.

    Raises
    ------
    DesignError
        If ``NANOFB_THREADS`` is not a positive integer.
    """
    text = os.environ.get("NANOFB_THREADS", "").strip()
    if not text:
        value = defaults["threads"]
        return None if value is None else int(value)
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise DesignError("NANOFB_THREADS", f"must be a positive integer, got {text!r}")
    return n
