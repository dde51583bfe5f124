"""Every ```` ```python ```` block of README.md and docs/**/*.md runs as it is.

Each block is written to a file and run as a script (``__name__ == "__main__"``, so a
sweep's ``if __name__ == "__main__":`` guard is exercised as a user saving the block would)
in a fresh process, in an empty temporary folder, with a time limit. A block that needs
an extra needs one the test extra installs (dask, pandas, PythonCDT, gmsh, scikit-fmm),
so every block runs in ``python -m pytest``. Blocks that are not meant to run use another
fence (```` ```bash ````, ```` ```text ````, ```` ```toml ````). The module is in the
slow lane (tests/conftest.py): about 25 blocks of 3–20 s each.
"""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
#: seconds one block may take (the docs promise < 60 s; the margin is for a loaded machine)
TIME_LIMIT = 180
#: generated pages (sphinx-gallery, autosummary) and the build are not sources
SKIP_DIRS = ("_build", "auto_examples", "generated")
FENCE = re.compile(r"^```python[ \t]*\n(.*?)^```[ \t]*$", re.S | re.M)


def sources():
    files = [ROOT / "README.md"]
    files += sorted(p for p in DOCS.rglob("*.md")
                    if not any(part in SKIP_DIRS for part in p.relative_to(DOCS).parts))
    return files


def blocks():
    """``(id, code)`` per block: id is ``path:line``."""
    out = []
    for path in sources():
        text = path.read_text(encoding="utf-8")
        for m in FENCE.finditer(text):
            line = text.count("\n", 0, m.start()) + 1
            out.append((f"{path.relative_to(ROOT)}:{line}", m.group(1)))
    return out


BLOCKS = blocks()


def test_the_documentation_has_blocks_to_run():
    """The extraction finds the README's example and the tutorials' blocks (a fence
    spelled differently would silently leave the test)."""
    ids = [i for i, _ in BLOCKS]
    assert any(i.startswith("README.md:") for i in ids), ids
    assert sum(i.startswith("docs/tutorials/") for i in ids) >= 5, ids
    for path in sources():  # every python fence is one the pattern reads
        text = path.read_text(encoding="utf-8")
        n = len(re.findall(r"^```\s*(?:\{code-block\}\s*)?python", text, re.M))
        assert n == len(FENCE.findall(text)), f"{path}: a python fence the test cannot read"


@pytest.mark.parametrize("block_id,code", BLOCKS, ids=[b[0] for b in BLOCKS])
def test_block_runs(block_id, code, tmp_path):
    script = tmp_path / "block.py"
    script.write_text(code, encoding="utf-8")
    env = dict(os.environ, MPLBACKEND="Agg",
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    try:
        run = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=env,
                             capture_output=True, text=True, timeout=TIME_LIMIT)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{block_id} took more than {TIME_LIMIT} s", pytrace=False)
    if run.returncode != 0:
        pytest.fail(f"{block_id} failed (exit {run.returncode}):\n{code}\n--- stderr ---\n"
                    f"{run.stderr[-4000:]}", pytrace=False)


def test_api_page_lists_every_public_name():
    """docs/reference/api.md (written by docs/conf.py) names every name of femnav.__all__."""
    import femnav

    text = (DOCS / "reference" / "api.md").read_text(encoding="utf-8")
    listed = set(re.findall(r"^   (\w+)$", text, re.M))
    public = {n for n in femnav.__all__ if not n.startswith("_")}
    assert listed == public, (f"missing {sorted(public - listed)}, extra {sorted(listed - public)}; "
                              "build the docs (docs/conf.py rewrites the page)")
