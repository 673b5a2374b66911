"""linbtf: data-driven linear models of material appearance (BTFs).

Implements den Brok, Weinmann and Klein, "Linear models for material BTFs and
possible applications" (MAM 2015). Start with :class:`Btf`, :mod:`linbtf.sampling`,
:mod:`linbtf.synth` and :func:`fit`.
"""

from . import basis, color, compare, io, linalg, sampling, synth
from .btf import Btf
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

__all__ = [
    "Btf",
    "Sampling",
    "LinearModel",
    "ChannelModel",
    "fit",
    "basis",
    "compare",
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
