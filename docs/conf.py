"""Sphinx configuration of filmplan's documentation (why Sphinx: docs/index.rst).

Build it from the repository root with warnings as errors::

    sphinx-build -W --keep-going -b html docs docs/_build/html
"""

from __future__ import annotations

import re
import sys
import types
import typing
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from sphinx.application import Sphinx

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the source tree, even when filmplan is not installed

import filmplan  # noqa: E402

project = "filmplan"
author = "the filmplan authors"
copyright = author
release = filmplan.__version__
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.viewcode",
    "numpydoc",
    "myst_parser",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
templates_path = ["_templates"]
exclude_patterns = ["_build"]

# One page per module (docs/api/*), written at build time from the docstrings.
autosummary_generate = True
# A module page documents the names of its __all__ (autodoc follows __all__).
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_typehints = "none"  # numpydoc's Parameters sections give the types

numpydoc_show_class_members = False  # autodoc documents the members themselves
numpydoc_xref_param_type = False

# Markdown pages link to each other's headings (#fragment), as GitHub renders them.
myst_heading_anchors = 4

html_theme = "alabaster"
html_title = f"filmplan {release}"

DOCS = Path(__file__).resolve().parent
_LINK = re.compile(r"\]\((?![a-z][a-z0-9+.-]*:|#)([^)\s#]+)")


def _links_out_of_docs(app: Sphinx, docname: str, source: list[str]) -> None:
    """Turn a Markdown page's relative link to a repository file outside ``docs/`` into
    a download of that file: Sphinx has no page for it. (The links themselves are made
    for reading the pages in the repository; ``tests/test_docs.py`` checks them.)"""
    path = Path(app.env.doc2path(docname))
    if path.suffix != ".md":
        return

    def rewrite(m: re.Match[str]) -> str:
        target = (path.parent / m.group(1)).resolve()
        outside = not target.is_relative_to(DOCS) and target.is_file()
        return f"](path:{m.group(1)}" if outside else m.group(0)

    source[0] = _LINK.sub(rewrite, source[0])


def _alias_signature(
    app: Sphinx, what: str, name: str, obj: object, options: object, sig: str, retann: str
) -> tuple[str, str] | None:
    """A type alias (``Box = tuple[np.ndarray, np.ndarray]``) keeps the signature autodoc
    gives it: numpydoc, which runs after this, would read the docstring of ``tuple``."""
    if isinstance(obj, types.GenericAlias | typing._GenericAlias):  # type: ignore[attr-defined]
        return sig, retann
    return None


def setup(app: Sphinx) -> None:
    app.connect("source-read", _links_out_of_docs)
    app.connect("autodoc-process-signature", _alias_signature, priority=100)
