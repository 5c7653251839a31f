"""The cell store of a resumable sweep: one small JSON file per finished cell, written atomically.

Layout: ``ROOT/<fingerprint[:16]>/settings.json`` and ``ROOT/<fingerprint[:16]>/cell-<index>.json``.
The fingerprint hashes every setting that changes a cell (base design, axes, simulator options,
nanofb version), so a different sweep writing to the same root never reuses a cell; each file
repeats the full fingerprint and its index and carries a checksum over its content
(:func:`nanofb.sweep._cells.record_checksum`). Reading verifies every file
(:func:`nanofb.sweep._cells.verify_record`: checksum, keys, types, finite values, status counts);
a file that fails is not used -- its cell is recomputed and overwritten, with a
:class:`CellStoreWarning` naming the file and the reason. Edited values, a ``NaN`` token, a
deleted key or a wrong type therefore never reach a result. The checksum has no key (a store
stays valid when copied to another machine): it catches edits and damage, and the schema
catches implausible values even under a recomputed checksum, but a deliberate forgery of
plausible values with the checksum recomputed is not detected.
"""

from __future__ import annotations

import hashlib
import json
import os
import warnings
from pathlib import Path
from typing import Any

from .._io import atomic_write_bytes
from ._cells import record_checksum, verify_record

__all__ = ["CellStore", "CellStoreWarning", "fingerprint"]


class CellStoreWarning(UserWarning):
    """A stored cell failed verification and is recomputed (the message names the file)."""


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
        """Records of the finished cells that pass verification, by index.

        The paths per cell the status counts must add up to are the settings' ``n_paths``.
        A missing file is a cell still to run; a file that cannot be read, parsed or verified
        (:func:`~nanofb.sweep._cells.verify_record`) is left out with a :class:`CellStoreWarning`
        naming it, so that its cell is recomputed.
        """
        done: dict[int, dict[str, Any]] = {}
        n_paths = self._settings.get("n_paths")
        for index in range(n_cells):
            p = self.path(index)
            try:
                raw = p.read_bytes()
            except FileNotFoundError:
                continue
            except OSError as exc:
                reason = f"cannot be read ({exc.strerror or exc})"
            else:
                try:
                    rec = json.loads(raw.decode("utf-8"))
                except (UnicodeDecodeError, ValueError, RecursionError):
                    reason = "is not valid JSON"
                else:
                    reason = verify_record(rec, index, self.fingerprint, n_paths)
                    if not reason:
                        done[index] = {k: v for k, v in rec.items() if k != "checksum"}
                        continue
            warnings.warn(f"sweep cell store: {p}: {reason}; recomputing cell {index}",
                          CellStoreWarning, stacklevel=2)
        return done

    def put(self, record: dict[str, Any]) -> None:
        """Store a finished cell with its checksum (atomically; a rerun of the same cell replaces it)."""
        self._prepare()
        clean = {k: v for k, v in _clean(record).items() if k != "checksum"}
        clean["checksum"] = record_checksum(clean)
        data = json.dumps(clean, sort_keys=True, allow_nan=False).encode()
        atomic_write_bytes(self.path(int(record["index"])), data)
