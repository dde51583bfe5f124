"""The strictly typed packages pass ``mypy --strict``: the Field protocol (``femnav.field``),
the path layer (``femnav.paths``) and the façade (``femnav.facade``).

The configuration is pyproject.toml's ``[tool.mypy]`` (the three packages, ``strict``,
the other femnav subpackages followed for their signatures only). mypy comes with the
``test`` extra; without it this test fails (a type check that silently does not run
is no check).
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ["femnav/field", "femnav/paths", "femnav/facade"]


def test_strict_packages_pass_mypy():
    if importlib.util.find_spec("mypy") is None:
        pytest.fail("mypy is not installed: install the test extra (pip install -e '.[test]'), "
                    "which brings mypy>=1.10", pytrace=False)
    proc = subprocess.run(
        [sys.executable, "-m", "mypy", "--config-file", str(ROOT / "pyproject.toml"), *PACKAGES],
        cwd=ROOT, capture_output=True, text=True, timeout=600)
    out = (proc.stdout + proc.stderr).strip()
    if proc.returncode != 0:
        pytest.fail(f"mypy --strict reports errors on {', '.join(PACKAGES)}:\n{out}", pytrace=False)
