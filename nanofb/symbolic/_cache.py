"""On-disk cache of the derived symbolic expressions.

Deriving the error system, the Lyapunov covariances and the condition
expressions takes sympy several seconds; every ``nanofb`` process used to pay
that on start. A function decorated with :func:`disk_cached` is still the
derivation: on a miss it runs, and its result (sympy expressions, matrices,
polynomials and the frozen dataclasses holding them) is stored; on a hit the
stored expressions are read back. Numeric code lambdifies the expressions it
gets either way, so a cache hit changes no number.

Where and when
--------------
* Directory: ``$NANOFB_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/nanofb``,
  else ``~/.cache/nanofb``; entries live in its ``symbolic/`` folder, one file
  per function and argument set.
* ``NANOFB_NO_CACHE`` set to anything but ``""``, ``0``, ``false``, ``no``,
  ``off`` disables reading and writing (the in-process memo stays); the
  setting is read by :func:`nanofb._config.cache_enabled`.
* Every entry records the :func:`source_fingerprint` -- a SHA-256 of the
  source files of ``nanofb/symbolic`` (every derivation lives there), the sympy, mpmath
  and Python versions and the cache format -- and an HMAC of its payload (see
  below). An entry whose fingerprint differs (stale) or whose payload does not
  authenticate or load (corrupt) is ignored, derived again and overwritten.
* Writes go to a temporary file in the same folder, then ``os.replace``
  (:func:`nanofb._io.atomic_write_bytes`): readers see the old entry or the new
  one, never a partial one. A cache that cannot be written (read-only home)
  only costs the derivation.

Data only, and authenticated
----------------------------
An entry is JSON: a header line and a node table (:mod:`nanofb.symbolic._serial`)
that names sympy classes from a fixed allow-list, symbols with their
assumptions, exact numbers, and the dataclasses and functions of
``nanofb.symbolic``. Loading it builds those objects and nothing else: no
pickle, no ``eval``, and no text is ever handed to ``sympify`` -- a string node
may only be a dict key or a dataclass field declared ``str``, and every
argument of an operation or a matrix must itself be a rebuilt sympy object.
(Before format 3 a string could sit where an expression belongs; the first
``sympify`` downstream, e.g. in ``nanofb check``, then parsed it as Python and a
planted ``__import__('os').system(...)`` ran. The SHA-256 in the header did not
stop it: it had no key, so whoever can write the folder can recompute it.)

A checksum alone authenticates nothing, so every entry also carries an
HMAC-SHA256 of its name, key, fingerprint and payload under a per-installation
secret: 32 bytes from :mod:`secrets`, created on first use in
``<cache dir>/secret`` with mode 0600 (:func:`nanofb._io.private_key`; a file
there that is a link, not owned by this user, readable by others or of the
wrong size is replaced, which invalidates every entry). An entry whose MAC does
not verify -- planted, edited, or written under another secret -- is counted
``corrupt``, derived again and overwritten, without its payload being decoded.
When the secret cannot be read or created the disk is not used at all (derive
every time). What this does not stop: a process of the same user, which can
read the secret (it can run code as that user anyway).

Exactness
---------
Compound expressions are rebuilt with ``evaluate=False`` from their stored
arguments, so the loaded tree is the derived tree (re-evaluating could rewrite
unevaluated forms such as ``2*(x + y)``). Before an entry is written it is
loaded back and compared by :func:`canonical_form` (``srepr`` of every
expression); an entry that does not round-trip exactly is not stored.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import hmac
import inspect
import json
import logging
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import mpmath
import sympy as sp

from .._config import cache_dir, cache_enabled
from .._io import atomic_write_bytes, private_key
from ._serial import decode, encode

__all__ = [
    "disk_cached",
    "cache_dir",
    "clear_cache",
    "cache_stats",
    "source_fingerprint",
    "canonical_form",
    "CACHE_FORMAT",
]

_log = logging.getLogger("nanofb.cache")

#: Version of the entry layout (3: HMAC-authenticated node tables, strings only as keys and ``str``
#: fields; 2: JSON node tables of :mod:`._serial` with an unkeyed SHA-256; 1 was pickle).
CACHE_FORMAT = 3
_MAGIC = b"nanofb-symbolic-cache\n"
_SUFFIX = ".json"
_SUBDIR = "symbolic"
_SECRET = "secret"

F = TypeVar("F", bound=Callable[..., Any])

#: Counters of this process (see :func:`cache_stats`).
_STATS = dict.fromkeys(("hits", "misses", "stale", "corrupt", "writes", "write_errors", "not_exact"), 0)
_REGISTRY: list[Any] = []


# ------------------------------------------------------------------ settings
def _source_roots() -> tuple[Path, ...]:
    return (Path(__file__).resolve().parent,)


def fingerprint_of(roots: tuple[Path, ...], *, versions: str) -> str:
    """SHA-256 over every ``*.py`` file below ``roots`` (relative path and bytes) and ``versions``."""
    h = hashlib.sha256()
    h.update(versions.encode())
    for root in roots:
        for path in sorted(root.rglob("*.py")):
            data = path.read_bytes()
            h.update(f"{root.name}/{path.relative_to(root).as_posix()}\0{len(data)}\0".encode())
            h.update(data)
    return h.hexdigest()


def _versions() -> str:
    py = f"{sys.version_info.major}.{sys.version_info.minor}"
    return f"format={CACHE_FORMAT};sympy={sp.__version__};mpmath={mpmath.__version__};python={py}"


@functools.lru_cache(maxsize=1)
def source_fingerprint() -> str:
    """Key of every entry: the sources of ``nanofb/symbolic`` plus versions.

    Computed once, when this module is imported, so that it describes the code
    the process runs even if the files are edited later.
    """
    return fingerprint_of(_source_roots(), versions=_versions())


def cache_stats() -> dict[str, int]:
    """Counters of this process: hits, misses, stale, corrupt, writes, write_errors, not_exact."""
    return dict(_STATS)


def clear_cache(*, memory: bool = True, disk: bool = True) -> int:
    """Forget the derived expressions: the in-process memos and/or the entries on disk.

    Parameters
    ----------
    memory : bool, optional
        Empty the memo of every :func:`disk_cached` function of this process.
    disk : bool, optional
        Delete the entry files (and left-over temporary files) of :func:`cache_dir`.

    Returns
    -------
    int
        Number of files removed.
    """
    if memory:
        for wrapper in _REGISTRY:
            wrapper.cache_clear()
    folder = cache_dir() / _SUBDIR
    removed = 0
    if disk and folder.is_dir():
        for path in folder.iterdir():
            temporary = path.name.startswith(".") and ".part" in path.name
            if path.suffix in (_SUFFIX, ".pkl") or temporary:
                path.unlink(missing_ok=True)
                removed += 1
    return removed


# ------------------------------------------------------------ canonical form
def canonical_form(obj: Any) -> str:
    """Exact text of a derivation result: ``srepr`` of every expression, recursively.

    Two results with the same canonical form hold identical expression trees
    (same classes, same argument order, same assumptions on the symbols).
    """
    return json.dumps(_canon(obj), separators=(",", ":"))


def _canon(x: Any) -> Any:
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return [type(x).__qualname__, {f.name: _canon(getattr(x, f.name)) for f in dataclasses.fields(x)}]
    if isinstance(x, sp.Poly):
        return ["Poly", sp.srepr(x.as_expr()), [sp.srepr(g) for g in x.gens], str(x.domain)]
    if isinstance(x, sp.MatrixBase):
        return [type(x).__name__, list(x.shape), [sp.srepr(e) for e in x]]
    if isinstance(x, sp.Basic):
        return sp.srepr(x)
    if isinstance(x, tuple | list):
        return [type(x).__name__, [_canon(e) for e in x]]
    if isinstance(x, dict):
        return ["dict", [[_canon(k), _canon(v)] for k, v in x.items()]]
    if x is None or isinstance(x, bool | int | float | str):
        return repr(x)
    raise TypeError(f"cannot put a {type(x).__name__} in the symbolic cache")


# ------------------------------------------------------------------- payload
def _dumps(obj: Any) -> bytes:
    """The JSON payload of a derivation result (:func:`._serial.encode`)."""
    return json.dumps(encode(obj), separators=(",", ":"), allow_nan=False).encode()


def _loads(data: bytes) -> Any:
    """A derivation result from its JSON payload; ``ValueError`` for anything else."""
    return decode(json.loads(data.decode("utf-8")))


# ------------------------------------------------------------ authentication
_SECRETS: dict[str, bytes] = {}


def _secret() -> bytes | None:
    """The per-installation key (see module notes), or ``None`` when it cannot be had."""
    path = cache_dir() / _SECRET
    if str(path) not in _SECRETS:
        try:
            _SECRETS[str(path)] = private_key(path)
        except OSError as exc:
            _STATS["write_errors"] += 1
            _log.debug("no cache secret (%s): the disk cache is not used", exc)
            return None
    return _SECRETS[str(path)]


def entry_mac(secret: bytes, name: str, key_hash: str, fingerprint: str, payload: bytes) -> str:
    """HMAC-SHA256 (hex) of an entry under ``secret``: name, key, fingerprint and payload."""
    mac = hmac.new(secret, digestmod=hashlib.sha256)
    for part in (name.encode(), key_hash.encode(), fingerprint.encode()):
        mac.update(len(part).to_bytes(8, "big") + part)
    mac.update(payload)
    return mac.hexdigest()


# ---------------------------------------------------------------- entries
def _entry_path(name: str, key_hash: str) -> Path:
    return cache_dir() / _SUBDIR / f"{name}-{key_hash[:20]}{_SUFFIX}"


_COUNTER = {"hit": "hits", "miss": "misses", "stale": "stale", "corrupt": "corrupt"}
#: What loading a damaged or hostile payload may raise (json, the node table, sympy constructors).
_LOAD_ERRORS = (ValueError, TypeError, KeyError, IndexError, AttributeError, RecursionError, OverflowError,
                ZeroDivisionError, MemoryError)


def _read(path: Path, name: str, key_hash: str, secret: bytes) -> tuple[str, Any]:
    """``("hit", value)``, ``("miss" | "stale" | "corrupt", None)``; decodes only an authentic payload."""
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        return "miss", None
    except OSError as exc:
        _log.debug("cannot read %s (%s): deriving", path, exc)
        return "miss", None
    if not raw.startswith(_MAGIC):
        return "corrupt", None
    head_end = raw.find(b"\n", len(_MAGIC))
    try:
        header = json.loads(raw[len(_MAGIC):head_end]) if head_end > 0 else None
    except ValueError:
        header = None
    if not isinstance(header, dict) or header.get("entry") != name or header.get("key") != key_hash:
        return "corrupt", None
    payload = raw[head_end + 1:]
    if header.get("fingerprint") != source_fingerprint():
        return "stale", None
    mac = header.get("hmac")
    expected = entry_mac(secret, name, key_hash, source_fingerprint(), payload)
    if not isinstance(mac, str) or not hmac.compare_digest(mac, expected):
        _log.debug("%s does not authenticate: deriving", path)
        return "corrupt", None
    try:
        return "hit", _loads(payload)
    except _LOAD_ERRORS as exc:
        _log.debug("cannot load %s (%s): deriving", path, exc)
        return "corrupt", None


def _write(path: Path, name: str, key_hash: str, value: Any, secret: bytes) -> None:
    try:
        payload = _dumps(value)
        exact = canonical_form(_loads(payload)) == canonical_form(value)
    except _LOAD_ERRORS as exc:
        _log.debug("%s is not cacheable (%s)", name, exc)
        exact = False
    if not exact:
        _STATS["not_exact"] += 1
        _log.debug("%s does not round-trip exactly: not cached", name)
        return
    fp = source_fingerprint()
    header = {"entry": name, "key": key_hash, "fingerprint": fp,
              "hmac": entry_mac(secret, name, key_hash, fp, payload), "sympy": sp.__version__}
    data = _MAGIC + json.dumps(header).encode() + b"\n" + payload
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(path, data)
        _STATS["writes"] += 1
    except OSError as exc:
        _STATS["write_errors"] += 1
        _log.debug("cannot write %s (%s): not cached", path, exc)


def _arg_text(x: Any) -> str:
    if isinstance(x, sp.Basic | sp.MatrixBase) or (isinstance(x, tuple | list | dict) and x):
        return canonical_form(x)
    return repr(x)


# -------------------------------------------------------------- decorator
def disk_cached(func: F) -> F:
    """Memoize a derivation in the process and on disk (see module notes).

    Parameters
    ----------
    func : callable
        A pure derivation: its result depends only on its arguments and on the
        sources the :func:`source_fingerprint` covers, and is built of sympy
        objects, frozen dataclasses, tuples, lists, dicts and plain scalars.

    Returns
    -------
    callable
        Same signature. The arguments are bound with defaults applied, so
        ``f("paper")`` and ``f(model="paper")`` are one entry; sympy arguments
        are keyed by their :func:`canonical_form`. It has ``cache_clear()``
        (the in-process memo only) and ``cache_path(*args, **kwargs)`` (the
        entry file of those arguments).
    """
    name = f"{func.__module__}.{func.__qualname__}"
    signature = inspect.signature(func)
    memo: dict[str, Any] = {}

    def key_of(args: tuple, kwargs: dict) -> str:
        bound = signature.bind(*args, **kwargs)
        bound.apply_defaults()
        text = ";".join(f"{k}={_arg_text(v)}" for k, v in bound.arguments.items())
        return hashlib.sha256(text.encode()).hexdigest()

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        key = key_of(args, kwargs)
        if key in memo:
            return memo[key]
        secret = _secret() if cache_enabled() else None
        if secret is None:
            value = memo[key] = func(*args, **kwargs)
            return value
        path = _entry_path(name, key)
        status, value = _read(path, name, key, secret)
        _STATS[_COUNTER[status]] += 1
        if status != "hit":
            if status != "miss":
                _log.debug("%s entry %s: deriving again", status, path)
            value = func(*args, **kwargs)
            _write(path, name, key, value, secret)
        memo[key] = value
        return value

    wrapper.cache_clear = memo.clear  # type: ignore[attr-defined]
    wrapper.cache_path = lambda *a, **k: _entry_path(name, key_of(a, k))  # type: ignore[attr-defined]
    _REGISTRY.append(wrapper)
    return wrapper  # type: ignore[return-value]


source_fingerprint()
