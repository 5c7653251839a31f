"""Design files: TOML with every quantity a string carrying units.

A file is read only if it is a regular file of at most :data:`MAX_FILE_BYTES`
(a FIFO, device or folder is refused before a blocking read), decoded as UTF-8
(a byte-order mark is dropped; UTF-16 and other encodings are named), parsed
by ``tomllib`` (too deep nesting is a malformed file), and each quantity by the
grammar of :mod:`nanofb._quantity` (never evaluated). The design must lie in
the plausible ranges of :data:`nanofb._ranges.RANGES`. Every problem is one
:class:`~nanofb._params.DesignError` line naming the file and the key.
Files are written by ``tomli_w``, atomically, and read back before they are.
"""

from __future__ import annotations

import os
import stat
import tomllib
from dataclasses import MISSING, asdict, fields
from pathlib import Path
from typing import Any

import tomli_w

from . import _schema
from ._io import atomic_write_text
from ._params import (
    ControllerParams,
    Design,
    DesignError,
    Initial,
    Motion,
    Plant,
    Spec,
    Uncertainty,
)
from ._quantity import _show, parse_quantity
from ._ranges import check_ranges

__all__ = ["load_design", "loads_design", "dump_design", "design_to_toml", "parse_quantity", "ACCEPTED_KEYS",
           "CHOICE_KEYS", "MAX_FILE_BYTES", "MAX_NAME_CHARS"]

_SECTIONS: dict[str, type] = {
    "plant": Plant,
    "motion": Motion,
    "controller": ControllerParams,
    "uncertainty": Uncertainty,
    "initial": Initial,
    "spec": Spec,
}
_REQUIRED = ("plant", "motion", "controller")

#: Keys that are not quantities: a string from a list of choices, or a TOML boolean ("bool")
#: (a view of :mod:`nanofb._schema`).
CHOICE_KEYS: dict[tuple[str, str], tuple[str, ...] | str] = _schema.CHOICES
#: Accepted keys per section with their internal unit (any unit of the same dimension is
#: accepted; ``"choice"`` for a choice or boolean), aliases included: ``sqrt_D_xi`` /
#: ``sqrt_D_eta`` [nN s**0.5] are alternatives to ``D_xi`` / ``D_eta`` (:mod:`nanofb._schema`).
ACCEPTED_KEYS: dict[str, dict[str, str]] = _schema.ACCEPTED_KEYS

#: Largest design file read (a design is well under 4 KiB).
MAX_FILE_BYTES = 1 << 20
#: Longest design name.
MAX_NAME_CHARS = 200
_BOM = b"\xef\xbb\xbf"


def loads_design(text: str, source: str = "<string>") -> Design:
    """Parse a design from TOML text.

    Parameters
    ----------
    text : str
        The TOML document (a leading byte-order mark is ignored).
    source : str
        Name used in error messages.

    Returns
    -------
    Design

    Raises
    ------
    DesignError
        One-line message naming ``source``, the key and the problem.
    """
    if not isinstance(text, str):
        raise DesignError("<toml>", f"expected text, got {type(text).__name__}", source)
    text = text.removeprefix("\ufeff")
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise DesignError("<toml>", f"malformed TOML: {exc}", source) from None
    except RecursionError:
        raise DesignError("<toml>", "malformed TOML: arrays or tables nested too deeply", source) from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        raise DesignError("<toml>", f"malformed TOML: {str(exc).splitlines()[0][:80]}", source) from None
    try:
        design = _from_dict(doc, Path(source).stem)
        check_ranges(design)
    except DesignError as exc:
        raise exc.with_file(source) from None
    return design


def load_design(path: str | os.PathLike[str]) -> Design:
    """Read a design file (see README, "Design files").

    Only a regular file of at most :data:`MAX_FILE_BYTES` in UTF-8 (with or
    without a byte-order mark) is read: a folder, FIFO, device or socket is
    refused without opening it for a blocking read.

    Raises
    ------
    DesignError
        If the file is missing, unreadable, not a regular file, too large, not
        UTF-8, malformed, or any key is unknown, missing, of the wrong
        dimension, non-finite or out of range.
    """
    p = Path(path)
    return loads_design(_decode(_read_limited(p), str(p)), str(p))


