"""tqdm progress bars that honour ``NANOFB_NO_PROGRESS`` (set in tests and CI)."""

from __future__ import annotations

import os
from contextlib import contextmanager
from typing import Any


def progress_enabled(enabled: bool | None) -> bool:
    """``enabled`` if given, else on unless the environment sets ``NANOFB_NO_PROGRESS``."""
    if enabled is not None:
        return bool(enabled)
    return os.environ.get("NANOFB_NO_PROGRESS", "") in ("", "0")


class _Null:
    def update(self, n: int = 1) -> None:
        """No-op."""


@contextmanager
def progress_bar(*, total: int, desc: str, enabled: bool | None = None) -> Any:
    """A tqdm bar (or a no-op stand-in) over ``total`` items."""
    if not progress_enabled(enabled):
        yield _Null()
        return
    from tqdm.auto import tqdm

    bar = tqdm(total=total, desc=desc, leave=False)
    try:
        yield bar
    finally:
        bar.close()
