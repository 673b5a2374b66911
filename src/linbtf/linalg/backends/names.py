"""The backends' names and which of them this machine has, without importing any backend.

Below :mod:`.select` (which makes the backends) and the package's ``__init__`` (which
re-exports these), so that neither imports the other.
"""

from __future__ import annotations

import importlib.util
import sys

__all__ = ["BACKENDS", "available", "torch_installed"]

#: The names ``backend=`` and ``--backend`` accept.
BACKENDS = ("auto", "numpy", "torch", "torch-cuda")


def torch_installed() -> bool:
    """Whether torch can be imported (without importing it)."""
    if "torch" in sys.modules:  # imported already, or blocked (None) as an environment without it
        return sys.modules["torch"] is not None
    return importlib.util.find_spec("torch") is not None


def available() -> list[str]:
    """The concrete backends usable here, in order of preference for ties.

    ``torch-cuda`` is listed only where torch is installed and sees a CUDA
    device (this imports torch; :func:`torch_installed` does not).
    """
    names = ["numpy"]
    if torch_installed():
        names.append("torch")
        from . import torch as _torch

        if _torch.cuda_available():
            names.append("torch-cuda")
    return names
