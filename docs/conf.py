"""Sphinx configuration for kornia-selc."""

from __future__ import annotations

import os
import sys

sys.path.insert(0, os.path.abspath(".."))

import kornia_selc  # noqa: E402

project = "kornia-selc"
author = "kornia-selc developers"
copyright = "2026, kornia-selc developers"
release = kornia_selc.__version__
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
]
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {"members": True, "show-inheritance": False}
napoleon_google_docstring = True
napoleon_numpy_docstring = False
# Builds must work offline, so no intersphinx: references to torch and kornia render as plain text.
nitpicky = False
html_theme = "furo"
html_title = "kornia-selc"
html_static_path = ["_static"]
exclude_patterns = ["_build"]
