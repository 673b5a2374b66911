"""The package-wide contract of issue 18, checked on the source itself.

- No module imports another module's private (``_x``) names, and a private
  module (``linalg/backends/_base.py``, ``acquisition/_checks.py``) is used
  only inside its own package.
- Every deliberate error is a :class:`linbtf.LinbtfError`: no bare
  ``raise ValueError``/``TypeError`` in the library.
- Options are keyword-only after the data and the size in the public API of
  every public module (walked with pkgutil).

Each check is a scan of the source (``ast``), so it sees every module, not
only those a test imports; each has a negative control showing that it finds
a planted violation. Known sites that remain, in other engineers' modules,
are listed by file so that the list shrinks and never grows silently: a
listed site that is fixed fails the test too (remove it from the list).
"""

from __future__ import annotations

import ast
import importlib
import inspect
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "src" / "linbtf"


def _private(part: str) -> bool:
    return part.startswith("_") and not (part.startswith("__") and part.endswith("__"))


def _module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_module(root: Path, dotted: str) -> bool:
    rel = Path(*dotted.split(".")[1:])
    return (root / rel).with_suffix(".py").is_file() or (root / rel / "__init__.py").is_file()


def private_imports(source: str, path: Path, root: Path = ROOT) -> set[tuple[str, str]]:
    """(module, what) for each private name one module takes from another, and each private module used
    outside its package; ``what`` is the dotted name taken."""
    me = _module_name(path, root)
    pkg = me if path.name == "__init__.py" else me.rpartition(".")[0]
    found, modules = set(), {}
    tree = ast.parse(source)
    for node in ast.walk(tree):
        if not (isinstance(node, ast.ImportFrom) and node.level):
            continue
        base = pkg.split(".")
        base = base[: len(base) - (node.level - 1)]
        target = ".".join(base + ([node.module] if node.module else []))
        parts = target.split(".")
        for i, part in enumerate(parts):
            if _private(part):
                parent = ".".join(parts[:i])
                if not (me == parent or me.startswith(parent + ".")):
                    found.add((me, target))
                break
        for alias in node.names:
            full = f"{target}.{alias.name}"
            if _is_module(root, full):
                modules[alias.asname or alias.name] = full
                inside = me.startswith(target + ".")
                if _private(alias.name) and not inside:
                    found.add((me, full))
            elif _private(alias.name) and target != me:
                found.add((me, full))
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.Attribute)
            and isinstance(node.value, ast.Name)
            and node.value.id in modules
            and _private(node.attr)
        ):
            found.add((me, f"{modules[node.value.id]}.{node.attr}"))
    return found


def _scan(fn):
    out = set()
    for path in sorted(ROOT.rglob("*.py")):
        out |= {(str(path.relative_to(ROOT)), what) for what in fn(path.read_text("utf-8"), path)}
    return out


# Left in other engineers' modules (issue 18, item 2): none now; a new one fails the test.
KNOWN_PRIVATE_IMPORTS: set[tuple[str, str]] = set()


def test_private_import_scan_finds_planted_violations():
    """Negative control: the scan sees each kind of violation, and leaves legal imports alone."""
    here = ROOT / "io" / "npz.py"
    bad = "from ..linalg.kernels import _x\nfrom ..linalg import _priv_mod\nfrom . import store\nstore._y()\n"
    assert ("linbtf.io.npz", "linbtf.linalg.kernels._x") in private_imports(bad, here)
    assert ("linbtf.io.npz", "linbtf.io.store._y") in private_imports(bad, here)
    assert private_imports("from ..acquisition._checks import check_channel\n", here) == {
        ("linbtf.io.npz", "linbtf.acquisition._checks")
    }
    ok = "from .._atomic import atomic_write\nfrom ..version import __version__\nfrom . import store\nstore.x\n"
    assert private_imports(ok, here) == set()
    inside = ROOT / "cli" / "core.py"  # a package's own private module, used inside it
    assert private_imports("from . import _common\nfrom ._common import read_btf\n", inside) == set()


def test_no_module_imports_another_modules_private_names():
    found = {(f, what) for f, what in _scan(lambda s, p: {w for _, w in private_imports(s, p)})}
    assert found - KNOWN_PRIVATE_IMPORTS == set(), "new private imports across modules"
    assert KNOWN_PRIVATE_IMPORTS - found == set(), "fixed: remove these from KNOWN_PRIVATE_IMPORTS"


def bare_raises(source: str, path: Path) -> set[str]:
    """``raise ValueError(...)``/``raise TypeError(...)`` sites (by line) of built-in types, not LinbtfErrors."""
    out = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Raise) and node.exc is not None:
            exc = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
            if isinstance(exc, ast.Name) and exc.id in (
                "ValueError",
                "TypeError",
                "KeyError",
                "RuntimeError",
                "IndexError",
                "Exception",
            ):
                out.add(f"{exc.id}@{_function_of(source, node.lineno)}")
    return out


def _function_of(source: str, line: int) -> str:
    best = "<module>"
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.lineno <= line <= node.end_lineno:
            best = node.name
    return best


