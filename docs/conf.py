"""Sphinx configuration of linbtf's documentation (`make docs`).

Two kinds of page are written here at build time, from the code and the data
they describe, so that neither can go stale: the API reference (one page per
public module, every name of its ``__all__``) and the experiment tables of the
findings page (from the JSON in ``results/``, through ``results/readme_numbers.py``).
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import json
import os
import pkgutil
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(ROOT / "src"))
os.environ.setdefault("MPLBACKEND", "Agg")

import linbtf  # noqa: E402  (after the source tree is on sys.path)

project = "linbtf"
author = "linbtf developers"
copyright = "2026, linbtf developers"
release = linbtf.__version__
version = ".".join(release.split(".")[:2])

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "numpydoc",
    "myst_parser",
    "sphinx_gallery.gen_gallery",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
# The generated Markdown pieces are included into pages, not pages of their own.
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store", "**/README.md", "examples/*.py", "_generated/*.md",
                    "_generated/findings/*"]
templates_path: list[str] = []
html_static_path = ["_static"]
html_theme = "alabaster"
html_title = f"linbtf {release}"
html_theme_options = {
    "description": "Linear models of material BTFs",
    "fixed_sidebar": True,
    "page_width": "1240px",
    "sidebar_width": "310px",
}

myst_enable_extensions = ["dollarmath", "colon_fence"]
myst_heading_anchors = 3
# numpydoc lists a docstring's References as citations; not every one is cited in the text above it.
suppress_warnings = ["ref.citation"]

autodoc_default_options = {"member-order": "bysource"}
autodoc_typehints = "none"  # the numpydoc Parameters sections carry the types and shapes
autosummary_generate = False  # the reference pages are written below, one per module
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

sphinx_gallery_conf = {
    "examples_dirs": str(DOCS / "examples"),
    "gallery_dirs": str(DOCS / "auto_examples"),
    "filename_pattern": r"/plot_",
    "download_all_examples": False,
    "remove_config_comments": True,
    "within_subsection_order": "FileNameSortKey",
    "reset_modules": ("matplotlib",),
    "abort_on_example_error": True,
    "show_memory": False,
    "image_scrapers": ("matplotlib",),
}


# --- the API reference -------------------------------------------------------------------------

GENERATED = DOCS / "_generated"


def public_modules() -> list[str]:
    """Every importable module of linbtf without a private part in its dotted name, sorted."""
    names = ["linbtf"]
    for info in pkgutil.walk_packages(linbtf.__path__, "linbtf."):
        if not any(part.startswith("_") for part in info.name.split(".")):
            names.append(info.name)
    return sorted(names)


def _key(obj, attr: str):
    """Identity of a public object. Constants also by name: equal small ints and strings share one id."""
    return id(obj) if (inspect.isclass(obj) or inspect.isroutine(obj)) else (id(obj), attr)


def _home(modules: dict[str, object]) -> dict:
    """The one module whose page documents each public object (an object is described once).

    The module that defines it, where that module is public and lists it; otherwise the most
    specific public module that lists it (a re-export from a private module).
    """
    listed: dict = {}
    for name, mod in modules.items():
        for attr in getattr(mod, "__all__", ()):
            obj = getattr(mod, attr)
            if not inspect.ismodule(obj):
                listed.setdefault(_key(obj, attr), []).append(name)
    home = {}
    for name, mod in modules.items():
        for attr in getattr(mod, "__all__", ()):
            obj = getattr(mod, attr)
            if inspect.ismodule(obj) or _key(obj, attr) in home:
                continue
            where = listed[_key(obj, attr)]
            defined = getattr(obj, "__module__", None) if (inspect.isclass(obj) or inspect.isroutine(obj)) else None
            home[_key(obj, attr)] = defined if defined in where else max(where, key=lambda m: (m.count("."), m))
    return home


def _directive(obj) -> str:
    if inspect.isclass(obj):
        return "autoclass"
    if inspect.isroutine(obj) or callable(obj):
        return "autofunction"
    return "autodata"


def _attribute_docs(module: str) -> set[str]:
    """Names of the module-level constants that carry their own docstring (``#:`` or a string after)."""
    from sphinx.pycode import ModuleAnalyzer

    try:
        return {name for (scope, name) in ModuleAnalyzer.for_module(module).find_attr_docs() if scope == ""}
    except Exception:  # a module without readable source: no attribute documentation
        return set()


def _data_entry(module: str, attr: str, obj, documented: set[str]) -> list[str]:
    """A constant: its own docstring where it has one, else its value (never the docstring of its type)."""
    if attr in documented:
        return [f".. autodata:: {module}.{attr}", ""]
    value = repr(obj)
    value = value if len(value) <= 70 and "\n" not in value else f"<{type(obj).__name__}>"
    return [f".. py:data:: {module}.{attr}", f"   :value: {value}", ""]


def write_api_reference() -> None:
    out = GENERATED / "api"
    out.mkdir(parents=True, exist_ok=True)
    modules = {name: importlib.import_module(name) for name in public_modules()}
    home = _home(modules)
    pages = []
    for name, mod in modules.items():
        names = list(getattr(mod, "__all__", ()))
        title = f"``{name}``"
        lines = [title, "=" * len(title), "", f".. automodule:: {name}", "   :no-members:", ""]
        if not names:
            lines += ["This module has no public names of its own (no ``__all__``).", ""]
        own, elsewhere, submodules = [], [], []
        for attr in names:
            obj = getattr(mod, attr)
            if inspect.ismodule(obj):
                submodules.append(obj.__name__)
            elif home[_key(obj, attr)] == name:
                own.append(attr)
            else:
                elsewhere.append((attr, home[_key(obj, attr)]))
        if own:
            lines += [".. currentmodule:: " + name, "", ".. autosummary::", ""]
            lines += [f"   {attr}" for attr in own] + [""]
        if elsewhere or submodules:
            lines += ["Also importable from here (each documented where it is defined):", ""]
            lines += [f"- :mod:`{sub}`" for sub in submodules]
            lines += [f"- ``{attr}``: :obj:`{where}.{attr}`" for attr, where in elsewhere]
            lines.append("")
        documented = _attribute_docs(name)
        for attr in own:
            obj = getattr(mod, attr)
            directive = _directive(obj)
            if directive == "autodata":
                lines += _data_entry(name, attr, obj, documented)
                continue
            lines.append(f".. {directive}:: {name}.{attr}")
            if directive == "autoclass":
                lines.append("   :members:")
            lines.append("")
        text = "\n".join(lines)
        path = out / f"{name}.rst"
        if not path.exists() or path.read_text() != text:  # unchanged pages keep their mtime: fast rebuilds
            path.write_text(text)
        pages.append(name)
    index = ["API reference", "=============", "",
             "Every public name of every module (its ``__all__``), documented where it is defined;",
             "a name re-exported by another module links there.", "",
             ".. toctree::", "   :maxdepth: 1", ""] + [f"   {p}" for p in pages] + [""]
    (out / "index.rst").write_text("\n".join(index))


# --- the findings page: tables generated from results/ ------------------------------------------

# Wall time and load of each recorded run, as the run's notes state them (results/README.md).
RUNS = {
    "bases": ("experiment-bases/results.json", ("19 min 35 s", "2-3.5")),
    "sparse": ("experiment-sparse/results.json", ("17 min 10 s wall, 21 min 45 s CPU in all", "3.5-6", 2)),
    "multiplex": ("experiment-multiplex/results.json", ("12 min 21 s wall, 6 min 40 s CPU", "3.5-6")),
}


def write_findings() -> None:
    spec = importlib.util.spec_from_file_location("readme_numbers", ROOT / "results" / "readme_numbers.py")
    numbers = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(numbers)
    out = GENERATED / "findings"
    out.mkdir(parents=True, exist_ok=True)
    for which, (rel, args) in RUNS.items():
        path = ROOT / "results" / rel
        res = json.loads(path.read_text())
        if which == "sparse":
            hl_path = path.parent / "highlights.json"
            hl = json.loads(hl_path.read_text()) if hl_path.exists() else None
            text = numbers.sparse_block(res, *args, hl=hl)
        else:
            text = getattr(numbers, f"{which}_block")(res, *args)
        # The generator speaks of the material set by its history; a reader needs its content.
        text = text.replace("24 synthetic materials of issue 17", "24 synthetic materials")
        text = text.replace("the materials of issue 17", "the synthetic materials")
        (out / f"{which}.md").write_text(text.rstrip("\n") + "\n")


# The user guide in reading order; pages added to docs/guide/ later follow, by name.
GUIDE = ["conventions", "samplings", "colour", "synthetic", "engine", "backends", "interpolation", "browser",
         "mitsuba", "bases", "sparse", "multiplex", "photographs", "files", "cli", "scale", "layout"]


def write_guide_toctree() -> None:
    pages = sorted(p.stem for p in (DOCS / "guide").glob("*.md") if p.stem != "index")
    order = [p for p in GUIDE if p in pages] + [p for p in pages if p not in GUIDE]
    lines = ["```{toctree}", ":maxdepth: 2", ""] + [f"/guide/{p}" for p in order] + ["```", ""]
    (GENERATED / "guide-toctree.md").write_text("\n".join(lines))


def _generate(app) -> None:
    GENERATED.mkdir(exist_ok=True)
    write_api_reference()
    write_findings()
    write_guide_toctree()


def setup(app):
    app.connect("builder-inited", _generate)
