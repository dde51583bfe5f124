"""Sphinx configuration of femnav's documentation.

Build (offline, warnings are errors)::

    pip install -e ".[docs]"
    sphinx-build -W --keep-going docs docs/_build/html

Pages are MyST Markdown; the API reference is generated from ``femnav.__all__``
(``reference/api.md`` is rewritten here when a name was added or removed;
``tests/test_docs_snippets.py`` checks the tracked copy is current); the gallery runs
``examples/ex*.py`` with ``FEMNAV_EXAMPLES_COARSE=1`` (the tests' coarse mode) and shows
the figures each example writes to its ``--figures`` folder.
"""

from __future__ import annotations

import atexit
import os
import shutil
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))
os.environ["FEMNAV_EXAMPLES_COARSE"] = "1"
os.environ.setdefault("MPLBACKEND", "Agg")

import femnav  # noqa: E402

project = "femnav"
author = "the femnav developers"
copyright = "the femnav developers (MIT licence)"
release = version = femnav.__version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "sphinx_gallery.gen_gallery",
]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
exclude_patterns = ["_build", "**/_build", "auto_examples/*.ipynb", "auto_examples/*.py",
                    "auto_examples/*.zip", "auto_examples/*.json", "sg_execution_times.rst"]
templates_path = ["_templates"]
myst_enable_extensions = ["colon_fence", "deflist"]
myst_heading_anchors = 3
suppress_warnings = ["myst.header", "config.cache"]

html_theme = "furo"
html_title = f"femnav {release}"
html_static_path = ["_static"]
html_favicon = "_static/femnav.svg"

# -- API: every public name of femnav.__all__ ------------------------------------------
autosummary_generate = True
autosummary_imported_members = True
autodoc_default_options = {"members": True, "inherited-members": False,
                           "show-inheritance": True}
autodoc_typehints = "none"  # numpydoc's parameter sections carry the types
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_validation_checks: set[str] = set()
numpydoc_xref_param_type = False


def _write_api_page() -> None:
    """``reference/api.md``: one autosummary entry per name of ``femnav.__all__``."""
    names = [n for n in femnav.__all__ if not n.startswith("_")]
    groups = {"Errors and warnings": [], "Classes": [], "Functions and values": []}
    for n in names:
        obj = getattr(femnav, n)
        if isinstance(obj, type) and issubclass(obj, (Exception, Warning)):
            groups["Errors and warnings"].append(n)
        elif isinstance(obj, type):
            groups["Classes"].append(n)
        else:
            groups["Functions and values"].append(n)
    out = ["# API reference", "",
           "Every public name of `femnav` (`femnav.__all__`), from its numpydoc docstring. "
           "`import femnav as fn` loads each name lazily, on first use.", ""]
    for title, group in groups.items():
        out += [f"## {title}", "", "```{eval-rst}", ".. currentmodule:: femnav", "",
                ".. autosummary::", "   :toctree: generated", "   :nosignatures:", ""]
        out += [f"   {n}" for n in group] + ["```", ""]
    page = HERE / "reference" / "api.md"
    text = "\n".join(out)
    if not page.exists() or page.read_text() != text:
        page.write_text(text)


_write_api_page()

# -- gallery: examples/ex*.py in coarse mode --------------------------------------------
#: the slowest examples in coarse mode are shown with their code and their tracked figure
#: (examples/figures/) but not executed here; tests/test_examples.py runs every example.
#: Seconds in coarse mode (tests) / in this build beside other jobs (load 6 on 2 cores):
#: ex11 133 / –, ex12 97 / –, ex13 33 / 169, ex08 – / 74, ex09 24 / 72. The rest take
#: 4–34 s each, about 2 minutes in all on that loaded machine.
NOT_EXECUTED = ("ex08", "ex09", "ex11", "ex12", "ex13")
_FIGS = Path(tempfile.mkdtemp(prefix="femnav-gallery-"))
atexit.register(shutil.rmtree, _FIGS, ignore_errors=True)