# Bare raises that are protocols, not refusals: Python's own contract for these hooks.
PROTOCOL_RAISES = {
    ("deprecation.py", "TypeError@renamed_keywords"),  # an unknown keyword is a TypeError, as Python says
    ("experiments/multiplex.py", "TypeError@_json_default"),  # json.dumps' default= hook protocol
}
# Left in other engineers' modules (issue 18, item 2); owners named in contract.STATUS.
KNOWN_BARE_RAISES: set[tuple[str, str]] = set()


def test_bare_raise_scan_finds_a_planted_one():
    assert bare_raises("def f(x):\n    raise ValueError('no')\n", ROOT / "x.py") == {"ValueError@f"}
    assert bare_raises("def f(x):\n    raise ShapeError('no')\n", ROOT / "x.py") == set()


def test_every_deliberate_error_is_a_linbtf_error():
    found = _scan(bare_raises)
    assert found - PROTOCOL_RAISES - KNOWN_BARE_RAISES == set(), "bare ValueError/TypeError: use a LinbtfError"
    assert KNOWN_BARE_RAISES - found == set(), "fixed: remove these from KNOWN_BARE_RAISES"


# Positional parameters with defaults that are the size (k, rank, sizes, top, block width) or a selection
# (a channel, rows and columns), which the rule keeps positional; every other option is keyword-only.
SIZE_OR_SELECTION = {
    "k",
    "rank",
    "side",
    "size",
    "sizes",
    "top",
    "turns",
    "columns",
    "channel",
    "rows",
    "cols",
    "offsets_deg",
}


def public_modules() -> list[str]:
    """Every public module of the package: walked, not listed, so that a new module is checked too."""
    import pkgutil

    import linbtf

    return sorted(
        m.name
        for m in pkgutil.walk_packages(linbtf.__path__, "linbtf.")
        if not any(_private(p) for p in m.name.split(".")) and not m.name.endswith(".__main__")
    )


API_MODULES = public_modules()
# Result records: every field is data (a constructor taking options is not a record).
RECORDS = {
    "Comparison",
    "Exported",
    "Capture",
    "Plan",
    "PatchModel",
    "Packed",
    "SvdInfo",
    "OutOfCoreInfo",
    "Choice",
    "Surface",
    "Captures",
    "Demultiplexed",
    "DemuxResult",
    "SparseReconstruction",
}
# Parameters with a default that are the data itself, not an option of it.
DATA_DEFAULTS = {
    "linbtf.rng": {"as_generator(rng)", "seed_of(rng)", "integer_seed(rng)"},  # the random state they coerce
    "linbtf.io.psm": {"data_root(root)"},  # the folder it resolves (None: $LINBTF_DATA)
    "linbtf.cli": {"main(argv)"},  # the command line (None: sys.argv)
    "linbtf.demo": {"run_demo(out)"},  # the output folder the demo writes
    "linbtf.view.browser": {"ViewerPage.evaluate(arg)"},  # Playwright's Page.evaluate(expression, arg)
    "linbtf.model": {
        "ChannelModel.relative_error(B)",  # the data to measure (None: the training data)
        "LinearModel.relative_error(btf)",
    },
    "linbtf.linalg.backends.select": {"get_backend(name)"},  # the backend looked up is the argument itself
    "linbtf.scale.source": {"memory_budget(memory)"},  # the budget it parses (None: from the machine)
    # The values that choose the smoother (none: sigma and lam given).
    "linbtf.render.angular": {"SmoothHemisphere.__init__(blocks)", "SmoothPairInterpolator.__init__(values)"},
}
# Left in other engineers' modules (issue 18, item 2): options still positional, by module.
KNOWN_POSITIONAL_OPTIONS: dict[str, set[str]] = {}


def positional_options(module) -> set[str]:
    out = set()
    for name, obj in vars(module).items():
        if _private(name) or getattr(obj, "__module__", None) != module.__name__ or name in RECORDS:
            continue
        funcs = (
            [(name, obj)]
            if inspect.isfunction(obj)
            else [
                (f"{name}.{m}", f)
                for m, f in vars(obj).items()
                if inspect.isfunction(f) and (not _private(m) or m == "__init__")
            ]
            if inspect.isclass(obj)
            else []
        )
        for qual, f in funcs:
            for p in inspect.signature(f).parameters.values():
                if p.kind is p.POSITIONAL_OR_KEYWORD and p.default is not p.empty and p.name not in SIZE_OR_SELECTION:
                    out.add(f"{qual}({p.name})")
    return out


def test_positional_option_scan_finds_a_planted_one():
    import types

    mod = types.ModuleType("planted")
    exec("def f(data, k=3, color='rgb'):\n    pass\ndef g(data, k=3, *, color='rgb'):\n    pass\n", mod.__dict__)
    assert positional_options(mod) == {"f(color)"}


def test_api_modules_are_walked():
    assert {
        "linbtf.basis",
        "linbtf.acquisition.multiplex.camera",
        "linbtf.scale.outofcore",
        "linbtf.render.scenes",
    } <= set(API_MODULES)
    assert not [m for m in API_MODULES if any(_private(p) for p in m.split("."))]


