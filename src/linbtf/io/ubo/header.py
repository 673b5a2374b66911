"""Parsing a UBO2014 ``.btf`` header into a lazy :class:`~.handle.UboFile`.

:func:`open_btf` reads the signature, the meta block, the bidirectional
sampling, the spatial size and rotations and the DFMF or FMF factor headers
(format note, sections 1-6), one function a section, through a
:class:`Cursor` that checks every count against the bytes left in the file
before anything is allocated. Nothing of the factors is read: their offsets
are recorded (:class:`~.layout.Factor`) and the handle reads them when asked.

References
----------
.. [1] docs/ubo2014-format.md (sections cited as "section N").
"""

from __future__ import annotations

import os
import struct
from pathlib import Path

import numpy as np

from ... import color
from ...btf import Btf
from ...errors import FormatError, LinbtfError
from ...model import LinearModel
from ...sampling import Sampling, spherical_to_cartesian
from .handle import UboFile
from .layout import (
    COLOR_MODEL_IDS,
    LINBTF_MODEL_OF_ID,
    MAX_SIGNATURE,
    META_VERSION,
    SCALARS,
    SIGNATURES,
    XML_MODEL,
    Factor,
    signature,
)
from .layout import linbtf_fields as layout_fields

__all__ = ["open_btf", "read_btf", "read_model", "CACHE_BYTES", "Cursor"]

#: Default of :attr:`UboFile.cache_bytes`.
CACHE_BYTES = 512 * 2**20


class Cursor:
    """Sequential little-endian reads that check every size against the bytes left in the file."""

    def __init__(self, fh, path: Path, size: int):
        self.fh, self.path, self.size, self.pos = fh, path, size, 0

    @property
    def left(self) -> int:
        return self.size - self.pos

    def need(self, nbytes: int, what: str) -> None:
        if nbytes > self.left:
            raise FormatError(
                f"{self.path}: {what} needs {nbytes:,} bytes at offset {self.pos:,} but only "
                f"{self.left:,} are left (truncated file, or a count that claims too much)"
            )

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


def _factor(
    cur: Cursor,
    what: str,
    rows_expected: int,
    cols_expected: int,
    rows_field: str,
    scalar: int | None = None,
    k: int | None = None,
) -> Factor:
    """Parse (scalar size,) k, rows, cols of one factorisation, check them, skip its data."""
    if scalar is None:
        scalar = cur.u8(f"{what}: scalar size")
    if scalar not in SCALARS:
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
    f = Factor(scalar, k_field, rows, cols, 0)
    f.offset = cur.skip(f.nbytes, f"{what}: S, U and SxV ({k_field} components of {rows:,} + {cols:,} values)")
    return f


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
        cur = Cursor(fh, path, size)
        try:
            f = _parse(cur)
            f.cache_bytes = int(cache_bytes)
            return f
        except LinbtfError as exc:
            if isinstance(exc, FormatError):
                raise
            raise FormatError(f"{path}: {exc}") from None


def read_btf(
    path: str | os.PathLike, *, color: str = "native", max_bytes: int | None = None, progress: bool = False
) -> Btf:
    """A whole UBO ``.btf`` file as a :class:`Btf` (see :meth:`UboFile.to_btf`).

    Parameters
    ----------
    path : path-like
    color : {"native", "rgb", "stored"}
        The channels of the result (see :meth:`UboFile.to_btf`).
    max_bytes : int, optional
        Refuse a file that would expand to more bytes in memory.
    progress : bool
        A progress bar over the decoded blocks.
    """
    f = open_btf(path)
    return f.to_btf(color=color, max_bytes=max_bytes, progress=progress)


def read_model(path: str | os.PathLike) -> LinearModel:
    """The factors of a UBO ``.btf`` file as a :class:`LinearModel` (see :meth:`UboFile.to_model`)."""
    return open_btf(path).to_model()


# -- the sections, in file order -------------------------------------------------------------------


def _parse(cur: Cursor) -> UboFile:
    """The whole header (sections 1-6) as a handle; the cursor ends at the end of the file."""
    path = cur.path
    kind, has_rot, extended, sig = _signature_section(cur)
    meta, names = _meta_section(cur)
    sampling = _sampling_section(cur)
    W, H, rotations = _spatial_section(cur, has_rot)
    C = len(names)
    nl, nv = sampling.grid
    R, Q = nl * nv, W * H
    if kind == "dfmf":
        cm, mean, matrix, factors, kmax = _dfmf_section(cur, names, R, Q, (nl, nv))
        fmf: dict = {}
    else:
        factors, kmax, fmf = _fmf_section(cur, extended, C, R, Q, (nl, nv))
        cm, mean, matrix = 0, np.zeros(3), np.eye(3)
    if cur.left:
        raise FormatError(f"{path}: {cur.left:,} trailing bytes after the last factor (offset {cur.pos:,})")
    channel_names = tuple(names)
    if C == 3 and cm in LINBTF_MODEL_OF_ID and not XML_MODEL.search(meta["xml"]):
        # Other writers name the channels as they like; the id says what they are (meta keeps the names).
        channel_names = color.COLOR_MODELS[LINBTF_MODEL_OF_ID[cm]]
    stored_name = layout_fields(meta["xml"]).get("sampling")
    if stored_name:
        # The name linbtf wrote (ubo2003, psm-12, ...): the directions are the file's own, only the label returns.
        sampling = Sampling(sampling.light, sampling.view, grid=sampling.grid, name=stored_name)
    return UboFile(
        path=path,
        signature=sig.decode(),
        kind=kind,
        meta=meta,
        sampling=sampling,
        shape=(H, W),
        rotations=rotations,
        channel_names=channel_names,
        file_size=cur.size,
        color_model_id=cm,
        color_mean=mean,
        color_matrix=matrix,
        _factors=factors,
        fmf=fmf,
        max_components=kmax,
    )


