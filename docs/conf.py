"""Sphinx configuration of the pfva-dyn documentation.

Build it from the repository root with ``sphinx-build -W -b html docs docs/_build/html``
(warnings are errors). The API reference is generated from each stage package's public names
(its ``__all__``), so it follows the code wherever a name's module lives; the gallery runs
every script in ``examples/`` at build time.
"""

from __future__ import annotations

import difflib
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


def _sections(title: str, mod: types.ModuleType, names: list[str], level: str) -> list[str]:
    """reST of one autosummary table per kind (classes, functions, data) of ``names``."""
    kinds: dict[str, list[str]] = {"Classes": [], "Functions": [], "Data": []}
    for n in names:
        obj = getattr(mod, n)
        kinds["Classes" if inspect.isclass(obj) else
              "Functions" if callable(obj) else "Data"].append(n)
    lines = [title, level * len(title), "", f".. currentmodule:: {mod.__name__}", ""]
    for key, group in kinds.items():
        if group and key == "Data":    # constants: on this page (a table would show the
            lines += [f"**{key}**", ""]  # docstring of their type)
            lines += [ln for n in group for ln in (f".. autodata:: {n}", "")]
        elif group:
            lines += [f"**{key}**", "", ".. autosummary::", "   :toctree: generated",
                      "   :nosignatures:", ""] + [f"   {n}" for n in group] + [""]
    return lines


def _summary(mod: types.ModuleType) -> str:
    return (inspect.getdoc(mod) or "").split("\n\n")[0].replace("\n", " ")


def public_namespaces(package: str) -> list[tuple[str, list[str]]]:
    """The modules a stage package exports by name (``pfva_dyn.dynamics.metrics``), each with
    its ``__all__`` names the package does not export itself."""
    mod = importlib.import_module(package)
    stages = {p for p, _ in STAGES}
    out = []
    for n in getattr(mod, "__all__", []):
        sub = getattr(mod, n)
        full = getattr(sub, "__name__", f"{package}.{n}")   # where it lives (a sub-package's)
        if isinstance(sub, types.ModuleType) and full not in stages:
            names = [m for m in getattr(sub, "__all__", []) if m not in mod.__all__
                     and not isinstance(getattr(sub, m), types.ModuleType)]
            if names:
                out.append((full, names))
    return out


def _write_api() -> None:
    api = HERE / "api"
    (api / "generated").mkdir(parents=True, exist_ok=True)
    index = ["API reference", "=============", "",
             "Every public name of each stage package (its ``__all__``, and the ``__all__`` of",
             "the modules it exports by name), documented from its docstring. Import the names",
             "from the package: ``from pfva_dyn.simulate import Simulation``.", "",
             ".. toctree::", "   :maxdepth: 2", ""]
    for package, title in STAGES:
        stem = package.replace("pfva_dyn.", "").replace(".", "_")
        index.append(f"   {stem}")
        mod = importlib.import_module(package)
        lines = _sections(title, mod, public_names(package), "=")
        lines[5:5] = [f"``{package}``: {_summary(mod)}", ""]
        for full, names in public_namespaces(package):
            sub = importlib.import_module(full) if full in sys.modules else getattr(
                mod, full.rsplit(".", 1)[1])
            lines += _sections(f"``{full}``", sub, names, "-")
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


def _no_type_docstring(app, what, name, obj, options, lines) -> None:
    # a constant (a dict, a tuple) has no docstring of its own: not its type's
    doc = (inspect.getdoc(type(obj)) or "").strip().splitlines()
    if what in ("data", "attribute") and lines and doc and \
            difflib.SequenceMatcher(None, lines[0], doc[0]).ratio() > 0.8:
        lines[:] = []


def _summary_keeps_literals() -> None:
    """autosummary's one-line summaries end at the first ". ", also inside ``a .. b``."""
    from sphinx.ext import autosummary

    extract = autosummary.extract_summary

    def extract_summary(doc: list[str], document) -> str:
        doc = [re.sub(r"``[^`]*``", lambda m: m.group(0).replace(". ", ".\u200b\u00a0"), ln)
               for ln in doc]
        return extract(doc, document)

    autosummary.extract_summary = extract_summary


_summary_keeps_literals()


def setup(app) -> None:
    app.connect("autodoc-process-docstring", _no_type_docstring, priority=100)
    app.connect("autodoc-process-docstring", _absolute_values, priority=600)