#: API modules that import an optional package at module level (the one place that needs it).
NEEDS_EXTRA = {"linbtf.linalg.backends.torch": "torch"}


@pytest.mark.parametrize("name", API_MODULES)
def test_public_options_are_keyword_only(name):
    if name in NEEDS_EXTRA:
        pytest.importorskip(NEEDS_EXTRA[name], reason=f"{name} imports {NEEDS_EXTRA[name]} (an optional extra)")
    found = positional_options(importlib.import_module(name)) - DATA_DEFAULTS.get(name, set())
    known = KNOWN_POSITIONAL_OPTIONS.get(name, set())
    assert found - known == set(), "options after the data and the size are keyword-only"
    assert known - found == set(), "fixed: remove these from KNOWN_POSITIONAL_OPTIONS"


def root_imports(source: str, path: Path) -> set[str]:
    """Imports of the package root (``from .. import x`` resolving to ``linbtf`` itself) of anything but a
    subpackage or module: the import that runs upward (the version lives in linbtf.version)."""
    me = _module_name(path, ROOT)
    pkg = me if path.name == "__init__.py" else me.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom) and node.level and not node.module:
            base = pkg.split(".")[: len(pkg.split(".")) - (node.level - 1)]
            if base == ["linbtf"] and me != "linbtf":
                out |= {a.name for a in node.names if not _is_module(ROOT, f"linbtf.{a.name}")}
    return out


def test_no_module_imports_the_package_root():
    assert root_imports("from .. import __version__\n", ROOT / "io" / "npz.py") == {"__version__"}  # control
    assert root_imports("from .. import color\nfrom ..version import __version__\n", ROOT / "io" / "npz.py") == set()
    found = _scan(root_imports)
    assert found == set()


def base_class_raises(source: str, path: Path) -> set[str]:
    """Functions that raise the base ``LinbtfError`` itself, where a subclass would say what kind of refusal."""
    out = set()
    for node in ast.walk(ast.parse(source)):
        if (
            isinstance(node, ast.Raise)
            and isinstance(node.exc, ast.Call)
            and isinstance(node.exc.func, ast.Name)
            and node.exc.func.id == "LinbtfError"
        ):
            out.add(_function_of(source, node.lineno))
    return out


# Files that still raise the base class (a subclass each: ArgumentError for option combinations,
# FormatError for files, ...): none now.
BASE_CLASS_FILES: set[str] = set()


def test_refusals_raise_a_subclass_of_linbtf_error():
    assert base_class_raises("def f():\n    raise LinbtfError('x')\n", ROOT / "x.py") == {"f"}  # control
    assert base_class_raises("def f():\n    raise ArgumentError('x')\n", ROOT / "x.py") == set()
    files = {f for f, _ in _scan(base_class_raises)}
    assert files - BASE_CLASS_FILES == set(), "raise a LinbtfError subclass (ArgumentError, FormatError, ...)"
    assert BASE_CLASS_FILES - files == set(), "fixed: remove these from BASE_CLASS_FILES"


# -- layers: imports only downward (docs/architecture.md, docs/import_graph.py) -------------------------


def _import_graph_module():
    import importlib.util

    path = Path(__file__).resolve().parents[1] / "docs" / "import_graph.py"
    spec = importlib.util.spec_from_file_location("linbtf_import_graph", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_layers_only_downward_and_no_circles():
    ig = _import_graph_module()
    g = ig.graph(ROOT)
    assert ig.upward_arrows(g) == [], "an import into a higher layer (docs/architecture.md, 'Layers')"
    circles = set(ig.unit_cycles(g))
    assert circles - ig.KNOWN_CIRCLES == set(), "modules that import each other"
    assert ig.KNOWN_CIRCLES - circles == set(), "fixed: remove these from KNOWN_CIRCLES in docs/import_graph.py"


def test_layer_check_finds_a_planted_upward_import_and_circle(tmp_path):
    """Negative control: a copy of the source with io importing workflows (the 0.1 arrow) and a circle."""
    import shutil

    ig = _import_graph_module()
    src = tmp_path / "linbtf"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns("__pycache__", "web"))
    files = src / "io" / "files.py"
    files.write_text(files.read_text() + "\n\ndef _planted():\n    from ..workflows.comparison import compare\n")
    kernels = src / "linalg" / "kernels.py"
    kernels.write_text(kernels.read_text() + "\n\ndef _planted():\n    from .metrics import psnr\n")
    g = ig.graph(src)
    assert ("linbtf.io.files", "linbtf.workflows.comparison") in ig.upward_arrows(g)
    assert ("linbtf.linalg.kernels", "linbtf.linalg.metrics") in ig.unit_cycles(g)
    # and a module in no layer is refused rather than passed
    (src / "newthing.py").write_text("from . import btf\n")
    with pytest.raises(KeyError, match="in no layer"):
        ig.upward_arrows(ig.graph(src))
