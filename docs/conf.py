"""Sphinx configuration of the gearhbm documentation (built by .ci/run with -W --keep-going)."""
import os
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(DOCS / "_ext"))
os.environ.setdefault("MPLBACKEND", "Agg")

import gearhbm  # noqa: E402  (the installed package documents itself)

project = "gearhbm"
author = "the gearhbm authors"
copyright = "the gearhbm authors (MIT licence)"
release = version = gearhbm.__version__

extensions = [
    "myst_parser",               # Markdown pages, the study READMEs and docs/study_file.md as they are
    "sphinx.ext.autodoc",        # the API reference from the docstrings
    "plain_docstrings",          # the plain-text docstrings read as reST (runs before napoleon)
    "sphinx.ext.napoleon",       # numpy-style "Parameters / Returns" sections
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "sphinx_gallery.gen_gallery",  # runs examples/*.py at build time, fails the build on an error
    "gearhbm_docs",              # API pages and the gallery of committed studies, generated at build time
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "auto_examples/*.ipynb", "auto_examples/*.py", "auto_examples/*.zip",
                    "auto_examples/*.json", "auto_examples/*.md5"]
root_doc = "index"

myst_enable_extensions = ["dollarmath", "colon_fence"]
myst_heading_anchors = 3         # docs/study_file.md links its sections by their #anchors

autodoc_default_options = {"members": True}   # documented members only, no "Bases: object"
autodoc_member_order = "bysource"
autodoc_typehints = "signature"     # the types stay in the signature, not a second list
autodoc_preserve_defaults = True  # print `Lambda=0.8`, not the evaluated default objects
napoleon_google_docstring = False
napoleon_numpy_docstring = True
napoleon_use_rtype = False
napoleon_use_param = False       # types in the docstrings are free text: show them, do not link them
# "Attributes" read like "Parameters" (autodoc documents the dataclass fields themselves once)
napoleon_custom_sections = [("Attributes", "params_style")]

sphinx_gallery_conf = {
    "examples_dirs": str(ROOT / "examples"),
    "gallery_dirs": "auto_examples",
    "filename_pattern": r".*\.py$",      # execute every example, not only plot_*.py
    "abort_on_example_error": False,     # run them all, then fail the build listing every error
    "only_warn_on_example_error": False,
    "download_all_examples": False,
    "remove_config_comments": True,
    "within_subsection_order": "FileNameSortKey",
    "show_memory": False,
    "plot_gallery": "True",
}

html_theme = "furo"
html_title = f"gearhbm {release}"
html_static_path = []
