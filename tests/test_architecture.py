"""The package's layers: no module imports a higher layer (``docs/architecture.md`` mirrors the list).

Every import of every module counts, at module level, inside functions and
under ``TYPE_CHECKING``. A module may import its own package and any strictly
lower layer. Imports inside functions must say why in words (a comment on the line or
the line above; ``# noqa`` and other tool directives are no reason): they are for heavy
third-party libraries, and in ``cli`` for the layers that import the simulator (numba), so
that ``nanofb --help`` stays fast. No module lies outside the layers, no two modules import
each other (directly or round a circle, however lazily), and no module imports a private
module or name of another package: it imports what that package re-exports.
"""

from __future__ import annotations

import ast
import io
import re
import tokenize
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / "nanofb"

#: The layers, bottom up. Entries are module or package names; the root package ``nanofb`` (the
#: facade, its ``__init__``) stands for itself only, so a module that no entry names has no layer.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("nanofb._schema",),  # the design keys' schema (stdlib only), read by _params and every table of keys
    ("nanofb._version", "nanofb._params", "nanofb._io"),
    ("nanofb._config", "nanofb._ranges", "nanofb.html"),
    ("nanofb._quantity",),
    ("nanofb._design_file", "nanofb._presets"),
    ("nanofb._inputs",),
    ("nanofb.symbolic", "nanofb.plot"),
    ("nanofb.estimators",),  # causal estimators: above _params, below sim and analysis
    ("nanofb.sim",),
    ("nanofb.export",),  # the sampled controller as JSON, C, python-control: above sim, below cli
    ("nanofb.check",),
    ("nanofb.analysis",),
    ("nanofb.validate",),
    ("nanofb.sweep",),  # parameter sweeps: above validate, below design and cli
    ("nanofb.design",),  # validated design search: above validate/sweep, below report/cli
    ("nanofb.report", "nanofb.tuning"),
    ("nanofb.cli",),
    ("nanofb", "nanofb.__main__"),  # the public facade (re-exports) and `python -m nanofb`
    ("nanofb._dev",),  # developer tooling (needs the dev extra)
)
ROOT = "nanofb"

#: Internal imports allowed inside functions, by importing package (with the reason they are lazy).
LAZY_INTERNAL = {
    # numba, for --help
    "nanofb.cli": ("nanofb.sim", "nanofb.validate", "nanofb.report", "nanofb.sweep", "nanofb.design",
                   "nanofb.export"),
    # the Dask module needs the optional extra dask[distributed]: imported only with a scheduler
    "nanofb.sim": ("nanofb.sim.dask_backend",),
    "nanofb.sweep": ("nanofb.sim.dask_backend",),
}


def _within(module: str, name: str) -> bool:
    """``module`` is the entry ``name`` or lies in it (the root entry contains only itself)."""
    return module == name or (name != ROOT and module.startswith(name + "."))


def layer_of(module: str) -> int | None:
    """Index in :data:`LAYERS` of the longest entry that is ``module`` or a package above it."""
    best, rank = -1, None
    for i, names in enumerate(LAYERS):
        for name in names:
            if _within(module, name) and len(name) > best:
                best, rank = len(name), i
    return rank


def owner_of(module: str) -> str:
    """The layer entry ``module`` belongs to (its package, for the own-package rule)."""
    rank = layer_of(module)
    return max((n for n in LAYERS[rank] if _within(module, n)), key=len)