def _signature_section(cur: Cursor) -> tuple[str, bool, bool, bytes]:
    """Section 1: kind, rotations block present, extended FMF header, the signature."""
    path = cur.path
    head = cur.fh.read(MAX_SIGNATURE)
    cur.fh.seek(0)
    sig = signature(head)
    if sig is None:
        raise FormatError(
            f"{path}: not a UBO BTF file: signature {head[:10]!r} is none of {[s.decode() for s in SIGNATURES]}"
        )
    kind, has_rot, extended = SIGNATURES[sig]
    if kind in ("pvf", "bdif"):
        what = "per-view factorisation" if kind == "pvf" else "raw image chunks"
        raise FormatError(
            f"{path}: signature {sig.decode()} ({what}) is not supported; linbtf reads DFMF and FMF files"
        )
    cur.read(len(sig), "signature")
    return kind, has_rot, extended, sig


def _meta_section(cur: Cursor) -> tuple[dict, list[str]]:
    """Section 2, the meta block: its fields and the stored channels' names (unique)."""
    path = cur.path
    start = cur.pos
    block = cur.u32("meta block: size")
    if block < 8 + 240 + 16:
        raise FormatError(f"{path}: meta block: stated size {block} is below the minimum of 264 bytes")
    cur.need(block - 4, f"meta block (stated size {block:,})")
    version = cur.u32("meta block: version")
    if not 1 <= version <= META_VERSION:
        raise FormatError(f"{path}: meta block: version {version} is not 1..{META_VERSION}")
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
    return meta, names


def _sampling_section(cur: Cursor) -> Sampling:
    """Section 3: the bidirectional sampling, which linbtf reads only as a tensor product."""
    path = cur.path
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
            raise FormatError(
                f"{path}: sampling: view {v}'s light list differs from view 0's; only "
                "tensor-product samplings (the same lights for every view) are supported"
            )
    for what, a in (("view", views), ("light", lights)):
        if not np.isfinite(a).all():
            raise FormatError(f"{path}: sampling: {what} angles hold NaN or Inf")
        if np.any(a[:, 0] < -1e-6) or np.any(a[:, 0] > np.pi / 2 + 1e-6):
            bad = int(np.flatnonzero((a[:, 0] < -1e-6) | (a[:, 0] > np.pi / 2 + 1e-6))[0])
            raise FormatError(
                f"{path}: sampling: {what} {bad} has theta = {a[bad, 0]:.6g} rad, outside "
                "[0, pi/2] (the upper hemisphere)"
            )
    nl = len(lights)
    theta_clip = lambda t: np.clip(t, 0.0, np.pi / 2)  # noqa: E731 - rounding of f32 angles only (checked above)
    return Sampling.tensor(
        spherical_to_cartesian(theta_clip(lights[:, 0]), lights[:, 1]),
        spherical_to_cartesian(theta_clip(views[:, 0]), views[:, 1]),
        name="dome1" if (nl, nv) == (151, 151) else f"ubo-{nl}x{nv}",
    )


def _spatial_section(cur: Cursor, has_rot: bool) -> tuple[int, int, np.ndarray]:
    """Section 4: width, height and the rotation matrices (none in the old signatures)."""
    path = cur.path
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
    return W, H, rotations


def _dfmf_section(cur: Cursor, names: list[str], R: int, Q: int, grid: tuple[int, int]):
    """Section 5, DFMF: colour model id, mean, matrix and one factorisation per channel."""
    path = cur.path
    kmax = cur.u32("DFMF: largest component count")
    cm = cur.i32("DFMF: colour model")
    if cm not in COLOR_MODEL_IDS:
        raise FormatError(
            f"{path}: DFMF: unknown colour model {cm}; known: {sorted(COLOR_MODEL_IDS)} "
            f"({', '.join(f'{k} {v}' for k, v in COLOR_MODEL_IDS.items())})"
        )
    mean = cur.f32(3, "DFMF: colour mean")
    matrix = cur.f32(9, "DFMF: colour transformation matrix").reshape(3, 3)
    if not (np.isfinite(mean).all() and np.isfinite(matrix).all()):
        raise FormatError(f"{path}: DFMF: colour mean or matrix holds NaN or Inf")
    factors = [
        _factor(cur, f"channel {i} ({names[i]!r})", R, Q, f"nL x nV = {grid[0]} x {grid[1]}") for i in range(len(names))
    ]
    if max(f.k for f in factors) != kmax:
        raise FormatError(
            f"{path}: DFMF: largest component count says {kmax} but the channels hold {[f.k for f in factors]}"
        )
    return cm, mean, matrix, factors, kmax


def _fmf_section(cur: Cursor, extended: bool, C: int, R: int, Q: int, grid: tuple[int, int]):
    """Section 6, FMF: the extended header (version, dynamic range flag, height map) and the one
    factorisation of all channels."""
    path = cur.path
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
    factors = [_factor(cur, "FMF factorisation", C * R, Q, f"C x nL x nV = {C} x {grid[0]} x {grid[1]}", k=k)]
    return factors, k, {"header_version": hv, "dynamic_range_reduced": drr, "height_map": height_map}
