"""What a new user sees first: a fast, light ``import femnav``, versions, ``python -m femnav``."""

import subprocess
import sys

import femnav

HEAVY = ("matplotlib", "pyamg", "tetgen", "trimesh", "meshio")


def _run(*args):
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=120)


def test_import_loads_no_heavy_dependency():
    code = ("import sys, femnav; "
            f"print(','.join(m for m in {HEAVY!r} if m in sys.modules))")
    out = _run("-c", code)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "", f"import femnav loaded {out.stdout.strip()}"


def test_version_everywhere():
    from importlib import metadata

    assert femnav.__version__ == metadata.version("femnav")
    out = _run("-m", "femnav", "--version")
    assert out.returncode == 0 and out.stdout.strip() == f"femnav {femnav.__version__}"


def test_python_m_femnav_help_and_info():
    out = _run("-m", "femnav", "--help")
    assert out.returncode == 0 and "demo" in out.stdout and "info" in out.stdout
    out = _run("-m", "femnav", "info")
    assert out.returncode == 0, out.stderr
    for name in ("scikit-fem", "manifold3d", "triangle", "tetgen"):
        assert name in out.stdout
    assert "AGPL-3.0" in out.stdout and "not for commercial use" in out.stdout
    assert f"femnav {femnav.__version__}" in out.stdout
