"""The import graph of linbtf by layer: the check behind ``docs/architecture.md`` and its picture.

Every ``import`` in ``src/linbtf`` counts, at module level or inside a function (an import deferred to a
function is still an arrow). Each module belongs to a *unit* (a top-level module or a subpackage, e.g.
``linbtf.io`` or ``linbtf.acquisition.sparse``) and each unit to a layer of :data:`LAYERS`; a module may
import its own layer and the layers below, never one above.

Run from the repository root::

    python docs/import_graph.py                 # checks the layers, prints the arrows that break them
    python docs/import_graph.py --svg docs/import-graph.svg [--src other/src]

tests/test_contract.py runs :func:`upward_arrows` on the source (and on a planted upward import, the
negative control).
"""

from __future__ import annotations

import argparse
import ast
import sys
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "src" / "linbtf"

#: The layers, bottom first: each unit may import its own layer and those below. Units not named here
#: (a new top-level module) are errors, so that each new module is placed on purpose. ``linbtf.compare`` is
#: the 0.1 name of ``linbtf.similarity`` (kept to draw the graph of 0.1).
LAYERS: list[tuple[str, tuple[str, ...]]] = [
    ("foundations", ("linbtf.errors", "linbtf.version", "linbtf.deprecation", "linbtf.rng", "linbtf._atomic")),
    ("data model", ("linbtf.sampling", "linbtf.color", "linbtf.btf")),
    ("numerics", ("linbtf.linalg",)),
    ("models", ("linbtf.model", "linbtf.basis")),
    ("capabilities", ("linbtf.similarity", "linbtf.compare", "linbtf.acquisition", "linbtf.acquisition.sparse",
                      "linbtf.acquisition.multiplex")),
    ("files", ("linbtf.io",)),
    ("synthetic data", ("linbtf.synth",)),
    ("scale", ("linbtf.scale",)),
    ("rendering and figures", ("linbtf.render", "linbtf.report")),
    ("workflows", ("linbtf.workflows", "linbtf.view")),
    ("experiments", ("linbtf.experiments", "linbtf.demo")),
    ("command line", ("linbtf.cli",)),
    ("package", ("linbtf",)),
]


def module_name(path: Path, root: Path = ROOT) -> str:
    rel = path.relative_to(root.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def unit_of(module: str) -> str:
    """The unit a module belongs to: the longest unit of :data:`LAYERS` that contains it."""
    units = [u for _, us in LAYERS for u in us]
    # the package unit is linbtf/__init__.py alone: every other module must be placed
    best = max((u for u in units if module == u or (u != "linbtf" and module.startswith(u + "."))), key=len,
               default=None)
    if best is None:
        raise KeyError(f"{module}: in no layer of docs/import_graph.py LAYERS")
    return best


def layer_of(module: str) -> int:
    unit = unit_of(module)
    return next(i for i, (_, us) in enumerate(LAYERS) if unit in us)


def imports_of(source: str, module: str, is_package: bool) -> set[str]:
    """The linbtf modules (or packages) ``module`` imports, anywhere in ``source``."""
    package = module if is_package else module.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name == "linbtf" or a.name.startswith("linbtf.")}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if not (target == "linbtf" or target.startswith("linbtf.")):
                continue
            # ``from . import io`` imports the submodule; ``from .x import name`` the module x (resolved by
            # :func:`graph`, which knows which names are modules)
            out |= {f"{target}.{a.name}" for a in node.names}
    return out


def graph(root: Path = ROOT) -> dict[str, set[str]]:
    """module -> the linbtf modules it imports (names that are not modules resolved to their module)."""
    files = {module_name(p, root): p for p in root.rglob("*.py")}
    known = set(files)
    out = {}
    for mod, path in files.items():
        targets = set()
        for t in imports_of(path.read_text(encoding="utf-8"), mod, path.name == "__init__.py"):
            while t not in known and "." in t:
                t = t.rpartition(".")[0]  # ``X.name`` where name is no module: the module X
            if t in known and t != mod:
                targets.add(t)
        out[mod] = targets
    return out


def upward_arrows(g: dict[str, set[str]]) -> list[tuple[str, str]]:
    """(importer, imported) where the imported module lies in a higher layer than the importer.

    A package's ``__init__`` may import its own submodules (it gathers them), whatever their layer is not
    consulted: they are the same unit.
    """
    bad = []
    for mod, targets in g.items():
        for t in targets:
            if layer_of(t) > layer_of(mod):
                bad.append((mod, t))
    return sorted(bad)


