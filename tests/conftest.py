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
