"""Sphinx configuration of fegran's documentation (``make docs``: HTML in docs/_build/html).

Markdown pages through MyST, the API reference by autodoc (numpy-style docstrings through
napoleon), the demos as pages (``_ext/demo_pages.py``).  ``make docs`` builds with ``-n -W``:
every cross-reference must resolve and every warning fails the build.
"""
import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))
sys.path.insert(0, str(HERE.parent))

import fegran  # noqa: E402

project = "fegran"
author = "the fegran developers"
copyright = "the fegran developers"
release = version = fegran.__version__

extensions = ["sphinx.ext.autodoc", "sphinx.ext.napoleon", "sphinx.ext.mathjax", "sphinx.ext.viewcode",
              "myst_parser", "demo_pages"]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "demos/*/**"]
myst_enable_extensions = ["dollarmath", "amsmath"]
myst_heading_anchors = 3

# -- autodoc: the docstrings as they are, numpy style ------------------------------------------
autodoc_member_order = "bysource"
autodoc_default_options = {"members": True, "undoc-members": True, "show-inheritance": True}
autodoc_typehints = "description"
autodoc_typehints_description_target = "documented"
napoleon_google_docstring = False
napoleon_numpy_docstring = True


def _prose_attribute(self):
    """fegran's attribute and constant docstrings (``#:`` comments) are prose: ``"a: b"`` is not ``type: text``."""
    return self._consume_to_end()


from sphinx.ext.napoleon.docstring import NumpyDocstring  # noqa: E402

NumpyDocstring._parse_attribute_docstring = _prose_attribute

# -- every reference resolves -------------------------------------------------------------------
nitpicky = True
#: types of the libraries below fegran (no intersphinx: the build is offline)
_EXTERNAL = r"(numpy|np|mpi4py|MPI|petsc4py|PETSc|slepc4py|SLEPc|ufl|dolfinx|basix|matplotlib|scipy|pyvista|" \
            r"meshio|pathlib|typing|collections|dataclasses|argparse|logging|types|enum|abc|_io|io|os|json)(\..*)?"
nitpick_ignore_regex = [
    (r"py:.*", _EXTERNAL),
    # builtins and typing names as type hints spell them
    (r"py:(class|obj|data)", r"(Any|Callable|Dict|Iterator|List|Optional|Sequence|Tuple|Union|Path|PathLike|"
                             r"ClassVar|Iterable|Mapping|NDArray|ArrayLike|Self|Literal|module|ModuleType|"
                             r"array_like|ndarray|callable|optional|file-like|sequence|function)"),
]

# -- HTML ---------------------------------------------------------------------------------------
html_theme = "furo"
html_title = f"fegran {release}"
html_static_path = []