#: Circles left, each in another engineer's files at the time of writing; tests/test_contract.py fails
#: when one is fixed (so that it is removed here) or a new one appears.
KNOWN_CIRCLES: set[tuple[str, str]] = set()  # none left: a new circle fails the check


def unit_cycles(g: dict[str, set[str]]) -> list[tuple[str, str]]:
    """Pairs of modules that import each other (directly), a circle the layers forbid inside a unit too."""
    return sorted({tuple(sorted((a, b))) for a, ts in g.items() for b in ts if a in g.get(b, set())})


def unit_graph(g: dict[str, set[str]]) -> dict[tuple[str, str], int]:
    edges: dict[tuple[str, str], int] = defaultdict(int)
    for mod, targets in g.items():
        for t in targets:
            a, b = unit_of(mod), unit_of(t)
            if a != b:
                edges[(a, b)] += 1
    return dict(edges)


def draw(g: dict[str, set[str]], path: Path, *, title: str) -> None:
    """The units as boxes in their layer's row (bottom: foundations), arrows importer -> imported;
    an upward arrow in red."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    edges = unit_graph(g)
    rows = [(name, [u for u in units if any(unit_of(m) == u for m in g)]) for name, units in LAYERS]
    pos = {}
    for y, (_, units) in enumerate(rows):
        for x, u in enumerate(units):
            pos[u] = ((x + 1) / (len(units) + 1), y)
    fig, ax = plt.subplots(figsize=(11, 9))
    for (a, b), n in sorted(edges.items()):
        (x0, y0), (x1, y1) = pos[a], pos[b]
        up = layer_of(b) > layer_of(a)
        ax.annotate("", xy=(x1, y1), xytext=(x0, y0),
                    arrowprops={"arrowstyle": "-|>", "color": "#c0392b" if up else "#7f8c8d",
                                "lw": 1.6 if up else 0.5, "alpha": 1.0 if up else 0.45,
                                "shrinkA": 12, "shrinkB": 12, "connectionstyle": "arc3,rad=0.08"})
    for u, (x, y) in pos.items():
        ax.text(x, y, u.replace("linbtf.", "") if u != "linbtf" else "linbtf (package)", ha="center",
                va="center", fontsize=8.5, bbox={"boxstyle": "round,pad=0.3", "fc": "#eaf2f8", "ec": "#2e86c1"})
    for y, (name, _) in enumerate(rows):
        ax.text(-0.02, y, name, ha="right", va="center", fontsize=8, color="#555555")
    ups = upward_arrows(g)
    cycles = unit_cycles(g)
    ax.set_title(f"{title}\n{len(ups)} upward imports (red), {len(cycles)} pairs of modules importing each "
                 "other; grey: imports downward", fontsize=10)
    ax.set_xlim(-0.25, 1.02)
    ax.set_ylim(-0.6, len(rows) - 0.4)
    ax.set_axis_off()
    fig.tight_layout()
    fig.savefig(path, format=path.suffix.lstrip(".") or "svg", metadata={"Date": None} if path.suffix == ".svg" else None)
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--src", type=Path, default=ROOT.parent, help="the src folder holding linbtf (default: this checkout's)")
    p.add_argument("--svg", type=Path, help="draw the unit graph into this file (.svg or .png)")
    p.add_argument("--title", default="linbtf: imports between units, by layer", help="the picture's title")
    args = p.parse_args(argv)
    g = graph(args.src / "linbtf")
    ups, cycles = upward_arrows(g), unit_cycles(g)
    cycles = [c for c in cycles if c not in KNOWN_CIRCLES]
    for a, b in ups:
        print(f"upward: {a} -> {b} ({LAYERS[layer_of(a)][0]} imports {LAYERS[layer_of(b)][0]})")
    for a, b in cycles:
        print(f"circle: {a} <-> {b}")
    if args.svg:
        draw(g, args.svg, title=args.title)
        print(f"wrote {args.svg}")
    print(f"{len(g)} modules, {sum(map(len, g.values()))} imports; {len(ups)} upward, {len(cycles)} circles")
    return 1 if ups or cycles else 0


if __name__ == "__main__":
    sys.exit(main())