def _read_limited(p: Path) -> bytes:
    def fail(problem: str) -> DesignError:
        return DesignError("<file>", problem, str(p))

    try:
        st = os.stat(p)
    except OSError as exc:
        raise fail(f"cannot read: {exc.strerror or exc}") from None
    except ValueError as exc:  # an embedded NUL byte in the name
        raise fail(f"cannot read: {exc}") from None
    if stat.S_ISDIR(st.st_mode):
        raise fail("is a folder, not a design file")
    if not stat.S_ISREG(st.st_mode):
        raise fail("not a regular file (a FIFO, device or socket): not read")
    if st.st_size > MAX_FILE_BYTES:
        raise fail(f"too large ({st.st_size} bytes; a design file has at most {MAX_FILE_BYTES} bytes)")
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0)
    try:
        fd = os.open(p, flags)
    except OSError as exc:
        raise fail(f"cannot read: {exc.strerror or exc}") from None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):  # replaced between stat and open
            raise fail("not a regular file (a FIFO, device or socket): not read")
        chunks, size = [], 0
        while size <= MAX_FILE_BYTES:
            chunk = os.read(fd, MAX_FILE_BYTES + 1 - size)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as exc:
        raise fail(f"cannot read: {exc.strerror or exc}") from None
    finally:
        os.close(fd)
    if size > MAX_FILE_BYTES:
        raise fail(f"too large (more than {MAX_FILE_BYTES} bytes)")
    return b"".join(chunks)


def _decode(data: bytes, source: str) -> str:
    """UTF-8 text of a design file; a UTF-8 BOM is dropped, any other encoding is named and refused."""
    data = data.removeprefix(_BOM)
    if data.startswith((b"\xff\xfe", b"\xfe\xff")) or (len(data) >= 4 and data[1:4:2] == b"\0\0"):
        raise DesignError("<file>", "UTF-16 text: save the design file as UTF-8", source)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1
        raise DesignError("<file>", f"not UTF-8 text: byte 0x{data[exc.start]:02x} on line {line}; save the "
                          "design file as UTF-8", source) from None


def _from_dict(doc: dict[str, Any], default_name: str) -> Design:
    name = default_name
    meta = doc.get("design", {})
    if not isinstance(meta, dict):
        raise DesignError("design", "must be a table")
    for key in meta:
        if key not in ("name", "description"):
            raise DesignError(f"design.{key}", "unknown key (accepted: name, description)")
    for key in ("name", "description"):
        if key in meta and not isinstance(meta[key], str):
            raise DesignError(f"design.{key}", f"expected a string, got {_show(meta[key])}")
    if "name" in meta:
        name = meta["name"]
        if not 0 < len(name) <= MAX_NAME_CHARS:
            raise DesignError("design.name", f"must have 1 to {MAX_NAME_CHARS} characters, got {len(name)}")
    for sec in doc:
        if sec != "design" and sec not in _SECTIONS:
            raise DesignError(sec, f"unknown section (accepted: design, {', '.join(_SECTIONS)})")
    for sec in _REQUIRED:
        if sec not in doc:
            raise DesignError(sec, "missing section")
    parsed: dict[str, dict[str, Any]] = {}
    given: dict[str, list[tuple[_schema.Key, _schema.Alias, float]]] = {}  # aliases as written
    for sec in _SECTIONS:
        if sec not in doc:
            continue
        table = doc[sec]
        if not isinstance(table, dict):
            raise DesignError(sec, "must be a table")
        parsed[sec], given[sec] = _parse_section(sec, table)
    context = {k: v for values in parsed.values() for k, v in values.items() if isinstance(v, float)}
    parts: dict[str, Any] = {}
    for sec, cls in _SECTIONS.items():
        if sec not in parsed:
            continue
        values = parsed[sec]
        names = {f.name for f in fields(cls)}
        for base, alt, val in given[sec]:
            missing = [n for n in alt.needs if n not in context]
            if missing:
                raise DesignError(f"{sec}.{alt.name}", f"needs {', '.join(missing)} in the file")
            values[base.name] = alt.to_base(val, context)  # "0.1" squares to 0.01, not 0.010000000000000002
            if alt.name in names:  # an alias the dataclass keeps as given (plant.temperature)
                values[alt.name] = val
        required = [
            f.name for f in fields(cls) if f.default is MISSING and f.default_factory is MISSING
        ]
        for key in required:
            if key not in values:
                alts = [a.name for a in _schema.key(key).aliases] if key in _schema.UNITS else []
                alt = f" (or {' or '.join(alts)})" if alts else ""
                raise DesignError(f"{sec}.{key}", f"missing key{alt}")
        parts[sec] = cls(**values)
    return Design(name=name, **parts)


