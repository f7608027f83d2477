"""Sphinx configuration of the maplang API reference (``make docs``; warnings are errors)."""

import warnings

# numpydoc parses numba's own vectorize docstring (imported by maplang.ops.local) and warns
# about its Google-style sections; nothing of maplang's
warnings.filterwarnings("ignore", message=r"(?s).*in the docstring of vectorize", category=UserWarning)

project = "maplang"
author = "maplang developers"
copyright = "maplang developers"  # noqa: A001 - Sphinx's name
extensions = ["sphinx.ext.autodoc", "numpydoc"]
autodoc_member_order = "bysource"
autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": False}
numpydoc_show_class_members = False
numpydoc_validation_checks: set = set()
exclude_patterns = ["_build"]
html_theme = "alabaster"
nitpicky = False
