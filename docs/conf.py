"""Sphinx configuration of the cablecam documentation site.

Build (warnings are errors, as ``.ci/run`` does)::

    sphinx-build -W --keep-going -b html docs docs/_build/html

The notebooks of ``notebooks/`` are copied into ``docs/notebooks/`` (gitignored) and executed in
quick mode by myst-nb; the API reference's pages are written by ``_ext/public_api.py``.
"""

from __future__ import annotations

import os
import shutil
import sys
from importlib.metadata import version as package_version
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(DOCS / "_ext"))
sys.path.insert(0, str(ROOT))  # document this checkout, not another installed copy

project = "cablecam"
author = "the cablecam authors"
copyright = "the cablecam authors"
release = package_version("cablecam")
version = release

extensions = [
    "myst_nb",
    "numpydoc",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "public_api",
]

# docs/README.md is the folder's index on GitHub; the site's is index.md and explanations.md
exclude_patterns = ["_build", "README.md", "**.ipynb_checkpoints", "notebooks/*.json"]
templates_path = ["_templates"]

html_theme = "pydata_sphinx_theme"
html_title = f"cablecam {release}"
html_theme_options = {
    "navigation_depth": 3,
    "show_toc_level": 2,
    "header_links_before_dropdown": 6,
}
html_static_path: list[str] = []

# -- MyST: GitHub's heading anchors, so the pages' links work both on GitHub and here
myst_heading_anchors = 3
myst_enable_extensions = ["dollarmath", "colon_fence"]

# -- the API reference
public_api_packages = ["cosim", "analysis", "fmus"]
autodoc_inherit_docstrings = True  # an overriding method shows its base's docstring
autodoc_member_order = "bysource"
autodoc_typehints = "signature"
autodoc_default_options = {"exclude-members": "model_config"}  # pydantic's, in every Schema
numpydoc_show_class_members = False  # autodoc's :members: lists them
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
# Only what does not import here: none of the project's own packages or their dependencies
# (the docs extra installs the dev extra, libcosimpy and ecospy included).
autodoc_mock_imports: list[str] = []

# -- the notebooks, executed in quick mode (what the tests run) at build time
NOTEBOOKS_SRC = ROOT / "notebooks"
NOTEBOOKS_DST = DOCS / "notebooks"


def _copy_notebooks() -> None:
    """Mirror ``notebooks/*.ipynb`` into ``docs/notebooks/`` (copy the changed, drop the gone)."""
    NOTEBOOKS_DST.mkdir(exist_ok=True)
    sources = {p.name: p for p in NOTEBOOKS_SRC.glob("*.ipynb")}
    for name, src in sources.items():
        dst = NOTEBOOKS_DST / name
        if not dst.is_file() or dst.read_bytes() != src.read_bytes():
            shutil.copy2(src, dst)
    for dst in NOTEBOOKS_DST.glob("*.ipynb"):
        if dst.name not in sources:
            dst.unlink()


_copy_notebooks()
# the kernels inherit this environment: quick mode, outputs outside the source tree, no display
os.environ["CABLECAM_NOTEBOOK_QUICK"] = "1"
os.environ.setdefault("CABLECAM_NOTEBOOK_OUT", str(DOCS / "_build" / "notebook_out"))
os.environ["MPLBACKEND"] = "Agg"
os.environ["PYTHONPATH"] = os.pathsep.join(
    [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])

nb_execution_mode = "cache"  # re-run a notebook only when its code changed
nb_execution_cache_path = str(DOCS / "_build" / "jupyter_cache")
nb_execution_timeout = 300  # per cell, as tests/test_notebooks.py
nb_execution_raise_on_error = True
nb_execution_show_tb = True
nb_merge_streams = True