def _parse_section(sec: str, table: dict[str, Any]
                   ) -> tuple[dict[str, Any], list[tuple[_schema.Key, _schema.Alias, float]]]:
    """The values of one section by the schema: quantities and choices, and the aliases given."""
    accepted = ACCEPTED_KEYS[sec]
    values: dict[str, Any] = {}
    aliases: list[tuple[_schema.Key, _schema.Alias, float]] = []
    for key, raw in table.items():
        if key not in accepted:
            raise DesignError(f"{sec}.{key}", f"unknown key (accepted: {', '.join(sorted(accepted))})")
        if (sec, key) in CHOICE_KEYS:
            values[key] = _parse_choice(raw, CHOICE_KEYS[(sec, key)], f"{sec}.{key}")
            continue
        val = parse_quantity(raw, accepted[key], f"{sec}.{key}")
        found = _schema.alias(key)
        if found is None:
            values[key] = val
            continue
        base, alt = found
        others = [n for n in (base.name, *(a.name for a in base.aliases)) if n != key and n in table]
        if others:
            raise DesignError(f"{sec}.{key}", f"give either {key} or {others[0]}, not both")
        if alt.sign == "nonnegative" and val < 0 or alt.sign == "positive" and not val > 0:
            raise DesignError(f"{sec}.{key}", f"must be {'>= 0' if alt.sign == 'nonnegative' else '> 0'}")
        aliases.append((base, alt, val))
    return values, aliases


def _parse_choice(raw: Any, choices: tuple[str, ...] | str, key: str) -> Any:
    """A TOML boolean (``choices == "bool"``) or one string of ``choices``."""
    if choices == "bool":
        if not isinstance(raw, bool):
            raise DesignError(key, f"expected true or false (a TOML boolean), got {_show(raw)}")
        return raw
    if not isinstance(raw, str) or raw not in choices:
        extra = (" (ideal/analysis are idealizations a design may not choose: pass --controller to "
                 "simulate/validate instead)" if raw in ("ideal", "analysis") else "")
        raise DesignError(key, f"expected one of {', '.join(map(repr, choices))}, got {_show(raw)}{extra}")
    return raw


def _fmt(value: Any, name: str) -> Any:
    """A field's TOML value: a choice or boolean as is, a pure number as a float, else the number
    in the key's file unit (:data:`nanofb._schema.FILE_UNITS`, the same number as the internal one)."""
    if isinstance(value, bool | str):
        return value
    unit = _schema.FILE_UNITS[name]
    if unit == "1":
        return value if isinstance(value, int) else float(value)  # an integer key (dac_bits) stays one
    return f"{value!r} {unit}"


def _comment_line(line: str) -> str:
    """A TOML comment line: characters TOML forbids in comments (controls but tab) escaped."""
    safe = "".join(c if (c.isprintable() or c == "\t") else f"\\x{ord(c):02x}" for c in line)
    return f"# {safe}".rstrip()


def design_to_toml(design: Design, comment: str | None = None) -> str:
    """Serialize a design to TOML that :func:`loads_design` reads back to the same design.

    The document is written by ``tomli_w`` (any name is quoted correctly) and
    checked by reading it back.

    Raises
    ------
    DesignError
        If the text does not read back to ``design`` (a design outside the
        plausible ranges, say).
    """
    doc: dict[str, Any] = {"design": {"name": design.name}}
    sections = {
        "plant": design.plant,
        "motion": design.motion,
        "controller": design.controller,
        "uncertainty": design.uncertainty,
        "initial": design.initial,
        "spec": design.spec,
    }
    defaults = {"controller": {"estimator": "paper", "feedforward": True}, "plant": {"friction": "smooth"}}
    for sec, obj in sections.items():
        if obj is None:
            continue
        skip = defaults.get(sec, {})
        doc[sec] = {key: _fmt(value, key) for key, value in asdict(obj).items()
                    if value is not None and not (key in skip and skip[key] == value)}
        if sec == "plant" and design.plant.temperature is not None:
            del doc[sec]["D_xi"]  # it follows from the temperature
    head = [_comment_line(c) for c in comment.splitlines()] if comment else []
    text = "\n".join(head + [""] if head else []) + tomli_w.dumps(doc)
    back = loads_design(text, "<written design>")
    if back != design:
        raise DesignError("<written design>", "does not read back to the same design")
    return text


def dump_design(design: Design, path: str | os.PathLike[str], comment: str | None = None) -> Path:
    """Write ``design`` to ``path`` as TOML (atomically, :mod:`nanofb._io`); returns the path."""
    text = design_to_toml(design, comment)
    return atomic_write_text(path, text)
