"""Sphinx configuration of the seqpred_verify site (build: see README.md, "Documentation")."""

from __future__ import annotations

import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))
sys.path.insert(0, str(HERE.parent))  # the checkout's package, also when it is not installed

import seqpred_verify  # noqa: E402

os.environ.setdefault("MPLBACKEND", "Agg")

project = "seqpred_verify"
author = "seqpred_verify developers"
copyright = "seqpred_verify developers"
release = version = seqpred_verify.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.mathjax",
    "numpydoc",
    "sphinx_gallery.gen_gallery",
    "apiref",
]

exclude_patterns = ["_build", "tutorial", "examples"]
templates_path: list[str] = []
html_theme = "alabaster"
html_theme_options = {
    "description": "Verification of sequential-predictor controllers",
    "fixed_sidebar": True,
    "page_width": "1180px",
    "sidebar_width": "250px",
}
html_static_path: list[str] = []
html_show_sourcelink = False

add_module_names = False  # each module has its own section heading
autodoc_member_order = "bysource"
autodoc_typehints = "none"  # the numpydoc sections give the types
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

sphinx_gallery_conf = {
    "examples_dirs": ["tutorial", "examples"],
    "gallery_dirs": ["generated/tutorial", "generated/gallery"],
    "filename_pattern": r".*\.py$",  # run every script when the site builds
    "ignore_pattern": r"^_",
    "within_subsection_order": "FileNameSortKey",
    "abort_on_example_error": True,
    "only_warn_on_example_error": False,
    "download_all_examples": False,
    "remove_config_comments": True,
    "show_memory": False,
    "show_signature": False,
    "image_scrapers": ("matplotlib",),
    "reset_modules": ("matplotlib",),
    "capture_repr": ("__repr__",),
    "write_computation_times": False,
}
