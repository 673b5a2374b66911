"""The Bonn BTF file format (UBO2014 ``.btf``): lazy reading of DFMF/FMF, DFMF writing.

Layout: ``../shared/docs/ubo2014-format.md`` (sections cited as "format note,
section N"). A file holds an already factorised BTF: per channel (DFMF) or for
all channels at once (FMF) a matrix ``B = U @ SxV.T`` with U of shape (R, k)
and SxV of shape (Q, k), R = nL x nV angle pairs (light fastest), Q = W x H
texels (x fastest): the order of :class:`linbtf.btf.Btf`.

Reading is lazy. :func:`open_btf` parses the header and records where every
factor lies, checking every count against the bytes left in the file before
anything is allocated; nothing of the factors is read. The handle then reads
the factors of one channel (:meth:`UboFile.factors`), decodes one texture, one
ABRDF, a crop, or the whole BTF block by block, or gives the factors as a
:class:`linbtf.model.LinearModel` without expanding them.

Colour models (format note, section 7): the stored channels of ids 0 (RGB),
1 (YUV) and 11 (log Y, U/Y, V/Y) are linbtf's ``rgb``, ``yuv`` and
``ubo2014`` models and stay as stored by default; every other id (3 PCA,
4 YCoCg, 9, 10, 12) is decoded to linear RGB
(:func:`linbtf.color.decode_ubo_rgb`). HDR values are never clamped.

:func:`write_dfmf` writes any :class:`~linbtf.model.LinearModel` as DFMF in half
or single precision, atomically.

The modules, along the format's seams:

- :mod:`.layout`: signatures, scalar sizes, colour model ids, block sizes;
- :mod:`.header`: :func:`open_btf`, the header parser, one function a section;
- :mod:`.handle`: :class:`UboFile`, the header fields and the factor reads;
- :mod:`.decode`: the decoding methods of the handle (textures, ABRDFs, crops,
  blocks, ``to_btf``, ``to_model``);
- :mod:`.writer`: :func:`write_dfmf`.

References
----------
.. [1] docs/ubo2014-format.md (the layout, the colour models, what a careful
   reader checks).
.. [2] den Brok, Weinmann, Klein, "Linear models for material BTFs and possible
   applications", MAM 2015 (the per-channel factorisation, section 3.1).
"""

from __future__ import annotations

from ...deprecation import warn_renamed
from . import decode, handle, header, layout, writer  # noqa: F401 - submodules as attributes
from .handle import UboFile
from .header import CACHE_BYTES, open_btf, read_btf, read_model
from .layout import BLOCK_COLUMNS, COLOR_MODEL_IDS, SIGNATURES, is_ubo
from .writer import write_dfmf

__all__ = [
    "open_btf",
    "read_btf",
    "read_model",
    "write_dfmf",
    "is_ubo",
    "UboFile",
    "SIGNATURES",
    "COLOR_MODEL_IDS",
    "BLOCK_COLUMNS",
    "CACHE_BYTES",
]


def __getattr__(name: str):
    # The .btf colour decoding moved beside the other colour transforms; its old name keeps working.
    if name == "decode_rgb":
        from ...color import decode_ubo_rgb

        warn_renamed("linbtf.io.ubo.decode_rgb", "linbtf.color.decode_ubo_rgb", stacklevel=3)
        return decode_ubo_rgb
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
