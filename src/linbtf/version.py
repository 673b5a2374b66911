"""The linbtf version, in a module that imports nothing of linbtf.

Every layer that records the version (the ``.npz`` and ``.btf`` writers, the
CLI's ``--version``, the demo's report) imports it from here, so that no
module below the package root imports the root. This is the one place the
version is written: ``pyproject.toml`` reads it from here
(``[tool.setuptools.dynamic]``), so the installed distribution's metadata,
``linbtf.__version__`` and ``linbtf --version`` always agree.
"""

from __future__ import annotations

__all__ = ["__version__"]

__version__: str = "0.3.0"
