"""The installed package: its files, its CLI without the optional extras, and the extras' install hints.

.ci/run runs the suite twice against the built wheel, never against src/: once with every extra
(LINBTF_TEST_INSTALLED=1) and once with the wheel alone (LINBTF_TEST_INSTALLED=1 LINBTF_TEST_CORE_ONLY=1).
Those variables turn on the checks that only mean something there; elsewhere those checks skip, saying so.
"""

from __future__ import annotations

import filecmp
import importlib.util
import inspect
import json
import os
import re
import shutil
import subprocess
import sys
from importlib import metadata, resources
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import linbtf

SOURCE = Path(__file__).resolve().parents[1] / "src" / "linbtf"
INSTALLED = Path(linbtf.__file__).resolve().parent
FROM_CHECKOUT = INSTALLED == SOURCE
WANT_INSTALLED = os.environ.get("LINBTF_TEST_INSTALLED") == "1"
CORE_ONLY = os.environ.get("LINBTF_TEST_CORE_ONLY") == "1"

#: Import name of each optional package -> the extra that brings it (pyproject.toml).
OPTIONAL = {
    "torch": "torch",
    "dask": "dask",
    "distributed": "dask",
    "mitsuba": "mitsuba",
    "drjit": "mitsuba",
    "playwright": "view",
    "cv2": "photos",
    "OpenEXR": "hdr",
}


def _absent(module: str) -> bool:
    return importlib.util.find_spec(module) is None


def _package_files(root: Path) -> set[str]:
    """Every file of a package tree, relative and POSIX-style, without bytecode caches."""
    return {
        p.relative_to(root).as_posix()
        for p in root.rglob("*")
        if p.is_file() and "__pycache__" not in p.parts and p.suffix != ".pyc"
    }


def missing_or_changed(source: Path, installed: Path) -> list[str]:
    """Files of the source tree that the installed tree lacks or holds with other bytes."""
    have = _package_files(installed)
    return sorted(
        f for f in _package_files(source) if f not in have or not filecmp.cmp(source / f, installed / f, shallow=False)
    )


# -- the installed files --------------------------------------------------------------------------------
def test_imported_from_the_installed_wheel():
    if not WANT_INSTALLED:
        pytest.skip("runs in .ci/run against the installed wheel (LINBTF_TEST_INSTALLED=1)")
    assert not FROM_CHECKOUT, f"linbtf imported from the checkout ({INSTALLED}), not from the installed wheel"
    direct = metadata.distribution("linbtf").read_text("direct_url.json")
    assert direct is not None, "linbtf is not installed by pip"
    assert not json.loads(direct).get("dir_info", {}).get("editable", False), "linbtf is an editable install"


def test_installed_package_holds_every_source_file():
    """Modules and package data (the viewer's web files, py.typed) alike: byte for byte what src/ holds."""
    if FROM_CHECKOUT:
        pytest.skip("linbtf is imported from the checkout (editable or PYTHONPATH): nothing installed to compare")
    if not SOURCE.is_dir():
        pytest.skip(f"no source tree beside the tests ({SOURCE})")
    assert missing_or_changed(SOURCE, INSTALLED) == []


def test_missing_or_changed_catches_a_package_without_its_data(tmp_path):
    """Negative control: a copy of the package less a web file and py.typed, one module altered."""
    copy = tmp_path / "linbtf"
    shutil.copytree(INSTALLED, copy, ignore=shutil.ignore_patterns("__pycache__"))
    (copy / "view" / "web" / "main.js").unlink()
    (copy / "py.typed").unlink()
    with open(copy / "version.py", "a") as fh:
        fh.write("# changed\n")
    assert missing_or_changed(INSTALLED, copy) == ["py.typed", "version.py", "view/web/main.js"]
    assert missing_or_changed(INSTALLED, INSTALLED) == []


def test_viewer_web_files_reachable_as_resources():
    """index.html and every module it imports, followed through the JS imports, as the viewer reads them."""
    web = resources.files("linbtf.view") / "web"
    assert (resources.files("linbtf") / "py.typed").is_file()
    todo, seen = ["index.html"], set()
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        entry = web / name
        assert entry.is_file(), f"the viewer's {name} is not in the installed package"
        todo += re.findall(r"""["']linbtf-viewer/([\w.-]+)["']""", entry.read_text(encoding="utf-8"))
    from linbtf.view.page import MODULES

    assert set(MODULES) <= seen, "page.MODULES names a module no import reaches"
    assert {"index.html", "main.js", "renderer.js"} <= seen


# -- the core-only environment ----------------------------------------------------------------------------
def test_core_only_leg_has_no_optional_package():
    if not CORE_ONLY:
        pytest.skip("runs in .ci/run's core-only leg (LINBTF_TEST_CORE_ONLY=1)")
    present = sorted(m for m in OPTIONAL if not _absent(m))
    assert present == [], f"the core-only environment has optional packages: {present}"


def _cli() -> list[str]:
    """The installed console script where there is one (the wheel's entry point), else ``python -m``."""
    script = Path(sys.executable).with_name("linbtf")
    if WANT_INSTALLED:
        assert script.is_file(), f"the wheel installed no `linbtf` script beside {sys.executable}"
    return [str(script)] if script.is_file() else [sys.executable, "-m", "linbtf.cli"]


