"""The handle of a parsed UBO2014 ``.btf`` file: what its header says, and its factors read on demand.

:class:`UboFile` holds the header (:func:`~.header.open_btf` makes it) and
where each factorisation lies; :meth:`UboFile.factors` reads one channel's,
refusing NaN/Inf, with bounded memory. Decoding the factors into textures,
ABRDFs, crops, blocks, a :class:`~linbtf.btf.Btf` or a
:class:`~linbtf.model.LinearModel` is :class:`~.decode.Decoders`, which the
handle inherits.

Colour models (format note, section 7): the stored channels of ids 0 (RGB),
1 (YUV) and 11 (log Y, U/Y, V/Y) are linbtf's ``rgb``, ``yuv`` and
``ubo2014`` models and stay as stored by default; every other id (3 PCA,
4 YCoCg, 9, 10, 12) is decoded to linear RGB. HDR values are never clamped.

References
----------
.. [1] docs/ubo2014-format.md.
"""

from __future__ import annotations

from dataclasses import KW_ONLY, dataclass, field
from pathlib import Path

import numpy as np

from ... import color
from ...btf import BtfLike
from ...errors import FormatError, NonFiniteError
from ...sampling import Sampling, cartesian_to_spherical
from . import layout
from .decode import Decoders
from .layout import COLOR_MODEL_IDS, F32_MAX, LINBTF_MODEL_OF_ID, XML_MODEL, Factor

__all__ = ["UboFile"]


@dataclass(eq=False)
class UboFile(Decoders, BtfLike):
    """A parsed UBO2014 ``.btf`` file: the header, and the factors' positions.

    Create with :func:`~linbtf.io.ubo.open_btf`. Nothing but the header is in
    memory; the methods read what they need: :meth:`factors` here, the
    decoded values through the methods of :class:`~.decode.Decoders`.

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
    _factors: list[Factor]
    _: KW_ONLY  # the optional parts of a header are keywords
    fmf: dict = field(default_factory=dict)
    max_components: int = 0
    file_size: int = 0
    cache_bytes: int = 0
    _cache: dict = field(default_factory=dict, repr=False, init=False)

    # -- description ------------------------------------------------------------------------
    # n, m, C, height, width and channel_index: BtfLike, over these two.
    @property
    def channels(self) -> tuple[str, ...]:
        """The stored channels' names (:attr:`channel_names`), for :class:`~linbtf.btf.BtfLike`."""
        return self.channel_names

    @property
    def label(self) -> str:
        return str(self.path)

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
        found = XML_MODEL.search(self.meta.get("xml", ""))
        if found:
            name = found.group(1)
            if name in color.COLOR_MODELS and set(self.channel_names) <= set(color.COLOR_MODELS[name]):
                return name
            return None
        if self.C == 3 and self.color_model_id in LINBTF_MODEL_OF_ID:
            return LINBTF_MODEL_OF_ID[self.color_model_id]
        return None

    @property
    def _full_stored(self) -> bool:
        """The stored channels are all of a linbtf colour model, in its order."""
        m = self.stored_color_model
        return m is not None and self.channel_names == color.COLOR_MODELS[m]

    @property
    def decodable(self) -> bool:
        """Whether the stored channels can be decoded to RGB (three channels of a known colour model)."""
        found = XML_MODEL.search(self.meta.get("xml", ""))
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
            "file": str(self.path),
            "signature": self.signature,
            "format": self.kind.upper(),
            "file_size": self.file_size,
            "meta": {k: v for k, v in self.meta.items()},
            "sampling": {
                "lights": nl,
                "views": nv,
                "angle_pairs": self.n,
                "light_theta_deg": _deg(cartesian_to_spherical(self.sampling.light[:nl])[0]),
                "light_phi_deg": _deg(cartesian_to_spherical(self.sampling.light[:nl])[1]),
                "view_theta_deg": _deg(cartesian_to_spherical(self.sampling.view[::nl])[0]),
                "view_phi_deg": _deg(cartesian_to_spherical(self.sampling.view[::nl])[1]),
            },
            "width": self.shape[1],
            "height": self.shape[0],
            "texels": self.m,
            "rotations": self.rotations.tolist(),
            "color_model": {
                "id": self.color_model_id,
                "name": COLOR_MODEL_IDS[self.color_model_id],
                "mean": self.color_mean.tolist(),
                "matrix": self.color_matrix.tolist(),
                "linbtf": self.native_color_model,
                "decodable_to_rgb": self.decodable,
            },
            "channels": list(self.channel_names),
            "components": self.ranks,
            "scalar_bytes": sorted({f.scalar for f in self._factors}),
            "expanded_bytes_float32": 4 * self.C * self.n * self.m,
        }
        if self.kind == "dfmf":
            out["max_components"] = self.max_components
        if self.fmf:
            hm = self.fmf.get("height_map")
            out["fmf"] = {
                "header_version": self.fmf["header_version"],
                "dynamic_range_reduced": self.fmf["dynamic_range_reduced"],
                "height_map": None if hm is None else list(hm.shape),
            }
        return out

    def __repr__(self) -> str:
        return (
            f"UboFile({self.path.name!r}, {self.signature}, {self.sampling.grid[0]} x {self.sampling.grid[1]} "
            f"pairs, {self.shape[1]} x {self.shape[0]} texels, colour model {self.color_model_id} "
            f"({COLOR_MODEL_IDS[self.color_model_id]}), components {self.ranks})"
        )

    # -- factors --------------------------------------------------------------------------------
    def _read_array(self, offset: int, count: int, dtype: np.dtype, what: str, rows: int = 1) -> np.ndarray:
        """``count`` scalars at ``offset`` as float32, refusing NaN/Inf (read in row blocks)."""
        out = np.empty(count, dtype=np.float32)
        width = count // rows
        step = max(1, layout.CHUNK_VALUES // max(1, width)) * width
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
                ok = np.isfinite(block) if dtype.itemsize < 8 else np.abs(block) <= F32_MAX
                if not ok.all():
                    bad = ~ok
                    i = start + int(np.argmax(bad))
                    where = f"row {i // width}, component {i % width}" if rows > 1 else f"entry {i}"
                    raise NonFiniteError(
                        f"{self.path}: {what} holds {int(bad.sum())} non-finite value(s) "
                        f"(NaN or Inf, or beyond float32), first at {where}"
                    )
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
        c = self.channel_index(channel)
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

    def check(self, *, progress: bool = False) -> None:
        """Read every factor once (NaN/Inf check); a `FormatError` names the first bad one.

        Parameters
        ----------
        progress : bool
            A bar over the channels' factors (seconds each for a Bonn file).
        """
        from tqdm.auto import tqdm

        count = self.C if self.kind == "dfmf" else 1
        for c in tqdm(range(count), desc=f"check {self.path.name}", unit="channel", disable=not progress, leave=False):
            self.factors(c)


def _deg(a) -> list[float]:
    return [round(float(v), 6) for v in np.rad2deg(a)]
