"""Sphinx configuration of the pfva-dyn documentation.

Build it from the repository root with ``sphinx-build -W -b html docs docs/_build/html``
(warnings are errors). The API reference is generated from each stage package's public names
(its ``__all__``), so it follows the code wherever a name's module lives; the gallery runs
every script in ``examples/`` at build time.
"""

from __future__ import annotations

import importlib
import inspect
import re
import sys
import types
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT / "src"))

import pfva_dyn  # noqa: E402

project = "pfva-dyn"
author = "the pfva-dyn developers"
copyright = "pfva-dyn developers, BSD 3-Clause"
release = version = pfva_dyn.__version__

extensions = [
    "myst_parser",
    "numpydoc",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx_gallery.gen_gallery",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "api/generated/*.md", "**/README.md"]
myst_heading_anchors = 3
myst_enable_extensions = ["dollarmath"]
suppress_warnings = ["myst.header"]

templates_path = ["_templates"]
autosummary_generate = True
autodoc_default_options = {"members": False}
numpydoc_show_class_members = False
numpydoc_validation_checks: set[str] = set()
numpydoc_xref_param_type = False

html_theme = "pydata_sphinx_theme"
html_title = "pfva-dyn"
html_logo = None
html_static_path: list[str] = []
html_theme_options = {
    "github_url": "https://github.com/pfva-dyn/pfva-dyn",
    "navigation_with_keys": False,
    "show_toc_level": 2,
}

sphinx_gallery_conf = {
    "examples_dirs": [str(ROOT / "examples")],
    "gallery_dirs": ["auto_examples"],
    "filename_pattern": r".*\.py$",
    "ignore_pattern": r"__init__\.py",
    "within_subsection_order": "FileNameSortKey",
    "download_all_examples": False,
    "remove_config_comments": True,
    "plot_gallery": "True",
    "capture_repr": (),
    "matplotlib_animations": False,
    "backreferences_dir": "api/backreferences",   # "Examples using X" on the API pages
    "doc_module": ("pfva_dyn",),
    "prefer_full_module": {r"pfva_dyn\..*"},
}

# --------------------------------------------------------------------------------------------
# API reference: one page per stage package, one entry per public name of its __all__
# --------------------------------------------------------------------------------------------

STAGES = [
    ("pfva_dyn.model", "Model: robots and transmissions"),
    ("pfva_dyn.model.effects", "Model effects"),
    ("pfva_dyn.model.spec", "Transmission specs (TOML, URDF)"),
    ("pfva_dyn.measure", "Measure: the measurement format"),
    ("pfva_dyn.dynamics", "Dynamics"),
    ("pfva_dyn.simulate", "Simulate"),
    ("pfva_dyn.diagnose", "Diagnose"),
    ("pfva_dyn.studies", "Studies"),
    ("pfva_dyn.view", "View"),
    ("pfva_dyn.bench", "Benchmarks"),
]


def public_names(package: str) -> list[str]:
    """The names of ``package.__all__`` that are not modules (submodules move; the names do
    not)."""
    mod = importlib.import_module(package)
    return [n for n in getattr(mod, "__all__", [])
            if not isinstance(getattr(mod, n), types.ModuleType)]


def _write_api() -> None:
    api = HERE / "api"
    api.mkdir(exist_ok=True)
    index = ["API reference", "=============", "",
             "Every public name of each stage package (its ``__all__``), documented from its",
             "docstring. Import them from the package: ``from pfva_dyn.simulate import",
             "Simulation``.", "", ".. toctree::", "   :maxdepth: 1", ""]
    for package, title in STAGES:
        stem = package.replace("pfva_dyn.", "").replace(".", "_")
        index.append(f"   {stem}")
        mod = importlib.import_module(package)
        lines = [title, "=" * len(title), "", f".. currentmodule:: {package}", "",
                 f"``{package}``: " + (inspect.getdoc(mod) or "").split("\n\n")[0]
                 .replace("\n", " "), ""]
        kinds = {"Classes": [], "Functions": [], "Data": []}
        for n in public_names(package):
            obj = getattr(mod, n)
            key = ("Classes" if inspect.isclass(obj) else
                   "Functions" if callable(obj) else "Data")
            kinds[key].append(n)
        for key, names in kinds.items():
            if not names:
                continue
            lines += [key, "-" * len(key), "", ".. autosummary::", "   :toctree: generated",
                      "   :nosignatures:", ""] + [f"   {n}" for n in names] + [""]
        text = "\n".join(lines)
        path = api / f"{stem}.rst"
        if not path.is_file() or path.read_text() != text:
            path.write_text(text)
    text = "\n".join(index) + "\n"
    if not (api / "index.rst").is_file() or (api / "index.rst").read_text() != text:
        (api / "index.rst").write_text(text)


_write_api()

# |x| in a docstring is an absolute value, not a reST substitution
_BARS = re.compile(r"(?<![|\\`])\|([^|\s`](?:[^|`]*?[^|\s`])?)\|(?![|_`])")


def _absolute_values(app, what, name, obj, options, lines) -> None:
    for i, line in enumerate(lines):
        if not line.lstrip().startswith(("|", "+")):
            lines[i] = _BARS.sub(r"\\|\1\\|", line)


def setup(app) -> None:
    app.connect("autodoc-process-docstring", _absolute_values, priority=600)
