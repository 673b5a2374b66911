"""The fixed facts of the UBO2014 ``.btf`` layout that reader and writer share.

Signatures (format note, section 1), the scalar sizes of a factorisation
(section 5), the colour model ids linbtf maps onto its own models
(section 7), the marker linbtf writes in the XML field, and the block sizes
that bound the memory of reading and writing. :class:`Factor` records where
one factorisation lies in a file.

References
----------
.. [1] docs/ubo2014-format.md.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass

import numpy as np

from ...color import UBO_COLOR_MODEL_IDS

__all__ = [
    "SIGNATURES",
    "MAX_SIGNATURE",
    "COLOR_MODEL_IDS",
    "LINBTF_MODEL_OF_ID",
    "ID_OF_LINBTF_MODEL",
    "SCALARS",
    "META_VERSION",
    "BLOCK_COLUMNS",
    "CHUNK_VALUES",
    "F32_MAX",
    "XML_MODEL",
    "Factor",
    "signature",
    "is_ubo",
]

#: Signatures, longest first (format note, section 1): name, rotations block, extended FMF header.
SIGNATURES: dict[bytes, tuple[str, bool, bool]] = {
    b"!DFMF08FCR": ("dfmf", True, False),
    b"!FMF12FCER": ("fmf", True, True),
    b"!BDIF06R2!": ("bdif", True, False),
    b"!FMF06FCR": ("fmf", True, False),
    b"!PVF06FCR": ("pvf", True, False),
    b"!FMF06FC": ("fmf", False, False),
    b"!PVF06FC": ("pvf", False, False),
}
MAX_SIGNATURE = max(len(s) for s in SIGNATURES)

#: Colour model ids of the format (section 7) and their names (the one table: linbtf.color's).
COLOR_MODEL_IDS = UBO_COLOR_MODEL_IDS
#: Ids whose stored channels are one of linbtf's colour models.
LINBTF_MODEL_OF_ID = {0: "rgb", 1: "yuv", 11: "ubo2014"}
ID_OF_LINBTF_MODEL = {v: k for k, v in LINBTF_MODEL_OF_ID.items()}
#: Scalar size in bytes -> dtype of the stored factors (section 5).
SCALARS = {2: np.dtype("<f2"), 4: np.dtype("<f4"), 8: np.dtype("<f8")}
#: The meta block version linbtf writes and the highest it reads (section 2).
META_VERSION = 4
#: Columns per block when a whole BTF is decoded (a few MB per channel at n = 22,801).
BLOCK_COLUMNS = 4096
#: A factor element count above this is read (and written) in row blocks, to bound the float32 copy.
CHUNK_VALUES = 1 << 20
F32_MAX = float(np.finfo(np.float32).max)
#: What linbtf writes in the meta block's XML field: its colour model of the stored channels.
XML_MODEL = re.compile(r"<linbtf\b[^>]*\bcolor_model=\"([^\"]*)\"")
#: The whole element linbtf writes there (attributes quoted, so no raw '>' inside).
XML_ELEMENT = re.compile(r"<linbtf\b[^>]*/>")
#: Metadata too large for the XML field (per-pixel arrays); the rest travels (sampling name, kind, provenance).
XML_META_SKIP = ("saturated", "mask")


def linbtf_fields(xml_text: str) -> dict:
    """What linbtf stored in a DFMF file's XML field: name, colour model, channels, sampling name, meta.

    Returns an empty dict for files linbtf did not write (or whose field does
    not parse): their provenance is then the file alone.
    """
    import json
    import xml.etree.ElementTree as ET

    found = XML_ELEMENT.search(xml_text or "")
    if not found:
        return {}
    try:
        attrs = dict(ET.fromstring(found.group(0)).attrib)
    except ET.ParseError:
        return {}
    if "meta" in attrs:
        try:
            meta = json.loads(attrs["meta"])
            attrs["meta"] = meta if isinstance(meta, dict) else {}
        except json.JSONDecodeError:
            attrs["meta"] = {}
    return attrs


@dataclass
class Factor:
    """Where one factorisation lies in the file (offsets of S, U, SxV) and its sizes.

    Attributes
    ----------
    scalar : int
        Bytes per value (a key of :data:`SCALARS`).
    k : int
        Components.
    rows, cols : int
        R (angle pairs, times C for FMF) and Q (texels).
    offset : int
        File offset of S; U and SxV follow (section 5).
    """

    scalar: int
    k: int
    rows: int
    cols: int
    offset: int

    @property
    def dtype(self) -> np.dtype:
        return SCALARS[self.scalar]

    @property
    def nbytes(self) -> int:
        return (self.k + self.rows * self.k + self.cols * self.k) * self.scalar

    @property
    def u_offset(self) -> int:
        return self.offset + self.k * self.scalar

    @property
    def v_offset(self) -> int:
        return self.u_offset + self.rows * self.k * self.scalar


def signature(head: bytes) -> bytes | None:
    """The signature ``head`` starts with (the longest that matches), or None."""
    for sig in sorted(SIGNATURES, key=len, reverse=True):
        if head.startswith(sig):
            return sig
    return None


def is_ubo(path: str | os.PathLike) -> bool:
    """Whether the file starts with a UBO BTF signature."""
    try:
        with open(path, "rb") as fh:
            return signature(fh.read(MAX_SIGNATURE)) is not None
    except (OSError, IsADirectoryError):
        return False
