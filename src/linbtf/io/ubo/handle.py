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
4 YCoCg, 9, 10, 12) is decoded to linear RGB. HDR values are never clamped.

:func:`write_dfmf` writes any :class:`~linbtf.model.LinearModel` as DFMF in half
or single precision, atomically.

References
----------
.. [1] docs/ubo2014-format.md (the layout, the colour models, what a careful
   reader checks).
.. [2] den Brok, Weinmann, Klein, "Linear models for material BTFs and possible
   applications", MAM 2015 (the per-channel factorisation, section 3.1).
"""

from __future__ import annotations

import math
import os
import re
import struct
import xml.sax.saxutils
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import color
from .._atomic import atomic_write
from ..btf import Btf
from ..errors import FormatError, LinbtfError, ShapeError
from ..model import ChannelModel, LinearModel
from ..sampling import Sampling, cartesian_to_spherical, spherical_to_cartesian

__all__ = ["open_btf", "read_btf", "read_model", "write_dfmf", "is_ubo", "UboFile", "SIGNATURES",
           "COLOR_MODEL_IDS", "decode_rgb"]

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
_MAX_SIG = max(len(s) for s in SIGNATURES)

#: Colour model ids of the format (section 7) and their names.
COLOR_MODEL_IDS = {0: "RGB", 1: "YUV", 3: "PCA", 4: "YCoCg", 9: "logY,U,V", 10: "logY,logU,logV",
                   11: "logY,U/Y,V/Y", 12: "logRGB"}
#: Ids whose stored channels are one of linbtf's colour models.
_LINBTF_MODEL = {0: "rgb", 1: "yuv", 11: "ubo2014"}
_ID_OF_MODEL = {v: k for k, v in _LINBTF_MODEL.items()}
_YCOCG_TO_RGB = np.array([[1.0, 1.0, -1.0], [1.0, 0.0, 1.0], [1.0, -1.0, -1.0]])
_SCALARS = {2: np.dtype("<f2"), 4: np.dtype("<f4"), 8: np.dtype("<f8")}
_META_VERSION = 4
#: Columns per block when a whole BTF is decoded (a few MB per channel at n = 22,801).
BLOCK_COLUMNS = 4096
#: A factor element count above this is read in row blocks, to bound the float32 copy.
_CHUNK_VALUES = 1 << 20
_F32_MAX = float(np.finfo(np.float32).max)


# -- low-level reading -----------------------------------------------------------------------------

class _Cursor:
    """Sequential little-endian reads that check every size against the bytes left in the file."""

    def __init__(self, fh, path: Path, size: int):
        self.fh, self.path, self.size, self.pos = fh, path, size, 0

    @property
    def left(self) -> int:
        return self.size - self.pos

    def need(self, nbytes: int, what: str) -> None:
        if nbytes > self.left:
            raise FormatError(f"{self.path}: {what} needs {nbytes:,} bytes at offset {self.pos:,} but only "
                              f"{self.left:,} are left (truncated file, or a count that claims too much)")

    def read(self, nbytes: int, what: str) -> bytes:
        self.need(nbytes, what)
        raw = self.fh.read(nbytes)
        if len(raw) != nbytes:
            raise FormatError(f"{self.path}: {what}: short read at offset {self.pos:,}")
        self.pos += nbytes
        return raw

    def skip(self, nbytes: int, what: str) -> int:
        """Skip ``nbytes`` (checked); the offset where they start."""
        self.need(nbytes, what)
        start = self.pos
        self.pos += nbytes
        self.fh.seek(self.pos)
        return start

    def unpack(self, fmt: str, what: str):
        return struct.unpack("<" + fmt, self.read(struct.calcsize("<" + fmt), what))

    def u8(self, what):
        return self.unpack("B", what)[0]

    def u32(self, what):
        return self.unpack("I", what)[0]

    def i32(self, what):
        return self.unpack("i", what)[0]

    def f32(self, count: int, what: str) -> np.ndarray:
        with np.errstate(invalid="ignore"):  # signalling NaNs convert quietly; callers check finiteness
            return np.frombuffer(self.read(4 * count, what), dtype="<f4").astype(np.float64)


def _text(raw: bytes) -> str:
    """Zero-padded text fields; UTF-8 where valid, else Latin-1 (byte for byte)."""
    raw = raw.split(b"\0", 1)[0]
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        return raw.decode("latin-1")


@dataclass
class _Factor:
    """Where one factorisation lies in the file (offsets of S, U, SxV) and its sizes."""

    scalar: int
    k: int
    rows: int
    cols: int
    offset: int

    @property
    def dtype(self) -> np.dtype:
        return _SCALARS[self.scalar]

    @property
    def nbytes(self) -> int:
        return (self.k + self.rows * self.k + self.cols * self.k) * self.scalar

    @property
    def u_offset(self) -> int:
        return self.offset + self.k * self.scalar

    @property
    def v_offset(self) -> int:
        return self.u_offset + self.rows * self.k * self.scalar


def _factor(cur: _Cursor, what: str, rows_expected: int, cols_expected: int, rows_field: str,
            scalar: int | None = None, k: int | None = None) -> _Factor:
    """Parse (scalar size,) k, rows, cols of one factorisation, check them, skip its data."""
    if scalar is None:
        scalar = cur.u8(f"{what}: scalar size")
    if scalar not in _SCALARS:
        raise FormatError(f"{cur.path}: {what}: scalar size {scalar} is not 2 (half), 4 (single) or 8 (double)")
    k_field = cur.u32(f"{what}: component count")
    if k is not None and k_field != k:
        raise FormatError(f"{cur.path}: {what}: component count {k_field} disagrees with the header's {k}")
    rows = cur.u32(f"{what}: rows")
    cols = cur.u32(f"{what}: columns")
    if rows != rows_expected:
        raise FormatError(f"{cur.path}: {what}: rows = {rows:,} but {rows_field} = {rows_expected:,}")
    if cols != cols_expected:
        raise FormatError(f"{cur.path}: {what}: columns = {cols:,} but W x H = {cols_expected:,}")
    if k_field < 1:
        raise FormatError(f"{cur.path}: {what}: component count is 0")
    f = _Factor(scalar, k_field, rows, cols, 0)
    f.offset = cur.skip(f.nbytes, f"{what}: S, U and SxV ({k_field} components of {rows:,} + {cols:,} values)")
    return f


# -- the handle ------------------------------------------------------------------------------------

@dataclass(eq=False)
class UboFile:
    """A parsed UBO2014 ``.btf`` file: the header, and the factors' positions.

    Create with :func:`open_btf`. Nothing but the header is in memory; the
    methods read what they need.

    Attributes
    ----------
    path : Path
    signature : str
        e.g. ``"!DFMF08FCR"``.
    kind : {"dfmf", "fmf"}
    meta : dict
        The meta block: ``version``, ``measurement_setup``, ``image_sensor``,
        ``light_source``, ``ppmm``, ``rgb_scale``, ``cosine_in_data``,
        ``xml``, ``channel_names``.
    sampling : Sampling
        The tensor-product sampling, grid (nL, nV).
    shape : (int, int)
        (H, W) in texels.
    rotations : ndarray, shape (r, 3, 3)
    color_model_id : int
        Section 7 id (FMF files carry none: 0).
    color_mean : ndarray, shape (3,)
    color_matrix : ndarray, shape (3, 3)
    channel_names : tuple of str
        The stored channels (from the meta block, or R, G, B).
    fmf : dict
        FMF only: ``header_version``, ``dynamic_range_reduced``, ``height_map``
        (ndarray (H', W') float32 or None).
    cache_bytes : int
        Factors read are kept in memory while all of them (as float32) fit in
        this many bytes; beyond, only one channel's at a time (every block of
        a whole-BTF decode then rereads them).
    """

    path: Path
    signature: str
    kind: str
    meta: dict
    sampling: Sampling
    shape: tuple[int, int]
    rotations: np.ndarray
    color_model_id: int
    color_mean: np.ndarray
    color_matrix: np.ndarray
    channel_names: tuple[str, ...]
    _factors: list[_Factor]
    fmf: dict = field(default_factory=dict)
    max_components: int = 0
    file_size: int = 0
    cache_bytes: int = 0
    _cache: dict = field(default_factory=dict, repr=False)

    # -- description ------------------------------------------------------------------------
    @property
    def n(self) -> int:
        return self.sampling.n

    @property
    def m(self) -> int:
        return self.shape[0] * self.shape[1]

    @property
    def C(self) -> int:
        return len(self.channel_names)

    @property
    def ranks(self) -> dict[str, int]:
        """Components per stored channel (FMF: the one factorisation's count for every channel)."""
        if self.kind == "fmf":
            return {ch: self._factors[0].k for ch in self.channel_names}
        return {ch: f.k for ch, f in zip(self.channel_names, self._factors)}

    @property
    def stored_color_model(self) -> str | None:
        """linbtf colour model the stored channels belong to, or None (custom or not linbtf's).

        A file written by linbtf says so in its XML field (this also covers
        models of some channels only, e.g. log Y alone); otherwise three
        channels of id 0, 1 or 11 are ``rgb``, ``yuv`` or ``ubo2014``.
        """
        found = _XML_MODEL.search(self.meta.get("xml", ""))
        if found:
            name = found.group(1)
            if name in color.COLOR_MODELS and set(self.channel_names) <= set(color.COLOR_MODELS[name]):
                return name
            return None
        if self.C == 3 and self.color_model_id in _LINBTF_MODEL:
            return _LINBTF_MODEL[self.color_model_id]
        return None

    @property
    def _full_stored(self) -> bool:
        """The stored channels are all of a linbtf colour model, in its order."""
        m = self.stored_color_model
        return m is not None and self.channel_names == color.COLOR_MODELS[m]

    @property
    def decodable(self) -> bool:
        """Whether the stored channels can be decoded to RGB (three channels of a known colour model)."""
        found = _XML_MODEL.search(self.meta.get("xml", ""))
        if found:  # written by linbtf: decodable when it wrote a whole colour model, in its order
            return self._full_stored
        return self.C == 3

    @property
    def native_color_model(self) -> str:
        """Colour model of :meth:`to_btf` by default: the stored one if linbtf's, else ``rgb`` (or ``custom``)."""
        if self._full_stored:
            return self.stored_color_model
        return "rgb" if self.decodable else "custom"

    def header(self) -> dict:
        """Everything the header says, JSON-ready (what ``linbtf info`` prints)."""
        nl, nv = self.sampling.grid
        out = {
            "file": str(self.path), "signature": self.signature, "format": self.kind.upper(),
            "file_size": self.file_size, "meta": {k: v for k, v in self.meta.items()},
            "sampling": {"lights": nl, "views": nv, "angle_pairs": self.n,
                         "light_theta_deg": _deg(cartesian_to_spherical(self.sampling.light[:nl])[0]),
                         "light_phi_deg": _deg(cartesian_to_spherical(self.sampling.light[:nl])[1]),
                         "view_theta_deg": _deg(cartesian_to_spherical(self.sampling.view[::nl])[0]),
                         "view_phi_deg": _deg(cartesian_to_spherical(self.sampling.view[::nl])[1])},
            "width": self.shape[1], "height": self.shape[0], "texels": self.m,
            "rotations": self.rotations.tolist(),
            "color_model": {"id": self.color_model_id, "name": COLOR_MODEL_IDS[self.color_model_id],
                            "mean": self.color_mean.tolist(), "matrix": self.color_matrix.tolist(),
                            "linbtf": self.native_color_model, "decodable_to_rgb": self.decodable},
            "channels": list(self.channel_names), "components": self.ranks,
            "scalar_bytes": sorted({f.scalar for f in self._factors}),
            "expanded_bytes_float32": 4 * self.C * self.n * self.m,
        }
        if self.kind == "dfmf":
            out["max_components"] = self.max_components
        if self.fmf:
            hm = self.fmf.get("height_map")
            out["fmf"] = {"header_version": self.fmf["header_version"],
                          "dynamic_range_reduced": self.fmf["dynamic_range_reduced"],
                          "height_map": None if hm is None else list(hm.shape)}
        return out

    def __repr__(self) -> str:
        return (f"UboFile({self.path.name!r}, {self.signature}, {self.sampling.grid[0]} x {self.sampling.grid[1]} "
                f"pairs, {self.shape[1]} x {self.shape[0]} texels, colour model {self.color_model_id} "
                f"({COLOR_MODEL_IDS[self.color_model_id]}), components {self.ranks})")

    # -- factors --------------------------------------------------------------------------------
    def _read_array(self, offset: int, count: int, dtype: np.dtype, what: str, rows: int = 1) -> np.ndarray:
        """``count`` scalars at ``offset`` as float32, refusing NaN/Inf (read in row blocks)."""
        out = np.empty(count, dtype=np.float32)
        width = count // rows
        step = max(1, _CHUNK_VALUES // max(1, width)) * width
        # One reused read buffer (readinto: no intermediate bytes objects) and one flag array per chunk.
        buf = np.empty(min(step, count) * dtype.itemsize, dtype=np.uint8)
        with open(self.path, "rb", buffering=0) as fh:
            for start in range(0, count, step):
                stop = min(count, start + step)
                nbytes = (stop - start) * dtype.itemsize
                fh.seek(offset + start * dtype.itemsize)
                view = memoryview(buf)[:nbytes]
                got = 0
                while got < nbytes:
                    n = fh.readinto(view[got:])
                    if not n:
                        raise FormatError(f"{self.path}: {what}: the file ended early (changed since it was opened?)")
                    got += n
                block = buf[:nbytes].view(dtype)
                # Doubles beyond float32's range would turn into Inf on the way in: refuse them as well.
                ok = np.isfinite(block) if dtype.itemsize < 8 else np.abs(block) <= _F32_MAX
                if not ok.all():
                    bad = ~ok
                    i = start + int(np.argmax(bad))
                    where = f"row {i // width}, component {i % width}" if rows > 1 else f"entry {i}"
                    raise FormatError(f"{self.path}: {what} holds {int(bad.sum())} non-finite value(s) "
                                      f"(NaN or Inf, or beyond float32), first at {where}")
                out[start:stop] = block
                del ok
        return out

    def factors(self, channel: int | str = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The stored factors of one channel: ``U`` (R, k), ``S`` (k,), ``SxV`` (Q, k), float32.

        The channel's matrix is ``U @ SxV.T`` (S is informational, already in
        SxV; format note, section 5). For FMF files the one factorisation's
        rows of this channel (rows ``c + C * pair``, channel fastest).

        Raises
        ------
        FormatError
            NaN or Inf in a factor (named with its first position).
        """
        c = self._channel(channel)
        key = ("factors", c if self.kind == "dfmf" else -1)
        if key not in self._cache:
            if self._factor_bytes > self.cache_bytes:
                self._cache.clear()  # too big to keep: one channel's factors at a time (bounded memory)
            f = self._factors[c if self.kind == "dfmf" else 0]
            name = f"channel {self.channel_names[c]!r}" if self.kind == "dfmf" else "the FMF factorisation"
            S = self._read_array(f.offset, f.k, f.dtype, f"{name}: S")
            U = self._read_array(f.u_offset, f.rows * f.k, f.dtype, f"{name}: U", f.rows).reshape(f.rows, f.k)
            V = self._read_array(f.v_offset, f.cols * f.k, f.dtype, f"{name}: SxV", f.cols).reshape(f.cols, f.k)
            self._cache[key] = (U, S, V)
        U, S, V = self._cache[key]
        if self.kind == "fmf":
            U = U[c :: self.C]
        return U, S, V

    @property
    def _factor_bytes(self) -> int:
        """Bytes of every factor as float32 (what caching all channels would hold)."""
        return sum(4 * (f.k + f.rows * f.k + f.cols * f.k) for f in self._factors)

    def check(self) -> None:
        """Read every factor once (NaN/Inf check); a `FormatError` names the first bad one."""
        for c in range(self.C if self.kind == "dfmf" else 1):
            self.factors(c)

    def _channel(self, channel: int | str) -> int:
        if isinstance(channel, (int, np.integer)):
            if not 0 <= channel < self.C:
                raise ShapeError(f"{self.path}: channel {channel} out of range for {self.channel_names}")
            return int(channel)
        try:
            return self.channel_names.index(channel)
        except ValueError:
            raise ShapeError(f"{self.path}: no channel {channel!r}; the file has {self.channel_names}") from None

    # -- decoding -------------------------------------------------------------------------------
    def stored(self, rows=None, cols=None) -> np.ndarray:
        """Stored channel values ``U[rows] @ SxV[cols].T`` of every channel, shape (C, r, q), float32.

        FMF files with reduced dynamic range are expanded here
        (``exp(v) - eps``, format note section 6), so that the result is in
        the stored colour model in every case.
        """
        rows = slice(None) if rows is None else np.asarray(rows, dtype=np.int64).reshape(-1)
        cols = slice(None) if cols is None else cols
        data = None
        with np.errstate(over="ignore", invalid="ignore"):
            for c in range(self.C):
                U, _, V = self.factors(c)
                Ur, Vc = U[rows], np.ascontiguousarray(V[cols])
                if data is None:
                    data = np.empty((self.C, Ur.shape[0], Vc.shape[0]), dtype=np.float32)
                np.matmul(Ur, Vc.T, out=data[c])  # straight into the result: no stacked copy
                del U, V, Ur, Vc  # one channel's factors in memory at a time
            if self.fmf.get("dynamic_range_reduced"):
                data = (np.exp(data.astype(np.float64)) - color.EPS).astype(np.float32)
        if not np.isfinite(data).all():
            raise FormatError(f"{self.path}: the factors' product overflows float32 (Inf) in the decoded values")
        return data

    def _finish(self, stored: np.ndarray, color_as: str) -> tuple[np.ndarray, str, tuple[str, ...] | None]:
        """Stored values (C, ...) in the requested colour representation: data, model, channel names."""
        if color_as not in ("native", "rgb", "stored"):
            raise ShapeError(f"color must be 'native', 'rgb' or 'stored', got {color_as!r}")
        if color_as == "stored" or (color_as == "native" and (self._full_stored or not self.decodable)):
            if self._full_stored:
                return stored, self.stored_color_model, None
            return stored, "custom", self.channel_names
        if not self.decodable:
            raise ShapeError(f"{self.path}: the stored channels {self.channel_names} cannot be decoded to RGB "
                             "(the colour models need three channels of a known model)")
        if self.stored_color_model is not None:
            # One home for linbtf's own models (exact inverse of the encoder): linbtf.color.
            with np.errstate(over="ignore", invalid="ignore"):
                rgb = color.convert(stored, self.stored_color_model, "rgb", axis=0)
        else:
            rgb = decode_rgb(stored, self.color_model_id, self.color_mean, self.color_matrix, axis=0)
        if not np.isfinite(rgb).all():
            raise FormatError(f"{self.path}: decoding colour model {self.color_model_id} "
                              f"({COLOR_MODEL_IDS[self.color_model_id]}) overflows (Inf) for these factors")
        return np.asarray(rgb, dtype=np.float32), "rgb", None

    def texture(self, pair: int, color: str = "rgb") -> np.ndarray:
        """One angle pair's texture, shape (H, W, C), float32 (decoded to RGB by default)."""
        if not 0 <= int(pair) < self.n:
            raise ShapeError(f"{self.path}: angle pair {pair} outside [0, {self.n})")
        data, _, _ = self._finish(self.stored([int(pair)]), color)
        return np.moveaxis(data[:, 0, :].reshape(data.shape[0], *self.shape), 0, -1)

    def abrdf(self, x: int, y: int, color: str = "rgb") -> np.ndarray:
        """The ABRDF of texel (x, y): shape (n, C), float32 (decoded to RGB by default)."""
        h, w = self.shape
        if not (0 <= x < w and 0 <= y < h):
            raise ShapeError(f"{self.path}: texel (x={x}, y={y}) outside the {w} x {h} sample")
        data, _, _ = self._finish(self.stored(None, [x + w * y]), color)
        return data[:, :, 0].T

    def crop(self, x: int, y: int, width: int, height: int, color: str = "native") -> Btf:
        """The sub-rectangle ``[x, x + width) x [y, y + height)`` as a :class:`Btf`."""
        h, w = self.shape
        if width < 1 or height < 1 or x < 0 or y < 0 or x + width > w or y + height > h:
            raise ShapeError(f"{self.path}: crop (x={x}, y={y}, width={width}, height={height}) does not fit "
                             f"in the {w} x {h} sample")
        cols = (np.arange(y, y + height)[:, None] * w + np.arange(x, x + width)[None, :]).reshape(-1)
        data, model, names = self._finish(self.stored(None, cols), color)
        return self._btf(data, (height, width), model, names, f"[crop {x},{y},{width},{height}]")

    def blocks(self, columns: int = BLOCK_COLUMNS, color: str = "native") -> Iterator[tuple[int, int, np.ndarray]]:
        """The whole BTF in column blocks: ``(start, stop, data)`` with data (C, n, stop - start)."""
        if columns < 1:
            raise ShapeError(f"block width must be positive, got {columns}")
        for start in range(0, self.m, columns):
            stop = min(self.m, start + columns)
            data, _, _ = self._finish(self.stored(None, slice(start, stop)), color)
            yield start, stop, data

    def to_btf(self, color: str = "native", *, max_bytes: int | None = None, progress: bool = False) -> Btf:
        """The whole BTF, decoded block by block into one float32 array.

        Parameters
        ----------
        color : {"native", "rgb", "stored"}
            ``native``: the stored channels where linbtf knows the colour
            model (ids 0, 1, 11), else decoded RGB; ``rgb``: always RGB;
            ``stored``: the stored channels (``custom`` when unknown to linbtf).
        max_bytes : int, optional
            Refuse (before allocating) if the result would exceed this.
        progress : bool
            A progress bar over blocks.
        """
        nbytes = 4 * self.C * self.n * self.m
        if max_bytes is not None and nbytes > max_bytes:
            raise ShapeError(
                f"{self.path}: the expanded BTF takes {nbytes:,} bytes (limit {max_bytes:,}); use "
                "linbtf.io.open_btf(path) for textures, ABRDFs, crops, blocks or the model")
        from tqdm.auto import tqdm

        _, model, names = self._finish(self.stored([0], [0]), color)
        data = np.empty((self.C, self.n, self.m), dtype=np.float32)
        nblocks = math.ceil(self.m / BLOCK_COLUMNS)
        for start, stop, block in tqdm(self.blocks(BLOCK_COLUMNS, color), total=nblocks, desc="decode",
                                       unit="block", disable=not progress):
            data[:, :, start:stop] = block
        return self._btf(data, self.shape, model, names, "")

    def _btf(self, data, shape, model, names, suffix) -> Btf:
        return Btf(data, self.sampling, shape, channels=names, color_model=model,
                   name=f"{self.path.stem}{suffix}", meta=self._provenance())

    def _provenance(self) -> dict:
        meta = {"source": str(self.path), "format": self.kind.upper(), "signature": self.signature,
                "ubo_color_model": self.color_model_id, "ubo_channels": list(self.channel_names),
                "ubo_color_mean": self.color_mean.tolist(), "ubo_color_matrix": self.color_matrix.tolist(),
                "ubo_meta": dict(self.meta)}
        if self.fmf:
            meta["fmf_dynamic_range_reduced"] = bool(self.fmf["dynamic_range_reduced"])
        return meta

    def to_model(self) -> LinearModel:
        """The stored factorisation as a :class:`LinearModel`, without expanding it.

        Each channel's ``U @ SxV.T`` is re-factored exactly into orthonormal
        ``U' S' V'^T`` (QR of both factors and the SVD of the small k x k
        product), so that the model's invariants hold whatever the file's S.
        ``norm2`` (the original data's norm) is unknown: NaN. The channels
        are the stored ones (colour model ``rgb``/``yuv``/``ubo2014`` for ids
        0/1/11, else ``custom``, with the id in ``meta``).

        Raises
        ------
        FormatError
            FMF files with reduced dynamic range (their factors model
            ``log``-values; use :meth:`to_btf`).
        """
        if self.fmf.get("dynamic_range_reduced"):
            raise FormatError(f"{self.path}: the FMF factors model exp-encoded values (dynamic range reduced); "
                              "a linear model of the BTF needs to_btf() and a new fit")
        channels = {}
        model = self.stored_color_model
        for c, name in enumerate(self.channel_names):
            U, _, SxV = self.factors(c)
            try:
                channels[name] = _orthonormal_model(U, SxV)
            except (np.linalg.LinAlgError, ShapeError) as exc:
                raise FormatError(f"{self.path}: channel {name!r}: the factors do not form a usable model "
                                  f"({exc})") from None
        return LinearModel(channels, self.sampling, self.shape, color_model=model or "custom",
                           name=self.path.stem, meta=self._provenance())


def _orthonormal_model(U: np.ndarray, SxV: np.ndarray) -> ChannelModel:
    """``U @ SxV.T`` as ``U' diag(S') V'^T`` with orthonormal U', V' (exact, in float64)."""
    Qu, Ru = np.linalg.qr(U.astype(np.float64))
    Qv, Rv = np.linalg.qr(SxV.astype(np.float64))
    core = Ru @ Rv.T
    if not np.isfinite(core).all():
        raise ShapeError("U @ SxV.T overflows float64")
    a, s, bt = np.linalg.svd(core)
    if s.size and s[0] > _F32_MAX:
        raise ShapeError(f"singular value {s[0]:.3g} beyond float32")
    return ChannelModel(Qu @ a, s, Qv @ bt.T)


def _deg(a) -> list[float]:
    return [round(float(v), 6) for v in np.rad2deg(a)]


# -- colour decoding ------------------------------------------------------------------------------

def decode_rgb(c, model_id: int, mean=None, matrix=None, axis: int = 0) -> np.ndarray:
    """Stored channels to linear RGB for every colour model of the format (section 7).

    Parameters
    ----------
    c : array_like, 3 along ``axis``
        Stored channel values.
    model_id : int
        One of :data:`COLOR_MODEL_IDS`.
    mean, matrix : array_like, shapes (3,) and (3, 3)
        The header's colour mean and transformation matrix (used by PCA, id 3:
        ``RGB = T^T c + mean``).

    Returns
    -------
    ndarray, same shape, float32; HDR values unclamped (Inf where exp overflows).
    """
    x = np.moveaxis(np.asarray(c, dtype=np.float64), axis, 0)
    if x.shape[0] != 3:
        raise ShapeError(f"colour decoding needs 3 channels, got {x.shape[0]}")
    eps = color.EPS
    M = color.YUV_TO_RGB
    with np.errstate(over="ignore", invalid="ignore"):
        if model_id == 0:
            rgb = x
        elif model_id == 1:
            rgb = np.tensordot(M, x, axes=1)
        elif model_id == 11:
            # One home for the UBO2014 model: linbtf.color (Y = exp(c0) - eps; U = c1 (Y + eps); ...).
            rgb = color.logyuv_to_rgb(x, axis=0)
        elif model_id == 3:
            T = np.asarray(matrix, dtype=np.float64).reshape(3, 3)
            mu = np.asarray(mean, dtype=np.float64).reshape(3, *([1] * (x.ndim - 1)))
            rgb = np.tensordot(T.T, x, axes=1) + mu
        elif model_id == 4:
            rgb = np.tensordot(_YCOCG_TO_RGB, x, axes=1)
        elif model_id == 9:
            yuv = np.stack([np.exp(x[0]) - eps, x[1], x[2]])
            rgb = np.tensordot(M, yuv, axes=1)
        elif model_id == 10:
            uv = np.sign(x[1:]) * np.exp(np.abs(x[1:]) + np.log(eps))
            yuv = np.concatenate([np.exp(x[:1]) - eps, uv])
            rgb = np.tensordot(M, yuv, axes=1)
        elif model_id == 12:
            rgb = np.exp(x) - eps
        else:
            raise FormatError(f"unknown colour model id {model_id}; known: {sorted(COLOR_MODEL_IDS)}")
    return np.moveaxis(rgb.astype(np.float32), 0, axis)


# -- parsing --------------------------------------------------------------------------------------

def _signature(head: bytes) -> bytes | None:
    for sig in sorted(SIGNATURES, key=len, reverse=True):
        if head.startswith(sig):
            return sig
    return None


def is_ubo(path: str | os.PathLike) -> bool:
    """Whether the file starts with a UBO BTF signature."""
    try:
        with open(path, "rb") as fh:
            return _signature(fh.read(_MAX_SIG)) is not None
    except (OSError, IsADirectoryError):
        return False


#: Default of :attr:`UboFile.cache_bytes`.
CACHE_BYTES = 512 * 2**20


def open_btf(path: str | os.PathLike, *, cache_bytes: int = CACHE_BYTES) -> UboFile:
    """Parse a UBO2014 ``.btf`` file's header: a lazy :class:`UboFile`.

    Every count is checked against the file's size before anything is
    allocated; rows must equal nL x nV and columns W x H for every channel;
    the meta block must be as long as it says; no byte may follow the last
    factor (format note, section 8). The factors themselves are read (and
    checked for NaN/Inf) when first used.

    Parameters
    ----------
    path : path-like
    cache_bytes : int
        Keep every factor read in memory while they fit in this many bytes
        as float32 (default 512 MiB); beyond, one channel's at a time.

    Raises
    ------
    FormatError
        Every violation, naming the file and the field.
    """
    path = Path(path)
    if not path.is_file():
        raise FormatError(f"{path}: no such file")
    size = path.stat().st_size
    with open(path, "rb") as fh:
        cur = _Cursor(fh, path, size)
        try:
            f = _parse(cur)
            f.cache_bytes = int(cache_bytes)
            return f
        except LinbtfError as exc:
            if isinstance(exc, FormatError):
                raise
            raise FormatError(f"{path}: {exc}") from None


def _parse(cur: _Cursor) -> UboFile:
    path = cur.path
    head = cur.fh.read(_MAX_SIG)
    cur.fh.seek(0)
    sig = _signature(head)
    if sig is None:
        raise FormatError(f"{path}: not a UBO BTF file: signature {head[:10]!r} is none of "
                          f"{[s.decode() for s in SIGNATURES]}")
    kind, has_rot, extended = SIGNATURES[sig]
    if kind in ("pvf", "bdif"):
        what = "per-view factorisation" if kind == "pvf" else "raw image chunks"
        raise FormatError(f"{path}: signature {sig.decode()} ({what}) "
                          "is not supported; linbtf reads DFMF and FMF files")
    cur.read(len(sig), "signature")

    # Meta block (section 2).
    start = cur.pos
    block = cur.u32("meta block: size")
    if block < 8 + 240 + 16:
        raise FormatError(f"{path}: meta block: stated size {block} is below the minimum of 264 bytes")
    cur.need(block - 4, f"meta block (stated size {block:,})")
    version = cur.u32("meta block: version")
    if not 1 <= version <= _META_VERSION:
        raise FormatError(f"{path}: meta block: version {version} is not 1..{_META_VERSION}")
    meta: dict = {"version": version}
    for key in ("measurement_setup", "image_sensor", "light_source"):
        meta[key] = _text(cur.read(80, f"meta block: {key}"))
    meta["ppmm"] = float(cur.f32(1, "meta block: pixels per mm")[0])
    meta["rgb_scale"] = cur.f32(3, "meta block: RGB scale factors").tolist()
    end = start + block
    meta["cosine_in_data"] = bool(cur.u32("meta block: cosine flag")) if version > 1 else False
    meta["xml"] = ""
    if version > 2:
        n_xml = cur.u32("meta block: XML length")
        if cur.pos + n_xml > end:
            raise FormatError(f"{path}: meta block: XML length {n_xml:,} runs past the block's stated end")
        meta["xml"] = _text(cur.read(n_xml, "meta block: XML"))
    names: list[str] = ["R", "G", "B"]
    if version > 3:
        C = cur.u32("meta block: channel count")
        if C < 1 or cur.pos + 4 * C > end:
            raise FormatError(f"{path}: meta block: channel count {C:,} does not fit in the block")
        names = []
        for i in range(C):
            ln = cur.u32(f"meta block: length of channel name {i}")
            if cur.pos + ln > end:
                raise FormatError(f"{path}: meta block: channel name {i} ({ln:,} bytes) runs past the block")
            names.append(_text(cur.read(ln, f"meta block: channel name {i}")))
    if cur.pos != end:
        raise FormatError(f"{path}: meta block: stated size {block:,} but its fields take {cur.pos - start:,} bytes")
    if len(set(names)) != len(names):
        names = [f"{nm}#{i}" for i, nm in enumerate(names)]  # keep them apart; the file's list stays in meta
    meta["channel_names"] = list(names)

    # Bidirectional sampling (section 3).
    nv = cur.u32("sampling: number of views")
    if nv < 1:
        raise FormatError(f"{path}: sampling: number of views is 0")
    cur.need(12 * nv, f"sampling: {nv:,} views")
    views = np.empty((nv, 2))
    lights = None
    for v in range(nv):
        views[v] = cur.f32(2, f"sampling: view {v} angles")
        nl = cur.u32(f"sampling: view {v} number of lights")
        if nl < 1:
            raise FormatError(f"{path}: sampling: view {v} has no lights")
        cur.need(8 * nl + 12 * (nv - v - 1), f"sampling: view {v} lights ({nl:,}) and the views after it")
        angles = cur.f32(2 * nl, f"sampling: view {v} light angles").reshape(nl, 2)
        if lights is None:
            lights = angles
        elif angles.shape != lights.shape or not np.array_equal(angles, lights):
            raise FormatError(f"{path}: sampling: view {v}'s light list differs from view 0's; only "
                              "tensor-product samplings (the same lights for every view) are supported")
    for what, a in (("view", views), ("light", lights)):
        if not np.isfinite(a).all():
            raise FormatError(f"{path}: sampling: {what} angles hold NaN or Inf")
        if np.any(a[:, 0] < -1e-6) or np.any(a[:, 0] > np.pi / 2 + 1e-6):
            bad = int(np.flatnonzero((a[:, 0] < -1e-6) | (a[:, 0] > np.pi / 2 + 1e-6))[0])
            raise FormatError(f"{path}: sampling: {what} {bad} has theta = {a[bad, 0]:.6g} rad, outside "
                              "[0, pi/2] (the upper hemisphere)")
    nl = len(lights)
    theta_clip = lambda t: np.clip(t, 0.0, np.pi / 2)  # noqa: E731 - rounding of f32 angles only (checked above)
    sampling = Sampling.tensor(spherical_to_cartesian(theta_clip(lights[:, 0]), lights[:, 1]),
                               spherical_to_cartesian(theta_clip(views[:, 0]), views[:, 1]),
                               name="ubo2014" if (nl, nv) == (151, 151) else f"ubo-{nl}x{nv}")

    # Spatial size and rotations (section 4).
    W = cur.u32("spatial size: width")
    H = cur.u32("spatial size: height")
    if W < 1 or H < 1:
        raise FormatError(f"{path}: spatial size {W} x {H} is empty")
    rotations = np.zeros((0, 3, 3))
    if has_rot:
        r = cur.u32("rotations: count")
        cur.need(36 * r, f"rotations: {r:,} matrices")
        rotations = cur.f32(9 * r, "rotations").reshape(r, 3, 3)
        if not np.isfinite(rotations).all():
            raise FormatError(f"{path}: rotations hold NaN or Inf")

    C = len(names)
    R, Q = nl * nv, W * H
    common = dict(path=path, signature=sig.decode(), kind=kind, meta=meta, sampling=sampling, shape=(H, W),
                  rotations=rotations, channel_names=tuple(names), file_size=cur.size)
    if kind == "dfmf":
        kmax = cur.u32("DFMF: largest component count")
        cm = cur.i32("DFMF: colour model")
        if cm not in COLOR_MODEL_IDS:
            raise FormatError(f"{path}: DFMF: unknown colour model {cm}; known: {sorted(COLOR_MODEL_IDS)} "
                              f"({', '.join(f'{k} {v}' for k, v in COLOR_MODEL_IDS.items())})")
        mean = cur.f32(3, "DFMF: colour mean")
        matrix = cur.f32(9, "DFMF: colour transformation matrix").reshape(3, 3)
        if not (np.isfinite(mean).all() and np.isfinite(matrix).all()):
            raise FormatError(f"{path}: DFMF: colour mean or matrix holds NaN or Inf")
        factors = [_factor(cur, f"channel {i} ({names[i]!r})", R, Q, f"nL x nV = {nl} x {nv}")
                   for i in range(C)]
        if max(f.k for f in factors) != kmax:
            raise FormatError(f"{path}: DFMF: largest component count says {kmax} but the channels hold "
                              f"{[f.k for f in factors]}")
        fmf: dict = {}
    else:
        hv = cur.u8("FMF: header version") if extended else 0
        if hv > 2:
            raise FormatError(f"{path}: FMF: header version {hv} is not 0, 1 or 2")
        drr = bool(cur.u32("FMF: dynamic range reduced flag")) if hv >= 1 else False
        height_map = None
        if hv >= 2:
            hw, hh = cur.u32("FMF: height map width"), cur.u32("FMF: height map height")
            if hw * hh:
                cur.need(2 * hw * hh, f"FMF: height map ({hw:,} x {hh:,} halves)")
                raw = np.frombuffer(cur.read(2 * hw * hh, "FMF: height map"), dtype="<f2")
                if not np.isfinite(raw).all():
                    raise FormatError(f"{path}: FMF: height map holds NaN or Inf")
                height_map = raw.astype(np.float32).reshape(hh, hw)
        k = cur.u32("FMF: component count")
        factors = [_factor(cur, "FMF factorisation", C * R, Q, f"C x nL x nV = {C} x {nl} x {nv}", k=k)]
        cm, mean, matrix, kmax = 0, np.zeros(3), np.eye(3), k
        fmf = {"header_version": hv, "dynamic_range_reduced": drr, "height_map": height_map}
    if cur.left:
        raise FormatError(f"{path}: {cur.left:,} trailing bytes after the last factor (offset {cur.pos:,})")
    if C == 3 and cm in _LINBTF_MODEL and not _XML_MODEL.search(meta["xml"]):
        # Other writers name the channels as they like; the id says what they are (meta keeps the names).
        common["channel_names"] = color.COLOR_MODELS[_LINBTF_MODEL[cm]]
    return UboFile(color_model_id=cm, color_mean=mean, color_matrix=matrix, _factors=factors, fmf=fmf,
                   max_components=kmax, **common)


def read_btf(path: str | os.PathLike, color: str = "native", *, max_bytes: int | None = None,
             progress: bool = False) -> Btf:
    """A whole UBO ``.btf`` file as a :class:`Btf` (see :meth:`UboFile.to_btf`)."""
    f = open_btf(path)
    return f.to_btf(color, max_bytes=max_bytes, progress=progress)


def read_model(path: str | os.PathLike) -> LinearModel:
    """The factors of a UBO ``.btf`` file as a :class:`LinearModel` (see :meth:`UboFile.to_model`)."""
    return open_btf(path).to_model()


# -- writing --------------------------------------------------------------------------------------

def _padded(text: str, what: str) -> bytes:
    raw = text.encode("utf-8")
    if len(raw) > 80:
        raise ShapeError(f"DFMF meta field {what} is {len(raw)} bytes; at most 80 fit")
    return raw.ljust(80, b"\0")


def _meta_block(names, xml: str, meta: dict) -> bytes:
    body = [struct.pack("<I", _META_VERSION)]
    body.append(_padded(str(meta.get("measurement_setup", "")), "measurement_setup"))
    body.append(_padded(str(meta.get("image_sensor", "")), "image_sensor"))
    body.append(_padded(str(meta.get("light_source", "")), "light_source"))
    body.append(struct.pack("<f", float(meta.get("ppmm", 0.0))))
    body.append(struct.pack("<3f", *[float(v) for v in meta.get("rgb_scale", (1.0, 1.0, 1.0))]))
    body.append(struct.pack("<I", int(bool(meta.get("cosine_in_data", False)))))
    x = xml.encode("utf-8")
    body.append(struct.pack("<I", len(x)) + x)
    body.append(struct.pack("<I", len(names)))
    for nm in names:
        b = nm.encode("utf-8")
        body.append(struct.pack("<I", len(b)) + b)
    payload = b"".join(body)
    return struct.pack("<I", 4 + len(payload)) + payload


def _sampling_bytes(s: Sampling) -> bytes:
    if s.grid is None:
        raise ShapeError(f"DFMF needs a tensor-product sampling (grid nL x nV); {s.name!r} is a list of pairs")
    nl, nv = s.grid
    lights = s.light.reshape(nv, nl, 3)
    views = s.view.reshape(nv, nl, 3)
    if not (np.array_equal(lights, np.broadcast_to(lights[:1], lights.shape))
            and np.array_equal(views, np.broadcast_to(views[:, :1], views.shape))):
        raise ShapeError(f"DFMF needs the same light list for every view; sampling {s.name!r} "
                         "is not a tensor product in row order light + nL * view")
    lt, lp = cartesian_to_spherical(lights[0])
    vt, vp = cartesian_to_spherical(views[:, 0])
    light_block = struct.pack("<I", nl) + np.stack([lt, lp], axis=1).astype("<f4").tobytes()
    out = [struct.pack("<I", nv)]
    for v in range(nv):
        out.append(struct.pack("<2f", vt[v], vp[v]))
        out.append(light_block)
    return b"".join(out)


def _linbtf_xml(model: LinearModel, color_model: str) -> str:
    from .. import __version__

    q = xml.sax.saxutils.quoteattr
    return (f"<linbtf version={q(__version__)} name={q(model.name)} color_model={q(color_model)} "
            f"channels={q(','.join(model.channel_names))}/>")


def write_dfmf(path: str | os.PathLike, model: LinearModel, *, dtype: str = "half") -> Path:
    """Write a :class:`LinearModel` as a DFMF ``.btf`` file (format note, sections 1-5), atomically.

    Each channel is stored as ``U`` (R x k) and ``SxV = V diag(S)`` (Q x k),
    with S as the informational singular values. The colour model id is 0, 1
    or 11 for linbtf's ``rgb``, ``yuv``, ``ubo2014``; a model read from a
    file with another id (``meta["ubo_color_model"]``, 3 channels) keeps
    it, mean and matrix included; any other ``custom`` model is written with
    id 0 and its channel names (meta block version 4), and the XML field
    records linbtf's colour model and version. Models of a subset of a
    colour model's channels (e.g. log Y only) are written with that subset:
    linbtf reads them back, tools that expect three channels may not.

    Parameters
    ----------
    path : path-like
    model : LinearModel
        On a tensor-product sampling (row = light + nL * view).
    dtype : {"half", "single"}
        Scalar size 2 or 4 (the Bonn writer uses half).

    Raises
    ------
    ShapeError
        A sampling that is not a tensor product, a value beyond the half
        range (65504; use ``dtype="single"``), or an unknown dtype.
    """
    if not isinstance(model, LinearModel):
        raise TypeError(f"write_dfmf needs a LinearModel, got {type(model).__name__}")
    scalars = {"half": 2, "single": 4}
    if dtype not in scalars:
        raise ShapeError(f"DFMF dtype must be 'half' or 'single', got {dtype!r}")
    s = scalars[dtype]
    np_dtype = _SCALARS[s]
    names = list(model.channel_names)
    cm_name = model.color_model
    ubo_id = model.meta.get("ubo_color_model") if isinstance(model.meta, dict) else None
    mean, matrix = np.zeros(3), np.eye(3)
    if cm_name in _ID_OF_MODEL and set(names) <= set(color.COLOR_MODELS[cm_name]):
        cm = _ID_OF_MODEL[cm_name]
        if cm != 0:
            matrix = color.YUV_TO_RGB
    elif cm_name == "custom" and ubo_id in COLOR_MODEL_IDS and len(names) == 3:
        cm = int(ubo_id)
        mean = np.asarray(model.meta.get("ubo_color_mean", mean), dtype=np.float64)
        matrix = np.asarray(model.meta.get("ubo_color_matrix", matrix), dtype=np.float64)
    else:
        cm = 0
    ubo_meta = model.meta.get("ubo_meta", {}) if isinstance(model.meta, dict) else {}
    h, w = model.shape
    R, Q = model.sampling.n, h * w
    header = [b"!DFMF08FCR", _meta_block(names, _linbtf_xml(model, cm_name), ubo_meta),
              _sampling_bytes(model.sampling), struct.pack("<II", w, h), struct.pack("<I", 0)]
    kmax = max(cm_.rank for cm_ in model.channels.values())
    header.append(struct.pack("<Ii", kmax, cm) + np.asarray(mean, "<f4").tobytes()
                  + np.asarray(matrix, "<f4").reshape(9).tobytes())
    top = float(np.finfo(np_dtype).max)

    def encoded(a: np.ndarray, what: str) -> bytes:
        a = np.asarray(a, dtype=np.float64)
        big = np.abs(a) > top
        if big.any():
            raise ShapeError(f"{what}: {int(big.sum())} value(s) beyond the {dtype} range (max |v| "
                             f"{float(np.abs(a).max()):.6g} > {top:.6g}); write with dtype='single'")
        return a.astype(np_dtype).tobytes()

    path = Path(path)
    with atomic_write(path) as fh:
        fh.write(b"".join(header))
        for ch, cmod in model.channels.items():
            k = cmod.rank
            fh.write(struct.pack("<BIII", s, k, R, Q))
            fh.write(encoded(cmod.S, f"channel {ch!r}: S"))
            fh.write(encoded(cmod.U, f"channel {ch!r}: U"))
            step = max(1, _CHUNK_VALUES // max(1, k))
            for r0 in range(0, Q, step):
                fh.write(encoded(cmod.V[r0 : r0 + step] * cmod.S, f"channel {ch!r}: SxV"))
    return path


_XML_MODEL = re.compile(r"<linbtf\b[^>]*\bcolor_model=\"([^\"]*)\"")
