"""The package's layers: no module imports a higher layer (``docs/architecture.md`` mirrors the list).

Every import of every module counts, at module level, inside functions and
under ``TYPE_CHECKING``. A module may import its own package and any strictly
lower layer. Imports inside functions must say why (a comment on the line or
the line above): they are for heavy third-party libraries, and in ``cli`` for
the layers that import the simulator (numba), so that ``nanofb --help`` stays fast.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "nanofb"

#: The layers, bottom up. Entries are module or package names; ``(reserved)`` ones do not
#: exist yet (packages other work adds): they are placed so that they can land without a change.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("nanofb._schema",),  # the design keys' schema (stdlib only), read by _params and every table of keys
    ("nanofb._version", "nanofb._params", "nanofb._io"),
    ("nanofb._config", "nanofb._ranges"),
    ("nanofb._quantity",),
    ("nanofb._design_file", "nanofb._presets"),
    ("nanofb._inputs",),
    ("nanofb.symbolic", "nanofb.plot"),
    ("nanofb.estimators",),  # (reserved) causal estimators: above _params, below sim and analysis
    ("nanofb.sim",),
    ("nanofb.export",),  # the sampled controller as JSON, C, python-control: above sim, below cli
    ("nanofb.check",),
    ("nanofb.analysis",),
    ("nanofb.validate",),
    ("nanofb.sweep",),  # (reserved) parameter sweeps: above validate, below cli
    ("nanofb.design",),  # (reserved) validated design search: above validate/sweep, below report/cli
    ("nanofb.report", "nanofb.tuning"),
    ("nanofb.cli",),
    ("nanofb", "nanofb.__main__"),  # the public facade (re-exports) and `python -m nanofb`
    ("nanofb._dev",),  # developer tooling (needs the dev extra)
)
RESERVED = {"nanofb.estimators", "nanofb.sweep", "nanofb.design"}

#: Internal imports allowed inside functions, by importing package (with the reason they are lazy).
LAZY_INTERNAL = {
    # numba, for --help
    "nanofb.cli": ("nanofb.sim", "nanofb.validate", "nanofb.report", "nanofb.sweep", "nanofb.design",
                   "nanofb.export"),
    # the Dask module needs the optional extra dask[distributed]: imported only with a scheduler
    "nanofb.sim": ("nanofb.sim._dask",),
    "nanofb.sweep": ("nanofb.sim._dask",),
}


def layer_of(module: str) -> int | None:
    """Index in :data:`LAYERS` of the longest entry that is ``module`` or a package above it."""
    best, rank = -1, None
    for i, names in enumerate(LAYERS):
        for name in names:
            if (module == name or module.startswith(name + ".")) and len(name) > best:
                best, rank = len(name), i
    return rank


def owner_of(module: str) -> str:
    """The layer entry ``module`` belongs to (its package, for the own-package rule)."""
    rank = layer_of(module)
    return max((n for n in LAYERS[rank] if module == n or module.startswith(n + ".")), key=len)


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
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


def imports_of(source: str, importer: str, is_package: bool = False) -> list[tuple[str, int, bool]]:
    """``(target, line, inside_function)`` for every nanofb import in ``source``."""
    tree = ast.parse(source)
    inner: set[int] = set()
    for fn in ast.walk(tree):
        if isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
            inner |= {id(n) for n in ast.walk(fn) if isinstance(n, ast.Import | ast.ImportFrom)}
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = resolve(importer, is_package, node)
            # `from . import x` may name a submodule: count the most specific module
            targets = [f"{base}.{a.name}" if node.module is None else base for a in node.names]
        else:
            continue
        for t in targets:
            if t == "nanofb" or t.startswith("nanofb."):
                out.append((t, node.lineno, id(node) in inner))
    return out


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


def test_every_module_has_a_layer():
    missing = [module_name(p) for p in package_modules() if layer_of(module_name(p)) is None]
    assert not missing, f"place these in LAYERS (and docs/architecture.md): {missing}"
    present = {module_name(p) for p in package_modules()}
    for name in RESERVED:
        assert not any(m == name or m.startswith(name + ".") for m in present) or name in present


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
    assert upward_edges("import nanofb.sweep\n", "nanofb.validate._u")  # reserved slots count too


def _has_reason(lines: list[str], line: int) -> bool:
    """A comment on the import's line, on the first line of its block of imports, or just above."""
    i = line - 1
    while "#" not in lines[i] and lines[i - 1].strip().startswith(("import ", "from ")):
        i -= 1
    return "#" in lines[i] or lines[i - 1].strip().startswith("#")


def test_function_level_imports_are_heavy_or_say_why():
    problems = []
    for path in package_modules():
        source = path.read_text(encoding="utf-8")
        lines = source.splitlines()
        importer = module_name(path)
        tree = ast.parse(source)
        for fn in ast.walk(tree):
            if not isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
                continue
            for node in ast.walk(fn):
                if isinstance(node, ast.Import | ast.ImportFrom) and not _has_reason(lines, node.lineno):
                    problems.append(f"{importer}:{node.lineno}: a function-level import without a reason")
        for target, line, inside in imports_of(source, importer, path.name == "__init__.py"):
            allowed = LAZY_INTERNAL.get(owner_of(importer), ())
            if inside and not any(target == a or target.startswith(a + ".") for a in allowed):
                problems.append(f"{importer}:{line}: lazy import of {target} (import it at module level)")
    assert not problems, "\n".join(problems)


def _short(name: str) -> str:
    return name if name == "nanofb" else name.removeprefix("nanofb.")


def test_architecture_doc_mirrors_the_layers():
    """docs/architecture.md draws LAYERS top down, one row per layer, in a ```text block."""
    doc = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    block = re.search(r"```text\n(.*?)```", doc, re.S)
    assert block, "docs/architecture.md needs the layer picture in a ```text block"
    rows = block.group(1).splitlines()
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
