"""Sphinx configuration of the sea_pin documentation (built by ``bash scripts/docs.sh``).

What comes from where:

* API pages: ``api/index.rst`` is written at every build by ``_ext/sea_pin_docs.py`` from
  ``sea_pin.__all__`` and the modules on disk; autosummary and autodoc (with napoleon for the
  Google-style docstrings) do the rest.
* Notebooks: ``notebooks`` here is a symlink to the repository's ``notebooks/``; every
  ``*.ipynb`` there is executed by myst-nb (cached in ``_build/.jupyter_cache``) in its own
  folder, so what it writes beside itself (``output/*.html``) is where its links point.
* CLI page: sphinx-argparse over ``_ext/sea_pin_cli_parser.py``, the real ``sea-pin`` parser.
* Reproduction page: ``sea-pin reproduce --quick`` run at build time into ``_build/reproduce``.
* Parameter-file reference: ``sea_pin.dynamics.schema.render_reference()`` when it exists.
"""

from __future__ import annotations

import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS / "_ext"))

from sea_pin_docs import exported_by_module  # noqa: E402

import sea_pin  # noqa: E402

project = "sea_pin"
author = "sea_pin developers"
copyright = "2026, sea_pin developers"
release = version = sea_pin.__version__

extensions = [
    "myst_nb",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "sphinx-mathjax-offline",  # MathJax 3 served from _static: the pages need no network
    "sphinxarg.ext",
    "sea_pin_docs",
]

root_doc = "index"
templates_path = ["_templates"]
html_static_path = ["_static"]
# the repository's notebooks/ folder holds notebooks and what they write (output/*.html);
# only the notebooks at its top level are pages
exclude_patterns = ["_build", "notebooks/*/**", "notebooks/*.md", "notebooks/*.rst",
                    "**.ipynb_checkpoints", "README.md"]

# ------------------------------------------------------------------ warnings are errors
nitpicky = True
# Without network there are no intersphinx inventories, so references to other projects'
# types (which autodoc writes for every annotation) cannot resolve. These are ignored, and
# only these: every sea_pin name must resolve.
_THIRD_PARTY = r"(numpy|np|npt|numpy\.typing|scipy|pinocchio|pin|matplotlib|meshcat|dask|distributed)"
_STDLIB = r"(pathlib|collections\.abc|typing|argparse|os|io|enum|dataclasses|concurrent\.futures|types|abc)"
nitpick_ignore_regex = [
    ("py:.*", rf"{_THIRD_PARTY}(\..*)?"),
    ("py:.*", rf"{_STDLIB}\..*"),
    # the same types under the short names of annotations imported for type checking only
    ("py:class", r"(ArrayLike|NDArray|Figure|Axes|Path|Sequence|Mapping|Callable|Iterable|Iterator)"),
    # sea_pin's own aliases of numpy array types in annotations (numpy.ndarray of float/complex)
    ("py:class", r"(FloatArray|ComplexArray)"),
    # docstrings may name private helpers for the reader of the source; they have no page
    ("py:.*", r"(.*\.)?_[A-Za-z]\w*"),
]

# --------------------------------------------------------------------- API reference
autosummary_generate = True
autosummary_ignore_module_all = False
autosummary_context = {"exported_by_module": exported_by_module()}
autodoc_default_options = {"show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_typehints_description_target = "documented_params"
autodoc_type_aliases = {"FloatArray": "numpy.ndarray", "ArrayLike": "numpy.typing.ArrayLike"}
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_rtype = False
napoleon_attr_annotations = True
add_module_names = False
python_display_short_literal_types = True

# ---------------------------------------------------------------- notebooks (myst-nb)
nb_execution_mode = "cache"
nb_execution_cache_path = str(DOCS / "_build" / ".jupyter_cache")
nb_execution_timeout = 600  # per cell [s]
nb_execution_raise_on_error = True  # a failing notebook fails the build
nb_execution_show_tb = True
nb_merge_streams = True
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3

# ------------------------------------------------------------------------------ HTML
html_theme = "furo"
html_title = f"sea_pin {release}"
html_theme_options = {"navigation_with_keys": True}
html_show_sourcelink = False
html_copy_source = False
# quotes and ellipses only: "--quick" stays two hyphens in prose
smartquotes_action = "qe"
