"""Helpers of the tests of scripts/ (not a package: its modules import each other by name)."""
import importlib
import sys
from pathlib import Path

import pytest

SCRIPTS = Path(__file__).resolve().parents[2] / "scripts"


def import_script(name: str):
    """The module ``scripts/{name}.py``, imported with scripts/ on the path for that import only."""
    sys.path.insert(0, str(SCRIPTS))
    try:
        return importlib.import_module(name)
    finally:
        sys.path.remove(str(SCRIPTS))


@pytest.fixture
def script():
    """``script(name)`` -> the module ``scripts/{name}.py``."""
    return import_script
