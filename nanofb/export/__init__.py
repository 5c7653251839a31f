"""Controllers that leave nanofb: the complete sampled controller of a design as JSON, C or python-control.

``nanofb export DESIGN [--format json|c|python-control] [-o FILE]`` calls :func:`export_controller`.
The JSON document (schema ``nanofb.controller``, version 1, :func:`controller_document`) holds
every number of the controller the simulator runs (estimator, integrator, lattice feed-forward,
reference ramp, sample period, units); :func:`c_source` writes it as a C99 header whose double
build reproduces the simulator's commands bit for bit; :func:`load_statespace` reloads a
document's linear part as a discrete ``control.StateSpace``. See ``docs/export.md``.
"""

from __future__ import annotations

import json
import os

from .._io import atomic_write_text
from .._params import Design, DesignError
from ..sim import ControllerEntry
from ._c import c_source as c_source
from ._document import EXPORTABLE as EXPORTABLE
from ._document import SCHEMA as SCHEMA
from ._document import SCHEMA_VERSION as SCHEMA_VERSION
from ._document import check_document as check_document
from ._document import controller_document as controller_document
from ._document import linear_part as linear_part
from ._statespace import linear_matrices as linear_matrices
from ._statespace import load_statespace as load_statespace

__all__ = ["FORMATS", "export_controller", "export_text", "controller_document", "c_source",
           "load_statespace", "linear_matrices", "linear_part", "check_document", "SCHEMA", "SCHEMA_VERSION",
           "EXPORTABLE"]

#: Output formats of :func:`export_controller`.
FORMATS = ("json", "c", "python-control")


def export_text(design: Design, *, format: str = "json", controller: str | ControllerEntry | None = None,
                Ts: float | None = None) -> str:
    """The exported controller as text: JSON (also for ``python-control``, which loads it) or C.

    Parameters
    ----------
    design : Design
        The design whose controller is exported.
    format : str
        One of :data:`FORMATS`.
    controller, Ts
        As :func:`controller_document`.

    Returns
    -------
    str
        The file's content.
    """
    if format not in FORMATS:
        raise DesignError("format", f"unknown format {format!r}; known: {', '.join(FORMATS)}")
    doc = controller_document(design, controller=controller, Ts=Ts)
    if format == "c":
        return c_source(doc)
    if format == "python-control":
        doc["python_control"] = {"loader": "nanofb.export.load_statespace(path)",
                                 "note": "the linear part (no lattice terms) as control.StateSpace(dt=Ts)"}
    return json.dumps(doc, indent=1) + "\n"


def export_controller(design: Design, path: str | os.PathLike[str], *, format: str = "json",
                      controller: str | ControllerEntry | None = None, Ts: float | None = None) -> str:
    """Write the complete sampled controller of ``design`` to ``path`` (atomically); returns the text.

    Parameters
    ----------
    design : Design
        The design whose controller is exported.
    path : str or path-like
        Target file (written through :mod:`nanofb._io`: a reader never sees a partial file).
    format : str
        ``json`` (the versioned document), ``c`` (a C99 header), ``python-control`` (the JSON
        document, which :func:`load_statespace` reloads as a discrete ``StateSpace``).
    controller, Ts
        As :func:`controller_document`.

    Returns
    -------
    str
        The text written.
    """
    text = export_text(design, format=format, controller=controller, Ts=Ts)
    atomic_write_text(path, text)
    return text
