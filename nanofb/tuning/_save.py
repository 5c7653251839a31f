"""The tuner's "save design" button: write a design file that ``nanofb check`` accepts."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from .._design_file import dump_design, load_design
from .._params import Design, DesignError
from ..check import check_design

if TYPE_CHECKING:
    from ..check import CheckResult

__all__ = ["SavedDesign", "save_design"]


@dataclass(frozen=True)
class SavedDesign:
    """A written design file.

    Attributes
    ----------
    path : Path
    design : Design
        The design read back from ``path`` (equal to the one saved).
    check : CheckResult
        ``nanofb check`` of the file's design (default margin).
    """

    path: Path
    design: Design
    check: CheckResult

    @property
    def message(self) -> str:
        """One line for the tuner: where, and how the check came out."""
        failed = self.check.failed
        verdict = "all conditions pass" if not failed else f"{len(failed)} condition(s) fail: " + ", ".join(
            c.name for c in failed)
        return f"saved {self.path} ({verdict}; `nanofb check {self.path}` exits {0 if not failed else 1})"


def save_design(design: Design, path: str | os.PathLike[str], *, overwrite: bool = True,
                comment: str | None = None) -> SavedDesign:
    """Write ``design`` as a TOML design file and read it back.

    Parameters
    ----------
    design : Design
    path : str or path-like
        Destination (``.toml``); the folder must exist.
    overwrite : bool, optional
        Replace an existing file (default ``True``).
    comment : str, optional
        Comment lines at the top (default: where the file came from).

    Returns
    -------
    SavedDesign

    Raises
    ------
    DesignError
        The path is unusable (missing folder, a directory, exists and
        ``overwrite`` is false), or the file does not read back to the same design.
    """
    if not isinstance(design, Design):
        raise TypeError(f"design must be a Design, got {type(design).__name__}")
    p = Path(path)
    if p.suffix != ".toml":
        raise DesignError("<file>", "a design file name must end in .toml", str(p))
    if p.is_dir():
        raise DesignError("<file>", "is a directory", str(p))
    if p.exists() and not overwrite:
        raise DesignError("<file>", "exists (pass overwrite=True to replace it)", str(p))
    if not p.parent.is_dir():
        raise DesignError("<file>", f"folder {str(p.parent)!r} does not exist", str(p))
    text = comment if comment is not None else f"written by the nanofb gain tuner from design {design.name!r}"
    try:
        dump_design(design, p, comment=text)
    except OSError as exc:
        raise DesignError("<file>", f"cannot write: {exc.strerror or exc}", str(p)) from None
    back = load_design(p)
    if back != design:
        raise DesignError("<file>", "the written file does not read back to the same design", str(p))
    return SavedDesign(p, back, check_design(back))
