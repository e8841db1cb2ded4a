"""Test helpers for the live view: the built page served over HTTP on localhost, and a headless
Debian Chromium with a fresh profile whose DevTools endpoint the page driver attaches to.

Nothing here installs anything: ``scripts/lib/setup_browser.sh`` installs Chromium and the npm
packages (tests/live/web/node_modules); :func:`require_browser_tools` fails with that hint.
"""

from __future__ import annotations

import functools
import http.server
import os
import shutil
import signal
import subprocess
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

WEB = Path(__file__).parent / "web"
NODE_MODULES = WEB / "node_modules"
ESBUILD = NODE_MODULES / ".bin" / "esbuild"
CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_FLAGS = (
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
)


def require_browser_tools() -> None:
    missing = [str(p) for p in (CHROMIUM, ESBUILD, NODE_MODULES / "playwright-core",
                                NODE_MODULES / "@foxglove" / "ws-protocol")
               if not p.exists()]
    if shutil.which("node") is None:
        missing.append("node")
    if missing:
        pytest.fail(f"browser test tools missing ({', '.join(missing)}): run "
                    "scripts/lib/setup_browser.sh (scripts/setup calls it)", pytrace=False)


def build_page(out: Path) -> Path:
    """Bundle src/page.js (and its npm imports) into ``out``; returns the directory."""
    out.mkdir(parents=True, exist_ok=True)
    subprocess.run([str(ESBUILD), str(WEB / "src" / "page.js"), "--bundle", "--format=iife",
                    "--target=es2020", f"--outfile={out / 'page.js'}", "--log-level=warning"],
                   check=True, cwd=WEB, timeout=120)
    shutil.copy(WEB / "src" / "index.html", out / "index.html")
    return out


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, format: str, *args: object) -> None:
        return None


@contextmanager
def http_server(root: Path) -> Iterator[str]:
    """Serve ``root`` on 127.0.0.1 (a free port); yields the base URL."""
    handler = functools.partial(_QuietHandler, directory=str(root))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()


@contextmanager
def chromium(profile: Path, timeout: float = 60.0) -> Iterator[str]:
    """Headless Chromium with a fresh ``--user-data-dir``; yields its DevTools WebSocket URL
    (read from the DevToolsActivePort file it writes once listening)."""
    profile.mkdir(parents=True, exist_ok=True)
    port_file = profile / "DevToolsActivePort"
    log = open(profile.parent / "chromium.log", "w")
    proc = subprocess.Popen(
        [str(CHROMIUM), *CHROMIUM_FLAGS, f"--user-data-dir={profile}",
         "--remote-debugging-address=127.0.0.1", "--remote-debugging-port=0", "about:blank"],
        stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        deadline = time.monotonic() + timeout
        while True:
            lines = port_file.read_text().split() if port_file.exists() else []
            if len(lines) >= 2:
                yield f"ws://127.0.0.1:{lines[0]}{lines[1]}"
                break
            if proc.poll() is not None:
                raise RuntimeError(f"chromium exited with {proc.returncode}: "
                                   f"{(profile.parent / 'chromium.log').read_text()[-2000:]}")
            if time.monotonic() > deadline:
                raise RuntimeError("chromium did not open its DevTools port")
            time.sleep(0.1)
    finally:
        _kill_group(proc.pid, signal.SIGTERM)  # its own session: the browser and its children
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            _kill_group(proc.pid, signal.SIGKILL)
            proc.wait()
        log.close()


def _kill_group(pgid: int, sig: int) -> None:
    try:
        os.killpg(pgid, sig)
    except ProcessLookupError:  # everything in it has ended already
        pass
