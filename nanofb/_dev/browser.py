"""The tuning notebook in a real browser: JupyterLab on localhost, driven in headless Chromium.

Developer tooling (``dev`` extra: ``jupyterlab``, ``selenium``; Debian's ``chromium`` and
``chromium-driver``, no browser download). :class:`LabSession` starts ``jupyter lab`` on a free
loopback port in a scratch folder holding a copy of the notebook, opens it in Chromium, runs every
cell, and gives the test (``tests/test_notebook_browser.py``) and ``python -m nanofb._dev
browser-screenshot`` what they need: the rendered check table, the widget images, the sliders.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path
from typing import Any

from .._io import atomic_write_bytes, atomic_write_text

try:
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys
except ImportError as exc:  # pragma: no cover - the dev extra is installed in CI
    raise ImportError("nanofb._dev.browser needs the dev extra: pip install -e '.[dev]'") from exc

__all__ = ["CHROMIUM", "CHROMEDRIVER", "CHROMIUM_FLAGS", "LabSession", "missing_browser"]

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
#: Flags for Chromium as root in a container, with no network use of its own.
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--disable-dev-shm-usage", "--window-size=1600,2400")


def missing_browser() -> str | None:
    """Why the browser test cannot run here (a one-line install hint), or ``None``."""
    missing = [p for p in (CHROMIUM, CHROMEDRIVER) if not os.access(p, os.X_OK)]
    if missing:
        return (f"{' and '.join(missing)} not found: install Debian's browser with "
                "`apt-get install -y chromium chromium-driver` (.ci/run does)")
    if shutil.which("jupyter-lab") is None and shutil.which("jupyter") is None:
        return "jupyter lab not found: pip install -e '.[dev]'"
    return None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class LabSession:
    """JupyterLab serving one notebook and a headless Chromium showing it (a context manager).

    Parameters
    ----------
    notebook : path-like
        The ``.ipynb`` to open (copied into a scratch folder; the original is not touched).
    quick : bool
        Set ``NANOFB_NOTEBOOK_QUICK=1`` in the kernel.
    timeout : float
        Seconds to wait for each stage (server start, page load, running every cell).
    """

    def __init__(self, notebook: str | os.PathLike[str], *, quick: bool = True, timeout: float = 60.0):
        self.notebook = Path(notebook)
        self.quick = quick
        self.timeout = timeout
        self.tmp = tempfile.TemporaryDirectory(prefix="nanofb-lab-")
        self.server: subprocess.Popen | None = None
        self.driver: Any = None
        self.log_path = Path(self.tmp.name) / "lab.log"

    # ------------------------------------------------------------ lifetime
    def __enter__(self) -> LabSession:
        try:
            self._start_server()
            self._start_browser()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        """Quit the browser, stop the server (its whole process group), remove the scratch folder."""
        if self.driver is not None:
            try:
                self.driver.quit()
            finally:
                self.driver = None
        if self.server is not None:
            try:
                os.killpg(self.server.pid, signal.SIGTERM)
                self.server.wait(timeout=20)
            except (ProcessLookupError, subprocess.TimeoutExpired):
                try:
                    os.killpg(self.server.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                self.server.wait(timeout=10)
            self.server = None
        self.tmp.cleanup()

    def _start_server(self) -> None:
        root = Path(self.tmp.name) / "nb"
        root.mkdir()
        shutil.copy(self.notebook, root / self.notebook.name)
        self.port, self.token = _free_port(), secrets.token_hex(16)
        env = dict(os.environ)
        env.pop("MPLBACKEND", None)
        env.update({"NANOFB_NOTEBOOK_QUICK": "1" if self.quick else "0", "NANOFB_NO_PROGRESS": "1",
                    "JUPYTER_RUNTIME_DIR": str(Path(self.tmp.name) / "runtime"),
                    "JUPYTER_CONFIG_DIR": str(Path(self.tmp.name) / "config"),
                    "JUPYTERLAB_SETTINGS_DIR": str(Path(self.tmp.name) / "settings"),
                    "JUPYTERLAB_WORKSPACES_DIR": str(Path(self.tmp.name) / "workspaces")})
        cmd = [sys.executable, "-m", "jupyterlab", "--no-browser", "--ip=127.0.0.1", f"--port={self.port}",
               f"--IdentityProvider.token={self.token}", "--allow-root", f"--ServerApp.root_dir={root}",
               "--LabApp.expose_app_in_browser=True", "--ServerApp.port_retries=0",
               "--LabApp.news_url=", "--LabServerApp.check_for_updates_class=jupyterlab.NeverCheckForUpdate"]
        # no news or update pop-ups over the page
        settings = Path(env["JUPYTERLAB_SETTINGS_DIR"]) / "@jupyterlab" / "apputils-extension"
        settings.mkdir(parents=True)
        atomic_write_text(settings / "notification.jupyterlab-settings",
                          '{"fetchNews": "false", "checkForUpdates": false}')
        # the server's log: a stream in the throwaway folder, not an output (the child keeps its descriptor)
        with tempfile.NamedTemporaryFile(dir=self.tmp.name, prefix="lab.", suffix=".log",
                                         delete=False) as log:
            self.log_path = Path(log.name)
            self.server = subprocess.Popen(cmd, cwd=root, env=env, stdout=log, stderr=subprocess.STDOUT,
                                           start_new_session=True)
        url = f"http://127.0.0.1:{self.port}/api/status?token={self.token}"
        deadline = time.monotonic() + self.timeout
        while time.monotonic() < deadline:
            if self.server.poll() is not None:
                raise RuntimeError(f"jupyter lab exited ({self.server.returncode}): {self.log_tail()}")
            try:
                with urllib.request.urlopen(url, timeout=2) as r:  # loopback only
                    if r.status == 200:
                        return
            except OSError:
                time.sleep(0.3)
        raise TimeoutError(f"jupyter lab did not answer on 127.0.0.1:{self.port}: {self.log_tail()}")

    def _start_browser(self) -> None:
        opts = webdriver.ChromeOptions()
        opts.binary_location = CHROMIUM
        for flag in CHROMIUM_FLAGS:
            opts.add_argument(flag)
        profile = Path(self.tmp.name) / "profile"
        profile.mkdir()
        opts.add_argument(f"--user-data-dir={profile}")
        self.driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)
        self.driver.set_script_timeout(self.timeout)

    def log_tail(self, n: int = 2000) -> str:
        """The end of the server's log (for error messages)."""
        try:
            return self.log_path.read_text(errors="replace")[-n:]
        except OSError:
            return ""

    # ------------------------------------------------------------ the page
    def js(self, script: str, *args: Any) -> Any:
        """Run ``script`` in the page and return its value."""
        return self.driver.execute_script(script, *args)

    def wait(self, what: str, check: Any, timeout: float | None = None) -> Any:
        """Poll ``check()`` until it is truthy; raise a ``TimeoutError`` naming ``what``."""
        deadline = time.monotonic() + (timeout or self.timeout)
        while time.monotonic() < deadline:
            value = check()
            if value:
                return value
            time.sleep(0.25)
        raise TimeoutError(f"timed out waiting for {what}; server log: {self.log_tail(800)}")

    def open_and_run_all(self) -> None:
        """Open the notebook, wait for its kernel, run every cell and wait until all have run."""
        url = f"http://127.0.0.1:{self.port}/lab/tree/{self.notebook.name}?token={self.token}&reset"
        self.driver.get(url)
        # the notebook panel by its title: JupyterLab 4.7 leaves ``shell.currentWidget`` null in a
        # headless window that never takes focus, so the panel is found and activated explicitly
        panel = ("const w = Array.from(window.jupyterapp.shell.widgets('main')).find("
                 f"p => p.sessionContext && p.title.label === {json.dumps(self.notebook.name)});")
        self.wait("JupyterLab to start", lambda: self.js(
            "if (!(window.jupyterapp && window.jupyterapp.shell)) return false;" + panel + "return !!w;"))
        self.js(panel + "window.jupyterapp.shell.activateById(w.id);")
        self.wait("the kernel", lambda: self.js(
            panel + "return w.sessionContext.session && w.sessionContext.session.kernel && "
            "w.sessionContext.session.kernel.status === 'idle';"))
        self.js("window.jupyterapp.shell.collapseLeft(); window.jupyterapp.shell.collapseRight();" + panel +
                "window.jupyterapp.shell.activateById(w.id);"
                "window.jupyterapp.commands.execute('notebook:run-all-cells');")
        self.wait("every cell to run", lambda: self.js(
            panel + "const cells = w.content.widgets;"
            "const code = cells.filter(c => c.model.type === 'code');"
            "return w.sessionContext.session.kernel.status === 'idle' && code.length > 0 && "
            "code.every(c => c.model.executionCount !== null);"), timeout=max(self.timeout, 120.0))

    def errors(self) -> list[str]:
        """Text of every error output in the notebook (Python tracebacks)."""
        return self.js("return Array.from(document.querySelectorAll('.jp-OutputArea-output[data-mime-type="
                       "\"application/vnd.jupyter.stderr\"], .jp-RenderedText[data-mime-type="
                       "\"application/vnd.jupyter.error\"]')).map(e => e.innerText);")

    def check_row(self, condition: str) -> list[str]:
        """Cells of the tuner's check-table row ``condition`` (the first table on the page)."""
        return self.js("const r = Array.from(document.querySelectorAll('.nanofb-check tr')).find("
                       "t => t.dataset.condition === arguments[0]);"
                       "return r ? Array.from(r.cells).map(c => c.innerText) : [];", condition)

    def image_sources(self) -> list[str]:
        """``src`` of the tuner's widget images (blob URLs that change when a panel is redrawn)."""
        return self.js("return Array.from(document.querySelectorAll('.widget-image')).map(i => i.src);")

    def set_slider(self, label: str, value: float) -> None:
        """Type ``value`` into the readout of the slider whose description starts with ``label``."""
        readout = self.wait(f"slider {label!r}", lambda: self.js(
            "const s = Array.from(document.querySelectorAll('.widget-slider')).find(e => "
            "e.querySelector('.widget-label') && e.querySelector('.widget-label').innerText.startsWith("
            "arguments[0])); return s ? s.querySelector('.widget-readout') : null;", label))
        self.driver.execute_script("arguments[0].scrollIntoView({block: 'center'});", readout)
        readout.click()
        readout.send_keys(Keys.CONTROL, "a")
        readout.send_keys(f"{value:g}", Keys.ENTER)

    def screenshot(self, path: str | os.PathLike[str]) -> Path:
        """PNG of the tuner (the first widget area of the notebook) at the current state."""
        box = self.wait("the tuner",
                        lambda: self.driver.find_elements(By.CSS_SELECTOR, ".jupyter-widgets.widget-vbox"))
        self.driver.execute_script("arguments[0].scrollIntoView({block: 'start'});", box[0])
        out = Path(path)
        out.parent.mkdir(parents=True, exist_ok=True)
        return atomic_write_bytes(out, box[0].screenshot_as_png)
