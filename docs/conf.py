"""Sphinx configuration of the cdslm_gym documentation (MyST Markdown pages, furo theme).

Build: ``python -m sphinx -b html -W --keep-going docs docs/_build/html``. The API pages are
autodoc of the package's docstrings; ``_ext/cdslm_docs.py`` turns the Gymnasium-style
Markdown (``## Action Space`` headings, ``| a | b |`` tables) inside them into reST.
"""

import os
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS / "_ext"))
sys.path.insert(0, str(DOCS.parent))
os.environ.setdefault("MUJOCO_GL", "egl")  # importing the package never renders, but be safe

project = "cdslm_gym"
author = "cdslm_gym developers"
copyright = "2025, cdslm_gym developers"

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "cdslm_docs",
]

source_suffix = {".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "README*"]
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3

autodoc_default_options = {"members": True, "show-inheritance": False}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_typehints_description_target = "documented"  # no bare type lists
autodoc_typehints_format = "short"
autodoc_preserve_defaults = True
# our pages document our docstrings; the Gymnasium base class's own (Env.step, ...) are not
# written for this build
autodoc_inherit_docstrings = False
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_rtype = False
# "Attributes:" as fields of the class, not a second description of each dataclass field
napoleon_use_ivar = True

html_theme = "furo"
html_title = "cdslm_gym"
html_static_path = ["_static"]
html_show_sourcelink = False
