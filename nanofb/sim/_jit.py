"""``njit`` for the simulator's kernels: numba's, with on-disk caching when numba can cache.

numba caches compiled kernels beside the sources (``__pycache__``) or in a user
cache folder (``NUMBA_CACHE_DIR``, else one under ``HOME``). Where none is
writable (a read-only install without a home, a locked-down container),
``numba.njit(cache=True)`` raises ``cannot cache function ...: no locator
available`` when the module is imported. This decorator then compiles the
function without caching: the first run of each process compiles the kernels
again (about 10 s), nothing else changes.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

import numba

__all__ = ["njit", "caching_disabled"]

_log = logging.getLogger("nanofb.sim")
#: Names of the functions compiled without a cache in this process (see the module notes).
caching_disabled: list[str] = []


def njit(*args: Any, **options: Any) -> Any:
    """``numba.njit(**options)``, falling back to ``cache=False`` where numba has no cache locator.

    Use as ``@njit(cache=True, error_model="numpy")`` (or bare ``@njit``).
    """
    if args and callable(args[0]) and not options:
        return _compile(args[0], {})

    def decorate(func: Callable[..., Any]) -> Any:
        return _compile(func, options)

    return decorate


def _compile(func: Callable[..., Any], options: dict[str, Any]) -> Any:
    if not options.get("cache"):
        return numba.njit(**options)(func)
    try:
        return numba.njit(**options)(func)
    except RuntimeError as exc:
        if "no locator available" not in str(exc):
            raise
        caching_disabled.append(func.__qualname__)
        _log.debug("numba cannot cache %s (%s): compiling without a cache", func.__qualname__, exc)
        return numba.njit(**{**options, "cache": False})(func)
