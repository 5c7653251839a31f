"""Load the simulator kernel of an earlier commit, for side-by-side benchmarks (issue 4).

The five kernel modules (``_kernel``, ``_steps``, ``_ou2``, ``_rng``, ``_friction``) of ``nanofb/sim``
at a git revision are written by ``git show`` into a temporary package and imported from there; they
import only each other, so the old kernel runs beside today's in one process. Needs a git checkout.
"""

from __future__ import annotations

import importlib
import subprocess
import sys
import tempfile
from pathlib import Path
from types import ModuleType

MODULES = ("_kernel", "_steps", "_ou2", "_rng", "_friction")
#: Kernel modules that only later revisions have (loaded when the revision has them).
OPTIONAL = ("_noise_average", "_jit")
ROOT = Path(__file__).resolve().parents[1]


def load(rev: str) -> ModuleType:
    """Import the kernel of ``rev`` as a package ``nanofb_kernel_<rev>``; returns the package.

    Its ``_kernel``, ``_friction``, ``_ou2`` ... submodules are attributes of the package.
    """
    name = f"nanofb_kernel_{rev}"
    if name in sys.modules:
        return sys.modules[name]
    base = Path(tempfile.mkdtemp(prefix="nanofb-baseline-"))
    pkg = base / name
    pkg.mkdir()
    for mod in MODULES + OPTIONAL:
        try:
            text = subprocess.run(["git", "show", f"{rev}:nanofb/sim/{mod}.py"], cwd=ROOT, check=True,
                                  capture_output=True, text=True).stdout
        except (OSError, subprocess.CalledProcessError) as exc:
            if mod in OPTIONAL:
                continue
            raise SystemExit(f"cannot read nanofb/sim/{mod}.py at {rev} with git: {exc}") from None
        (pkg / f"{mod}.py").write_text(text)
    (pkg / "__init__.py").write_text(f'"""nanofb kernel at {rev}."""\n')
    sys.path.insert(0, str(base))
    package = importlib.import_module(name)
    for mod in MODULES:
        setattr(package, mod, importlib.import_module(f"{name}.{mod}"))
    return package
