"""Run the notebooks headless (nbclient) and take the README screenshot from a figure output.

Developer tooling: needs the ``dev`` extra (``nbclient``, ``nbformat``, ``ipykernel``).
"""

from __future__ import annotations

import asyncio
import base64
import os
import tempfile
from pathlib import Path
from typing import Any

from .._io import atomic_write_bytes

try:
    import nbformat
    from nbclient import NotebookClient
except ImportError as exc:  # pragma: no cover - the dev extra is installed in CI
    raise ImportError("nanofb._dev needs the dev extra: pip install -e '.[dev]'") from exc

__all__ = ["NOTEBOOKS", "QUICK_ENV", "execute_notebook", "execute_notebooks", "stored_outputs", "tagged_png",
           "save_screenshot"]

#: The notebooks shipped under ``notebooks/`` (in reading order).
NOTEBOOKS = ("01_gain_tuning.ipynb", "02_stability_regions.ipynb", "03_reproduce_paper.ipynb")
#: Environment variable a notebook's parameter cell reads to shrink its work.
QUICK_ENV = "NANOFB_NOTEBOOK_QUICK"


def execute_notebook(path: str | os.PathLike[str], *, quick: bool = True,
                     cwd: str | os.PathLike[str] | None = None, timeout: int = 600,
                     no_progress: bool = True) -> Any:
    """Execute a notebook from a clean kernel and return the executed notebook.

    Parameters
    ----------
    path : path-like
        The ``.ipynb`` file (not modified).
    quick : bool, optional
        Set :data:`QUICK_ENV` to ``1`` in the kernel (smaller grids, shorter runs).
    cwd : path-like, optional
        Working directory of the kernel (files the notebook writes go there;
        default the notebook's folder).
    timeout : int, optional
        Seconds allowed per cell.
    no_progress : bool, optional
        Set ``NANOFB_NO_PROGRESS=1`` in the kernel.

    Returns
    -------
    nbformat.NotebookNode

    Raises
    ------
    nbclient.exceptions.CellExecutionError
        On the first cell that raises (the message names the cell and the error).
    """
    path = Path(path)
    nb = nbformat.read(path, as_version=4)
    env = _kernel_env(quick, no_progress)
    workdir = Path(cwd) if cwd is not None else path.parent
    client = NotebookClient(nb, timeout=timeout, kernel_name="python3", allow_errors=False,
                            resources={"metadata": {"path": str(workdir)}})
    client.execute(env=env, cwd=str(workdir))
    return nb


def execute_notebooks(paths: list[str | os.PathLike[str]], *, quick: bool = True,
                      cwd: str | os.PathLike[str] | None = None, timeout: int = 600,
                      no_progress: bool = True) -> list[Any]:
    """Execute several notebooks concurrently, each in its own clean kernel.

    The kernels are separate processes, so on a multi-core machine the
    notebooks run in parallel. Parameters as for :func:`execute_notebook`.

    Returns
    -------
    list
        Per notebook, the executed notebook or the exception its execution raised
        (e.g. ``CellExecutionError``), in the order of ``paths``.
    """
    env = _kernel_env(quick, no_progress)
    clients = []
    for path in paths:
        path = Path(path)
        workdir = str(Path(cwd) if cwd is not None else path.parent)
        nb = nbformat.read(path, as_version=4)
        clients.append((NotebookClient(nb, timeout=timeout, kernel_name="python3", allow_errors=False,
                                       resources={"metadata": {"path": workdir}}), workdir))

    async def run_all() -> list[Any]:
        jobs = [c.async_execute(env=env, cwd=w) for c, w in clients]
        return list(await asyncio.gather(*jobs, return_exceptions=True))

    return asyncio.run(run_all())


def _kernel_env(quick: bool, no_progress: bool) -> dict[str, str]:
    env = dict(os.environ)
    env.pop("MPLBACKEND", None)  # the notebooks choose the inline backend themselves
    env[QUICK_ENV] = "1" if quick else "0"
    if no_progress:
        env["NANOFB_NO_PROGRESS"] = "1"
    else:
        env.pop("NANOFB_NO_PROGRESS", None)
    return env


def stored_outputs(path: str | os.PathLike[str]) -> list[int]:
    """Indices of the code cells of a notebook file that carry outputs or an execution count."""
    nb = nbformat.read(Path(path), as_version=4)
    return [i for i, c in enumerate(nb.cells)
            if c.cell_type == "code" and (c.get("outputs") or c.get("execution_count") is not None)]


def tagged_png(nb: Any, tag: str) -> bytes:
    """The PNG image output of the (first) code cell tagged ``tag`` of an executed notebook."""
    for cell in nb.cells:
        if cell.cell_type == "code" and tag in cell.get("metadata", {}).get("tags", []):
            for out in cell.get("outputs", []):
                data = out.get("data", {})
                if "image/png" in data:
                    return base64.b64decode(data["image/png"])
            raise ValueError(f"cell tagged {tag!r} has no image/png output")
    raise ValueError(f"no cell tagged {tag!r}")


def save_screenshot(out: str | os.PathLike[str], *, notebook: str | os.PathLike[str] | None = None,
                    quick: bool = False, tag: str = "screenshot") -> Path:
    """Execute the tuning notebook and write its tagged figure output to ``out`` (PNG).

    Parameters
    ----------
    out : path-like
        Destination, e.g. ``docs/img/tuning.png``.
    notebook : path-like, optional
        Default ``notebooks/01_gain_tuning.ipynb`` under the current directory.
    quick : bool, optional
        Execute with :data:`QUICK_ENV` set (default ``False``: the full notebook).
    tag : str, optional
        Cell tag of the figure.

    Returns
    -------
    Path
    """
    nb_path = Path(notebook) if notebook is not None else Path("notebooks") / NOTEBOOKS[0]
    with tempfile.TemporaryDirectory() as tmp:
        nb = execute_notebook(nb_path, quick=quick, cwd=tmp)
    png = tagged_png(nb, tag)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out, png)
    return out
