"""The cell store of a resumable sweep: one small JSON file per finished cell, written atomically.

Layout: ``ROOT/<fingerprint[:16]>/settings.json`` and ``ROOT/<fingerprint[:16]>/cell-<index>.json``.
The fingerprint hashes every setting that changes a cell (base design, axes, simulator options,
nanofb version), so a different sweep writing to the same root never reuses a cell; each file
repeats the full fingerprint and its index, and a file that does not match is recomputed.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

from .._io import atomic_write_bytes

__all__ = ["CellStore", "fingerprint"]


def fingerprint(settings: dict[str, Any]) -> str:
    """SHA-256 of the canonical JSON of ``settings``."""
    text = json.dumps(settings, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def _clean(value: Any) -> Any:
    if isinstance(value, float) and value != value:  # NaN: JSON has none
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    return value


class CellStore:
    """Finished cells of one sweep under ``root`` (see the module docstring).

    Parameters
    ----------
    root : path
        Folder of the store (``sweep.nc.cells`` next to ``sweep.nc`` for the CLI).
    fingerprint : str
        Of the sweep's settings.
    settings : dict
        Written once to ``settings.json`` for people reading the store.
    """

    def __init__(self, root: str | os.PathLike[str], fingerprint: str, settings: dict[str, Any]):
        self.fingerprint = fingerprint
        self.dir = Path(root) / fingerprint[:16]
        self._settings = settings
        self._ready = False

    def _prepare(self) -> None:
        """Create the folder and ``settings.json`` on the first write (reading creates nothing)."""
        if self._ready:
            return
        self.dir.mkdir(parents=True, exist_ok=True)
        meta = self.dir / "settings.json"
        if not meta.exists():
            doc = {"fingerprint": self.fingerprint, "settings": self._settings}
            atomic_write_bytes(meta, json.dumps(_clean(doc), indent=1, sort_keys=True).encode())
        self._ready = True

    def path(self, index: int) -> Path:
        """File of cell ``index``."""
        return self.dir / f"cell-{index:06d}.json"

    def load(self, n_cells: int) -> dict[int, dict[str, Any]]:
        """Records of the finished cells, by index (unreadable or foreign files are skipped)."""
        done: dict[int, dict[str, Any]] = {}
        for index in range(n_cells):
            p = self.path(index)
            try:
                rec = json.loads(p.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                continue
            ok = isinstance(rec, dict) and rec.get("index") == index
            if ok and rec.get("fingerprint") == self.fingerprint:
                done[index] = rec
        return done

    def put(self, record: dict[str, Any]) -> None:
        """Store a finished cell (atomically; a rerun of the same cell replaces it)."""
        self._prepare()
        data = json.dumps(_clean(record), sort_keys=True, allow_nan=False).encode()
        atomic_write_bytes(self.path(int(record["index"])), data)