def module_name(path: Path) -> str:
    rel = path.relative_to(REPO).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def resolve(importer: str, is_package: bool, node: ast.ImportFrom) -> str:
    """Absolute module name of a ``from ... import`` (relative levels resolved)."""
    if node.level == 0:
        return node.module or ""
    base = importer.split(".")
    if not is_package:
        base = base[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _import_nodes(source: str, importer: str, is_package: bool) -> list[tuple[str, list[str], int, bool]]:
    """``(target, names, line, inside_function)`` per nanofb target of each import in ``source``.

    ``names`` are the names a ``from ... import`` takes from ``target`` (empty for ``import x``
    and for the submodules of ``from . import x``).
    """
    tree = ast.parse(source)
    inner: set[int] = set()
    for fn in ast.walk(tree):
        if isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
            inner |= {id(n) for n in ast.walk(fn) if isinstance(n, ast.Import | ast.ImportFrom)}
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [(a.name, []) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = resolve(importer, is_package, node)
            # `from . import x` may name a submodule: count the most specific module
            targets = ([(f"{base}.{a.name}", []) for a in node.names] if node.module is None
                       else [(base, [a.name for a in node.names])])
        else:
            continue
        for t, names in targets:
            if t == ROOT or t.startswith(ROOT + "."):
                out.append((t, names, node.lineno, id(node) in inner))
    return out


def imports_of(source: str, importer: str, is_package: bool = False) -> list[tuple[str, int, bool]]:
    """``(target, line, inside_function)`` for every nanofb import in ``source``."""
    return [(t, line, inside) for t, _, line, inside in _import_nodes(source, importer, is_package)]


def upward_edges(source: str, importer: str, is_package: bool = False) -> list[str]:
    """Imports of ``source`` (module ``importer``) that reach a higher layer or no layer."""
    mine = layer_of(importer)
    bad = []
    for target, line, _ in imports_of(source, importer, is_package):
        rank = layer_of(target)
        if rank is None:
            bad.append(f"{importer}:{line} imports {target}, which is in no layer")
        elif owner_of(target) == owner_of(importer):
            continue
        elif rank >= mine:
            bad.append(f"{importer}:{line} imports {target} (layer {rank}), not below its own layer {mine}")
    return bad


def package_modules() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


def unplaced(modules: list[str]) -> list[str]:
    """The modules of ``modules`` that no entry of :data:`LAYERS` places."""
    return [m for m in modules if layer_of(m) is None]


def test_every_module_has_a_layer():
    missing = unplaced([module_name(p) for p in package_modules()])
    assert not missing, f"place these in LAYERS (and docs/architecture.md): {missing}"


def test_an_unknown_module_has_no_layer():
    """The root entry does not swallow every module: a new one must be placed."""
    assert unplaced(["nanofb._new", "nanofb.newpkg._x", "nanofbx"]) == ["nanofb._new", "nanofb.newpkg._x",
                                                                        "nanofbx"]
    assert not unplaced(["nanofb", "nanofb.__main__", "nanofb.sim._kernel", "nanofb.html"])


def test_no_module_imports_a_higher_layer():
    bad = []
    for path in package_modules():
        bad += upward_edges(path.read_text(encoding="utf-8"), module_name(path), path.name == "__init__.py")
    assert not bad, "\n".join(bad)


def test_the_checker_catches_an_upward_edge():
    """The walk above can fail: a lazy import of check from symbolic, a cli import from check."""
    assert upward_edges("def f():\n    from ..check import check_design\n", "nanofb.symbolic._x")
    assert upward_edges("from ..cli import main\n", "nanofb.check._y")
    assert upward_edges("from .. import PRESETS\n", "nanofb.analysis._z")  # the facade is on top
    assert upward_edges("from ..plot import plot_region\n", "nanofb.symbolic._w")  # same layer, other package
    assert not upward_edges("from ..symbolic import error_system\nfrom . import _x\n", "nanofb.check._v")
    assert upward_edges("import nanofb.sweep\n", "nanofb.validate._u")  # sweep is above validate


#: Tool directives in a comment: they are no reason.
_DIRECTIVE = re.compile(
    r"noqa(:\s*[A-Z]+[0-9]+(,\s*[A-Z]+[0-9]+)*)?|type:\s*ignore(\[[^]]*\])?|pragma:?\s*no\s*cover"
    r"|fmt:\s*(on|off|skip)|isort:\s*skip|pylint:\s*disable=[\w,-]+|nosec"
)


def is_reason(comment: str) -> bool:
    """A comment that says why in words: two words or more once tool directives are removed."""
    text = _DIRECTIVE.sub(" ", comment.lstrip("#"))
    return len(re.findall(r"[A-Za-z]{2,}", text)) >= 2


def comments(source: str) -> dict[int, str]:
    """The comment of each line of ``source`` that has one (``#`` inside strings is no comment)."""
    out = {}
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT:
            out[tok.start[0]] = tok.string
    return out


def _has_reason(lines: list[str], notes: dict[int, str], line: int) -> bool:
    """A reason on the import's line, on the first line of its block of imports, or just above."""
    i = line
    while i not in notes and lines[i - 2].strip().startswith(("import ", "from ")):
        i -= 1
    above = notes.get(i - 1) if lines[i - 2].strip().startswith("#") else None
    return any(note is not None and is_reason(note) for note in (notes.get(i), above))


def lazy_import_problems(source: str, importer: str, is_package: bool = False) -> list[str]:
    """Function-level imports of ``source`` without a reason, or of an internal module kept lazy."""
    problems = []
    lines, notes = source.splitlines(), comments(source)
    for fn in ast.walk(ast.parse(source)):
        if not isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
            continue
        for node in ast.walk(fn):
            if isinstance(node, ast.Import | ast.ImportFrom) and not _has_reason(lines, notes, node.lineno):
                problems.append(f"{importer}:{node.lineno}: a function-level import without a reason")
    for target, line, inside in imports_of(source, importer, is_package):
        allowed = LAZY_INTERNAL.get(owner_of(importer), ())
        if inside and not any(target == a or target.startswith(a + ".") for a in allowed):
            problems.append(f"{importer}:{line}: lazy import of {target} (import it at module level)")
    return sorted(set(problems))


def test_function_level_imports_are_heavy_or_say_why():
    problems = []
    for path in package_modules():
        problems += lazy_import_problems(path.read_text(encoding="utf-8"), module_name(path),
                                         path.name == "__init__.py")
    assert not problems, "\n".join(problems)


def test_a_directive_is_no_reason():
    """``# noqa`` (or a lone word) does not explain a function-level import; words do."""
    bad = "def f():\n    import matplotlib  # noqa: E402\n"
    assert lazy_import_problems(bad, "nanofb.plot._x") == [
        "nanofb.plot._x:2: a function-level import without a reason"]
    assert lazy_import_problems("def f():\n    import scipy  # type: ignore[import]\n", "nanofb.plot._x")
    assert lazy_import_problems("def f():\n    import scipy  # x\n", "nanofb.plot._x")
    assert lazy_import_problems("def f():\n    s = '# slow to import'; import scipy\n", "nanofb.plot._x")
    good = "def f():\n    # matplotlib is slow\n    import matplotlib\n    import matplotlib.pyplot\n"
    assert lazy_import_problems(good, "nanofb.plot._x") == []
    assert lazy_import_problems("def f():\n    import scipy  # noqa: E402 - slow to import\n",
                                "nanofb.plot._x") == []


def _short(name: str) -> str:
    return name if name == "nanofb" else name.removeprefix("nanofb.")


def test_architecture_doc_mirrors_the_layers():
    """docs/architecture.md draws LAYERS top down, one row per layer, in a ```text block."""
    doc = (REPO / "docs" / "architecture.md").read_text(encoding="utf-8")
    block = re.search(r"```text\n(.*?)```", doc, re.S)
    assert block, "docs/architecture.md needs the layer picture in a ```text block"
    rows = block.group(1).splitlines()
    assert "(reserved)" not in block.group(1), "every package of the picture exists: none is reserved"
    found = []
    for names in LAYERS:
        shorts = [_short(n) for n in names]
        hits = [i for i, row in enumerate(rows)
                if all(re.search(rf"(?<![\w.]){re.escape(s)}(?!\w)", row) for s in shorts)]
        assert hits, f"no row of the picture in docs/architecture.md names {shorts}"
        found.append(hits[0])
    assert found == sorted(found, reverse=True), "the picture must list the layers top down"


@pytest.mark.parametrize("name", ["_inputs", "_config"])
def test_the_input_and_settings_modules_are_leaves_of_the_library(name):
    """They import only lower layers (no symbolic, sim, check...): everything can use them."""
    path = PACKAGE / f"{name}.py"
    targets = {t for t, _, _ in imports_of(path.read_text(encoding="utf-8"), f"nanofb.{name}")}
    assert all(layer_of(t) < layer_of(f"nanofb.{name}") for t in targets), targets


#: Modules that may touch ``os.environ`` besides ``nanofb._config`` (which reads every setting).
ENVIRON_USERS = {"nanofb._config", "nanofb.sim._kernel", "nanofb._dev.notebooks",
                 "nanofb._dev.browser"}  # the last two build the environment of a kernel or server


def test_only_the_settings_module_reads_the_environment():
    users = {module_name(p) for p in package_modules()
             if re.search(r"\bos\.(environ|getenv)\b", p.read_text(encoding="utf-8"))}
    assert users <= ENVIRON_USERS, f"read settings through nanofb._config: {sorted(users - ENVIRON_USERS)}"


def import_graph(sources: dict[str, tuple[str, bool]]) -> dict[str, set[str]]:
    """Module -> the modules of ``sources`` it imports (``sources``: name -> (text, is_package)).

    A target that is no module of ``sources`` (a name taken from a package) counts as the
    nearest enclosing module, the package that holds the name.
    """
    graph: dict[str, set[str]] = {}
    for name, (source, is_package) in sources.items():
        edges = set()
        for target, _, _ in imports_of(source, name, is_package):
            while target not in sources and "." in target:
                target = target.rsplit(".", 1)[0]
            if target in sources and target != name:
                edges.add(target)
        graph[name] = edges
    return graph


def circles(graph: dict[str, set[str]]) -> list[frozenset[str]]:
    """The strongly connected components of ``graph`` with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[frozenset[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(frozenset(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def _sources() -> dict[str, tuple[str, bool]]:
    return {module_name(p): (p.read_text(encoding="utf-8"), p.name == "__init__.py")
            for p in package_modules()}


def test_no_import_circle():
    """No module imports itself round a circle, not even through a lazy or ``TYPE_CHECKING`` import."""
    found = [sorted(c) for c in circles(import_graph(_sources()))]
    assert not found, f"import circles: {found}"


def test_the_circle_check_catches_a_circle():
    """A circle closed under ``TYPE_CHECKING`` counts, inside a package and through its ``__init__``."""
    planted = {
        "nanofb.report": ("from ._a import f as f\n", True),
        "nanofb.report._a": ("from ._b import g\n", False),
        "nanofb.report._b": ("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from ._c import C\n",
                             False),
        "nanofb.report._c": ("def h():\n    from ._a import f  # the sections\n", False),
        "nanofb.report._d": ("from . import f\n", False),  # the name comes from the package
    }
    assert circles(import_graph(planted)) == [frozenset({"nanofb.report._a", "nanofb.report._b",
                                                          "nanofb.report._c"})]
    planted["nanofb.report"] = ("from ._d import x as x\n", True)
    assert frozenset({"nanofb.report", "nanofb.report._d"}) in circles(import_graph(planted))
    assert circles(import_graph({"nanofb.x._a": ("from ._b import g\n", False),
                                 "nanofb.x._b": ("import numpy\n", False)})) == []


def package_of(module: str) -> str:
    """The package ``module`` lies in: its folder below ``nanofb/``, or the root for a top-level module."""
    entry = owner_of(module)
    top = entry.split(".")[1] if "." in entry else ""
    return entry if top and (PACKAGE / top).is_dir() else ROOT


def private_imports(source: str, importer: str, is_package: bool = False) -> list[str]:
    """Imports of ``source`` that reach a private module or name of another package.

    Private: a module below a layer entry whose name starts with ``_`` (``nanofb.check._x``),
    or a name starting with ``_`` taken from another package. The layer entries themselves
    (``nanofb._params``, ``nanofb._dev``) are public to the layers above; the top-level modules
    are one package, :data:`ROOT`.
    """
    own = package_of(importer)
    bad = []
    for target, names, line, _ in _import_nodes(source, importer, is_package):
        if layer_of(target) is None or package_of(target) == own:
            continue
        below = target.removeprefix(owner_of(target)).lstrip(".")
        parts = below.split(".") if below else []
        if any(p.startswith("_") and not p.startswith("__") for p in parts):
            bad.append(f"{importer}:{line} imports the private module {target}")
        bad += [f"{importer}:{line} imports the private name {target}.{n}" for n in names
                if n.startswith("_") and not n.startswith("__")]
    return bad


def test_no_private_import_across_packages():
    """A package imports another's public re-exports (``from ..check import X``), never its ``_x`` modules."""
    bad = []
    for name, (source, is_package) in _sources().items():
        bad += private_imports(source, name, is_package)
    assert not bad, "\n".join(bad)


def test_the_private_check_catches_a_private_import():
    assert private_imports("from ..check._result import CheckResult\n", "nanofb.analysis._z")
    assert private_imports("def f():\n    import nanofb.sim._kernel  # numba\n", "nanofb.cli._x")
    assert private_imports("from ..sim import _helper\n", "nanofb.sweep._y")  # a private name
    assert private_imports("from .._params import _check\n", "nanofb.sim._w")
    assert not private_imports("from ..check import CheckResult\nfrom .._params import Design\n"
                               "from ._y import _z\nfrom . import _w\n", "nanofb.analysis._z")
    assert not private_imports("from ..sim.dask_backend import connect\nfrom .._dev import notebooks\n",
                               "nanofb.cli._x")
    assert not private_imports("from ._quantity import _show\n", "nanofb._design_file")  # one package