def _run(*args, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([*_cli(), *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=300)


def _ok(*args, cwd: Path) -> dict:
    r = _run(*args, "--json", cwd=cwd)
    assert r.returncode == 0, f"linbtf {' '.join(map(str, args))}: {r.stderr}"
    return json.loads(r.stdout)


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    """Two synthetic materials and a model of the first, made by the CLI itself."""
    d = tmp_path_factory.mktemp("cli")
    for name, kind in (("a.npz", "wood"), ("b.npz", "fabric")):
        _ok("synth", kind, "--size", 12, "--sampling", "ubo2003", "--seed", 3, "-o", name, "-q", cwd=d)
    _ok("fit", "a.npz", "--rank", 8, "-o", "m.npz", "-q", cwd=d)
    return d


def test_cli_synth_fit_view_export_compare(workdir):
    """The five everyday verbs, run by the installed script; in the core-only leg, with no extra at all."""
    a = linbtf.io.read(workdir / "a.npz")
    assert (a.n, a.shape) == (81 * 81, (12, 12))
    model = linbtf.io.read(workdir / "m.npz")
    assert all(cm.rank == 8 for cm in model.channels.values())

    _ok("view", "m.npz", "--out", "viewer", "-q", cwd=workdir)
    page = (workdir / "viewer" / "index.html").read_text(encoding="utf-8")
    assert "linbtf-viewer/main.js" in page  # the import map inlines the packaged modules

    _ok("export", "m.npz", "-o", "t.png", "--light", 0, "--view", 0, "-q", cwd=workdir)
    with Image.open(workdir / "t.png") as im:
        assert im.size == (12, 12) and im.mode == "RGB"

    # The model against its own BTF beats an unrelated material against it (negative control): the
    # comparison measures something.
    own = _ok("compare", "a.npz", "m.npz", "-q", cwd=workdir)
    other = _ok("compare", "a.npz", "b.npz", "-q", cwd=workdir)
    assert 0 < own["relative_error"]["RGB"] < 0.5 < other["relative_error"]["RGB"]


#: Per optional package: a command that needs it, run in the work folder (a.npz, m.npz, and a.zarr made
#: for the dask case).
HINTS = [
    ("torch", ["fit", "a.npz", "--rank", "2", "--backend", "torch", "-q"]),
    ("distributed", ["fit", "a.zarr", "--rank", "2", "--workers", "2", "-q"]),
    ("mitsuba", ["render", "m.npz", "-o", "r.png", "-q"]),
    ("OpenEXR", ["export", "m.npz", "-o", "t.exr", "--format", "exr", "-q"]),
]


@pytest.mark.parametrize(("module", "args"), HINTS, ids=[m for m, _ in HINTS])
def test_cli_names_the_extra_it_needs(workdir, module, args):
    """Without the package: exit 2, one line on stderr naming the extra to install, no traceback."""
    if not _absent(module):
        pytest.skip(f"{module} is installed: its missing-extra message shows in the core-only leg")
    extra = OPTIONAL[module]
    if "a.zarr" in args and not (workdir / "a.zarr").exists():
        _ok("convert", "a.npz", "a.zarr", "-q", cwd=workdir)
    r = _run(*args, cwd=workdir)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert f"pip install 'linbtf[{extra}]'" in lines[0]


def test_browser_driver_names_its_extra():
    if not _absent("playwright"):
        pytest.skip("playwright is installed: its missing-extra message shows in the core-only leg")
    from linbtf.errors import MissingDependencyError
    from linbtf.view.browser import launch

    with pytest.raises(MissingDependencyError, match=re.escape("pip install 'linbtf[view]'")), launch():
        pass


def test_16bit_png_names_its_extra(tmp_path):
    if not _absent("cv2"):
        pytest.skip("OpenCV is installed: its missing-extra message shows in the core-only leg")
    path = tmp_path / "deep.png"
    Image.fromarray(np.full((4, 4), 40000, dtype=np.uint16)).save(path)
    with pytest.raises(linbtf.errors.FormatError, match=re.escape("pip install 'linbtf[photos]'")):
        linbtf.io.images.read_image(path)


# -- the typed public API ---------------------------------------------------------------------------------
def _unannotated(obj) -> list[str]:
    """Parameters and return of a function (or a class's public methods) that carry no annotation."""
    if inspect.isclass(obj):
        out = []
        for name, member in vars(obj).items():
            if isinstance(member, (staticmethod, classmethod)):
                member = member.__func__
            elif isinstance(member, property):
                member = member.fget
            if (name.startswith("_") and name != "__init__") or not inspect.isfunction(member):
                continue
            out += [f"{name}.{p}" for p in _unannotated(member)]
        return out
    sig = inspect.signature(obj)
    out = [
        p.name
        for p in sig.parameters.values()
        if p.annotation is inspect.Parameter.empty and p.name not in ("self", "cls")
    ]
    if sig.return_annotation is inspect.Signature.empty and obj.__name__ != "__init__":
        out.append("return")
    return out


def test_top_level_api_fully_annotated():
    """What py.typed promises first: every callable of ``linbtf.__all__`` annotated throughout."""
    gaps = {
        name: g
        for name in linbtf.__all__
        if callable(obj := getattr(linbtf, name)) and not inspect.ismodule(obj) and (g := _unannotated(obj))
    }
    assert gaps == {}


def test_unannotated_catches_a_missing_annotation():
    """Negative control for the check above."""

    def half(x: float, y) -> float:
        return x / 2

    class Thing:
        def ok(self) -> None: ...

        def bad(self, z: int): ...

        @property
        def size(self): ...

        @staticmethod
        def make(n) -> Thing: ...

    assert _unannotated(half) == ["y"]
    assert _unannotated(Thing) == ["bad.return", "size.return", "make.n"]