def _reset_argv(gallery_conf, script_vars):
    """Each example writes its figures to its own folder (picked up by the scraper), and
    finds its data beside itself: ``__file__`` is set as ``python examples/exNN.py`` sets it
    (sphinx-gallery leaves it out; this hook runs once the example's globals exist)."""
    script_vars["example_globals"]["__file__"] = str(script_vars["src_file"])
    out = _FIGS / Path(script_vars["src_file"]).stem
    out.mkdir(parents=True, exist_ok=True)
    return ["--figures", str(out)]


def _figure_scraper(block, block_vars, gallery_conf):
    """The PNG files the example wrote to its ``--figures`` folder since the last block."""
    from sphinx_gallery.scrapers import figure_rst, matplotlib_scraper

    folder = _FIGS / Path(block_vars["src_file"]).stem
    seen = block_vars.setdefault("femnav_seen", set())
    new = sorted(p for p in folder.glob("*.png") if p.name not in seen) if folder.exists() else []
    paths = []
    for p, target in zip(new, block_vars["image_path_iterator"]):
        seen.add(p.name)
        shutil.copyfile(p, target)
        paths.append(target)
    rst = figure_rst(paths, gallery_conf["src_dir"]) if paths else ""
    return rst + matplotlib_scraper(block, block_vars, gallery_conf)


def _rst_docstring(text: str, name: str) -> str:
    """An example's docstring as reStructuredText: its first line becomes the page title
    (the examples' docstrings are plain prose for ``help()`` and the terminal), and a ``|``
    outside double back-quotes is literal (``|x|`` is a norm, not a substitution)."""
    import re

    head, _, rest = text.strip("\n").partition("\n")
    figures = sorted((ROOT / "examples" / "figures").glob(f"{name[:4]}_*.png"))
    if name[:4] in NOT_EXECUTED and figures:  # not run here: its tracked figures
        rest += ("\n\nNot run in the documentation build (too slow); the figures below are the "
                 "tracked ones of ``examples/figures/``, made at full size.\n\n")
        rest += "\n\n".join(f".. image:: /../examples/figures/{f.name}\n   :alt: {f.stem}\n"
                             for f in figures)
    parts = re.split(r"(``.*?``)", rest, flags=re.S)
    rest = "".join(q if q.startswith("``") else q.replace("|", "\\|") for q in parts)
    return f"{head}\n{'=' * (2 * len(head))}\n{rest}\n"


def _patch_gallery_parser() -> None:
    """Pass each example's first text block through :func:`_rst_docstring`."""
    import sphinx_gallery.py_source_parser as parser

    if getattr(parser.split_code_and_text_blocks, "femnav", False):
        return
    original = parser.split_code_and_text_blocks

    def split(source_file, return_node=False):
        out = list(original(source_file, return_node=return_node))
        blocks = out[1]
        if blocks and blocks[0].type == "text" and Path(source_file).name.startswith("ex"):
            blocks[0] = blocks[0]._replace(content=_rst_docstring(blocks[0].content,
                                                                   Path(source_file).name))
        return tuple(out)

    split.femnav = True
    parser.split_code_and_text_blocks = split


_patch_gallery_parser()

sphinx_gallery_conf = {
    "examples_dirs": str(ROOT / "examples"),
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"/ex(?!%s)\d\d_.*\.py$" % "|".join(n[2:] + "_" for n in NOT_EXECUTED),
    "ignore_pattern": r"make_gallery\.py",
    "example_extensions": {".py"},
    "reset_argv": _reset_argv,
    "image_scrapers": (_figure_scraper,),
    "download_all_examples": False,
    "plot_gallery": "True",
    "abort_on_example_error": True,
    "remove_config_comments": True,
    "within_subsection_order": "FileNameSortKey",
    "show_memory": False,
    "show_signature": False,
    "copyfile_regex": r".*\.toml$",
}
