"""Sphinx configuration: python -m sphinx -W --keep-going -b html docs docs/_build/html"""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))
sys.path.insert(0, str(HERE.parent))  # the source tree's mjcbf, installed or not
os.environ.setdefault("MPLBACKEND", "Agg")  # a docs build opens no window

import mjcbf  # noqa: E402

project = "mjcbf"
author = "the mjcbf developers"
copyright = "2026, the mjcbf developers"
release = version = mjcbf.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "myst_parser",
    "mjcbf_docs",  # docs/_ext: the generated reference pages
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "_ext", "Thumbs.db", ".DS_Store"]

# MyST: the existing Markdown pages as they are, $...$ math, anchors for their headings
myst_enable_extensions = ["dollarmath", "colon_fence", "deflist"]
myst_heading_anchors = 3

# autodoc + napoleon (Google style)
napoleon_google_docstring = True
napoleon_numpy_docstring = False
autodoc_member_order = "bysource"
autodoc_typehints = "signature"
autodoc_class_signature = "separated"
autodoc_preserve_defaults = False

html_theme = "furo" if importlib.util.find_spec("furo") else "alabaster"
html_title = f"mjcbf {release}"
html_static_path: list[str] = []

# docs/benchmarks.md is written by `mjcbf bench --markdown` (H1, then H3 sections): its heading
# levels are the generator's, not a mistake to fail the build on.
suppress_warnings = ["myst.header"]
