"""Sphinx configuration for kornia-selc.

The build works offline: MathJax is bundled under ``_static/mathjax`` (``tex-chtml.js`` and its fonts from
the ``mathjax@3`` npm package, Apache-2.0), the model card is rendered from Markdown with MyST, and there is no
intersphinx.
"""

from __future__ import annotations

import inspect
import os
import re
import sys
from typing import Any

from docutils import nodes
from sphinx.transforms import SphinxTransform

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
    "myst_parser",
]
source_suffix = {".rst": "restructuredtext"}  # Markdown only where a page includes it with MyST
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {"members": True, "show-inheritance": False}
napoleon_google_docstring = True
napoleon_numpy_docstring = False
# Builds must work offline, so no intersphinx: references to torch and kornia render as plain text.
nitpicky = False
mathjax_path = "mathjax/tex-chtml.js"  # relative to html_static_path: no CDN
myst_enable_extensions: list[str] = []  # plain CommonMark + tables; no linkify
html_theme = "furo"
html_title = "kornia-selc"
html_static_path = ["_static"]
html_css_files = ["custom.css"]
exclude_patterns = ["_build"]


def _torch_boilerplate(name: str, obj: Any) -> bool:
    """Whether member ``name`` would be documented with ``torch.nn.Module``'s own docstring (e.g. ``forward``'s
    "Define the computation performed at every call", ``extra_repr``'s "Return the extra representation")."""
    import torch

    base = getattr(torch.nn.Module, name, None)
    if base is None or not callable(obj):
        return False
    own = inspect.getdoc(obj) if getattr(obj, "__doc__", None) else None
    return own is None or own == inspect.getdoc(base)


def skip_torch_boilerplate(app: Any, what: str, name: str, obj: Any, skip: bool, options: Any) -> Any:
    """``autodoc-skip-member``: leave out members that only inherit ``torch.nn.Module``'s docstring."""
    if what == "class" and _torch_boilerplate(name, obj):
        return True
    return None


_NOT_A_DOMAIN = re.compile(r"^mailto:[^@]+@(?![\w.-]*\.[A-Za-z]{2,}$)")


class UnlinkFalseEmails(SphinxTransform):
    """docutils turns ``word@word`` into a mailto link (standalone e-mail recognition), so ``MMA@3``,
    ``err@10`` and ``prec@0.5`` became links. Addresses whose domain does not end in a dot and a name of
    letters (``.org``) are not e-mail addresses: keep them as text."""

    default_priority = 500

    def apply(self, **kwargs: Any) -> None:
        for ref in list(self.document.findall(nodes.reference)):
            if _NOT_A_DOMAIN.match(ref.get("refuri", "")):
                ref.replace_self(nodes.Text(ref.astext()))


_BACKLINK = re.compile(r'(<a class="viewcode-back" href=")([^"#]*)#([^"]+)(")')


def fix_source_backlinks(app: Any, pagename: str, templatename: str, context: dict, doctree: Any) -> None:
    """``html-page-context``: point each ``[docs]`` link of a ``_modules/`` source page at the entry that
    documents the object.

    viewcode builds every link of a module's page from the first name the module was met under, so a module
    whose objects are documented under two names (``kornia_selc.LocalMatcher`` and
    ``kornia_selc.matching.match_maps``) got links to anchors that do not exist.
    """
    if not pagename.startswith("_modules/") or "body" not in context:
        return
    objects = app.env.domains["py"].objects
    module = pagename[len("_modules/") :].replace("/", ".")

    def target(match: re.Match) -> str:
        anchor = match.group(3)
        # the anchor is "<the module's first name>.<qualified name>": try this module's own name first
        prefixes = [m for m in sys.modules if anchor.startswith(m + ".")]
        qualname = anchor[len(max(prefixes, key=len)) + 1 :] if prefixes else anchor
        names = [anchor, f"{module}.{qualname}", *(n for n in objects if n.endswith("." + qualname))]
        entry = next((objects[n] for n in names if n in objects), None)
        if entry is None:
            return match.group(0)
        uri = app.builder.get_relative_uri(pagename, entry.docname)
        return f"{match.group(1)}{uri}#{entry.node_id}{match.group(4)}"

    context["body"] = _BACKLINK.sub(target, context["body"])


def setup(app: Any) -> None:
    app.connect("autodoc-skip-member", skip_torch_boilerplate)
    app.connect("html-page-context", fix_source_backlinks)
    app.add_transform(UnlinkFalseEmails)
