"""The installed linbtf version, in a module that imports nothing of linbtf.

Every layer that records the version (the ``.npz`` and ``.btf`` writers, the
CLI's ``--version``, the demo's report) imports it from here, so that no
module below the package root imports the root. The one source is
``pyproject.toml``, read through the installed distribution's metadata.
"""

from __future__ import annotations

from importlib import metadata

__all__ = ["__version__"]

try:
    __version__: str = metadata.version("linbtf")
except metadata.PackageNotFoundError:  # a source tree on sys.path that was never installed
    __version__ = "0+unknown"
