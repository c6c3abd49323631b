"""Shared fixtures of the physics-core tests: the paper's gear set and small helpers."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import pytest

from herringbone.model.assembly import assemble
from herringbone.parameters.loading import load_gearset


@pytest.fixture(scope="session")
def paper():
    """The paper2016 preset (docs/model.md section 6)."""
    return load_gearset("paper2016")


@pytest.fixture(scope="session")
def paper_model(paper):
    return assemble(paper)


def herringbone_exe() -> str:
    """The installed console script next to the running interpreter (the real entry point)."""
    exe = Path(sys.executable).with_name("herringbone")
    if exe.exists():
        return str(exe)
    found = shutil.which("herringbone")
    if found is None:
        pytest.skip("console script 'herringbone' is not installed")
    return found


@pytest.fixture(scope="module")
def chromium():
    """One Playwright and one headless Chromium per test module (Playwright's sync API runs one at a
    time); the browser and its flags: tests/browser_helpers.py."""
    from browser_helpers import CHROMIUM, FLAGS, LIMIT_S, need_browser

    need_browser()
    from playwright.sync_api import sync_playwright

    pw = sync_playwright().start()
    browser = pw.chromium.launch(executable_path=str(CHROMIUM), args=FLAGS, timeout=LIMIT_S * 1000)
    yield browser
    browser.close()
    pw.stop()
