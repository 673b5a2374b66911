"""linbtf: data-driven linear models of material appearance (BTFs).

Implements den Brok, Weinmann and Klein, "Linear models for material BTFs and
possible applications" (MAM 2015). Start with :class:`Btf`, :mod:`linbtf.sampling`,
:mod:`linbtf.synth` and :func:`fit`.
"""

from . import basis, color, io, linalg, sampling, similarity, synth
from .btf import Btf

# Coefficient-space comparison of materials was linbtf.compare until 0.2.0; linbtf.workflows.compare compares
# files. One name per thing: the old module path imports linbtf.similarity, with a DeprecationWarning.
from .deprecation import moved_modules as _moved_modules
from .errors import (
    ColorError,
    DtypeError,
    FormatError,
    LinbtfError,
    MissingSpectrumError,
    NonFiniteError,
    SamplingError,
    ShapeError,
)
from .model import ChannelModel, LinearModel, fit
from .sampling import Sampling
from .version import __version__

_moved_modules({"linbtf.compare": "linbtf.similarity"})


def __getattr__(name: str) -> object:
    if name == "compare":
        import importlib

        return importlib.import_module("linbtf.compare")  # warns, names linbtf.similarity
    raise AttributeError(f"module 'linbtf' has no attribute {name!r}")


__all__ = [
    "Btf",
    "Sampling",
    "LinearModel",
    "ChannelModel",
    "fit",
    "basis",
    "similarity",
    "io",
    "color",
    "linalg",
    "sampling",
    "synth",
    "LinbtfError",
    "ShapeError",
    "ColorError",
    "SamplingError",
    "FormatError",
    "NonFiniteError",
    "DtypeError",
    "MissingSpectrumError",
    "__version__",
]
