"""Fixtures of the annotation tool's tests: a generated SVLD-3D folder, a one-step checkpoint, a live server and
a headless browser (Playwright driving Debian's chromium: Playwright's own browser download is never used)."""
from __future__ import annotations

import os
import shutil
import threading
from pathlib import Path

import pytest

from tests.engine.conftest import one_step_checkpoint  # noqa: F401  (the session fixture, shared with the engine tests)

CHROMIUM = Path("/usr/bin/chromium")


@pytest.fixture(scope="session")
def annotate_data(one_step_checkpoint):  # noqa: F811
    """``(dataset root, best.pt)``: 4 generated frames (480 x 270, horizon above the image) and a checkpoint."""
    _, root, ckpt = one_step_checkpoint("annot")
    return root, ckpt


@pytest.fixture
def root_copy(annotate_data, tmp_path) -> Path:
    """A private copy of the generated folder (the tests write into it)."""
    dst = tmp_path / "data"
    shutil.copytree(annotate_data[0], dst)
    return dst


@pytest.fixture
def serve():
    """Factory: ``serve(root, **create_app kwargs) -> base URL`` of a live server on 127.0.0.1 (any free port)."""
    from centerloc3d.annotate import create_app, make_server

    servers = []

    def start(root, **kw) -> str:
        server = make_server(create_app(root, **kw), "127.0.0.1", 0)
        threading.Thread(target=server.serve_forever, daemon=True).start()
        servers.append(server)
        return f"http://127.0.0.1:{server.server_port}"

    yield start
    for server in servers:
        server.shutdown()
        server.server_close()


@pytest.fixture(scope="session")
def browser():
    """A headless chromium (Debian's package) driven by Playwright; a clear skip where either is missing
    (a failure under CI, which installs both: ``make setup``)."""
    problem = None
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        problem = "playwright is not installed (pip install -e '.[test]', or make setup)"
    if problem is None and not CHROMIUM.is_file():
        problem = f"{CHROMIUM} not found: install Debian's chromium package (apt-get install chromium, or make setup)"
    if problem is not None:
        if os.environ.get("CI"):
            pytest.fail(f"browser tests cannot run under CI: {problem}")
        pytest.skip(problem)
    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=["--no-sandbox"])
        yield b
        b.close()


@pytest.fixture
def page(browser):
    """A fresh page (1280 x 800) that records every request it makes and every script error."""
    context = browser.new_context(viewport={"width": 1280, "height": 800})
    p = context.new_page()
    p.requests_seen, p.errors_seen = [], []
    p.on("request", lambda r: p.requests_seen.append(r.url))
    p.on("pageerror", lambda e: p.errors_seen.append(str(e)))
    yield p
    context.close()
