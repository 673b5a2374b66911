"""Multiplexed captures and the single-light images demultiplexed from them: two linbtf ``.npz`` kinds.

``linbtf multiplex simulate`` writes a **capture file**, ``linbtf multiplex
demux`` a **demultiplexed file**. Both are linbtf ``.npz`` containers
(:mod:`linbtf.io.npz`): a NumPy ``.npz`` archive (never pickles) with the JSON
header ``__linbtf__`` (format ``"linbtf-npz"``, version 1), whose ``kind``
says which of the two it is. The arrays use the row order of every linbtf
matrix: row = light + L * view (light fastest), column = x + w * y.

Capture file (``kind = "captures"``): the images of V views under p
illumination patterns of L lights (den Brok et al. 2015, section 4.2):

=============  ==================  =======================================================
array          shape, dtype        meaning
=============  ==================  =======================================================
``patterns``   (p, L) uint8        M: row i lights the lights j with ``M[i, j] = 1``
``captured``   (p, V, m) float32   the captured values, linear radiance units (camera model)
``saturated``  (p, V, m) bool      clipped captures
``variance``   (p, V, m) float32   their noise variance from the camera model
``exposure``   (p, V) float        exposure time of each capture, seconds
``truth``      (L, V, m)           optional: the noise-free single-light images (simulations)
``light``,     (L V, 3) float      the sampling's directions (unit vectors, z the normal)
``view``
=============  ==================  =======================================================

Header fields besides the common ones (``format``, ``version``,
``library_version``, ``sampling`` {name, grid}, ``meta``): ``shape`` [h, w],
``channel`` (the linear channel captured: ``Y`` of the ``yuv`` colour model
or ``R``, ``G``, ``B`` of ``rgb``), ``name``.

Demultiplexed file (``kind = "demultiplexed"``): ``images`` (L V, m), the
single-light images of that channel (demultiplexed, and denoised where a basis
was given), ``light`` and ``view``; the header as above. :func:`linbtf.io.read`
returns it as a :class:`~linbtf.btf.Btf` (:meth:`Demultiplexed.to_btf`), so
every verb that reads a BTF reads it.

Capture files written before this format had no header (the arrays alone);
:func:`read` still reads them (``sampling`` None), for ``multiplex demux``.
"""

from __future__ import annotations

import json
import os
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._atomic import atomic_write
from ..btf import Btf
from ..errors import ArgumentError, FormatError, LinbtfError, ShapeError
from ..sampling import Sampling
from ..version import __version__
from . import npz as _npz

__all__ = [
    "Captures",
    "Demultiplexed",
    "read",
    "write",
    "KINDS",
    "CHANNEL_COLOR_MODELS",
    "is_capture_kind",
    "write_patterns",
]

#: The header kinds of this module's files.
KINDS = ("captures", "demultiplexed")
#: The linear channels a capture can hold, and the colour model each belongs to.
CHANNEL_COLOR_MODELS = {"Y": "yuv", "R": "rgb", "G": "rgb", "B": "rgb"}


def is_capture_kind(header: dict) -> bool:
    """Whether a linbtf ``.npz`` header (:func:`linbtf.io.npz.read_header`) is one of :data:`KINDS`."""
    return isinstance(header, dict) and header.get("kind") in KINDS


def _check_channel(channel, path) -> str:
    if channel not in CHANNEL_COLOR_MODELS:
        raise FormatError(
            f"{path}: header field 'channel' must be one of {sorted(CHANNEL_COLOR_MODELS)}, got {channel!r}"
        )
    return str(channel)


def _check_shape(shape, m: int, path) -> tuple[int, int]:
    try:
        h, w = (int(v) for v in shape)
    except (TypeError, ValueError):
        raise FormatError(f"{path}: field 'shape' must be two integers (h, w), got {shape!r}") from None
    if h < 1 or w < 1 or h * w != m:
        raise FormatError(f"{path}: field 'shape' {[h, w]} does not hold the {m} texels of the images")
    return h, w


@dataclass
class Captures:
    """The contents of a capture file (see the module): V views under p patterns of L lights.

    Attributes
    ----------
    patterns : ndarray, shape (p, L), uint8
    captured, variance : ndarray, shape (p, V, m), float32
    saturated : ndarray, shape (p, V, m), bool
    exposure : ndarray, shape (p, V)
    truth : ndarray, shape (L, V, m), or None
    shape : (int, int)
        (h, w) texels, h * w = m.
    channel : str
        ``Y``, ``R``, ``G`` or ``B`` (linear radiance).
    sampling : Sampling or None
        L V angle pairs, L lights per view; None for a file of the headerless form.
    """

    patterns: np.ndarray
    captured: np.ndarray
    saturated: np.ndarray
    variance: np.ndarray
    exposure: np.ndarray
    shape: tuple[int, int]
    channel: str
    sampling: Sampling | None = None
    truth: np.ndarray | None = None
    name: str = ""
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.patterns = np.asarray(self.patterns)
        self.captured = np.asarray(self.captured)
        if self.patterns.ndim != 2 or self.captured.ndim != 3:
            raise ShapeError(
                f"patterns must be (p, L) and captures (p, V, m), got {self.patterns.shape} and {self.captured.shape}"
            )
        p, L = self.patterns.shape
        _, V, m = self.captured.shape
        for label in ("saturated", "variance"):
            a = np.asarray(getattr(self, label))
            if a.shape != self.captured.shape:
                raise ShapeError(f"{label} has shape {a.shape}, the captures {self.captured.shape}")
            setattr(self, label, a)
        self.exposure = np.asarray(self.exposure)
        if self.captured.shape[0] != p or self.exposure.shape != (p, V):
            raise ShapeError(f"{p} patterns but captures {self.captured.shape} and exposures {self.exposure.shape}")
        if self.truth is not None:
            self.truth = np.asarray(self.truth)
            if self.truth.shape != (L, V, m):
                raise ShapeError(f"truth has shape {self.truth.shape}, expected (lights, views, texels) = {(L, V, m)}")
        if self.sampling is not None and self.sampling.n != L * V:
            raise ShapeError(f"the sampling has {self.sampling.n} angle pairs, the captures {L} x {V}")
        self.shape = tuple(int(v) for v in self.shape)

    @property
    def lights(self) -> int:
        """L, the number of single lights."""
        return int(self.patterns.shape[1])

    @property
    def views(self) -> int:
        """V, the number of camera positions (views) captured."""
        return int(self.captured.shape[1])

    @property
    def m(self) -> int:
        """Texels per image."""
        return int(self.captured.shape[2])

    def truth_btf(self) -> Btf:
        """The noise-free single-light images as a BTF (:meth:`Demultiplexed.to_btf`'s encoding).

        Raises
        ------
        FormatError
            A capture file without them (captured, not simulated).
        """
        if self.truth is None:
            raise FormatError(
                f"{self.name or 'the capture file'}: holds no noise-free images (field 'truth'); "
                "only simulated captures have them"
            )
        rows = self.truth.transpose(1, 0, 2).reshape(self.lights * self.views, self.m)
        return Demultiplexed(
            rows,
            self.shape,
            self.channel,
            self.sampling,
            name=self.name,
            meta={**self.meta, "source": "noise-free images of a capture file"},
        ).to_btf()

    def summary(self) -> dict:
        """What ``linbtf info`` says of a capture file."""
        s = self.sampling
        return {
            "kind": "captures",
            "name": self.name,
            "sampling": None
            if s is None
            else {"name": s.name, "angle_pairs": s.n, "grid": list(s.grid) if s.grid else None},
            "height": self.shape[0],
            "width": self.shape[1],
            "texels": self.m,
            "channel": self.channel,
            "lights": self.lights,
            "views": self.views,
            "patterns": int(self.patterns.shape[0]),
            "lights_per_pattern": int(self.patterns.sum(axis=1).max()) if self.patterns.size else 0,
            "saturated": int(np.count_nonzero(self.saturated)),
            "exposure_seconds": self.exposure_seconds,
            "noise_free_images": self.truth is not None,
        }

    @property
    def exposure_seconds(self) -> float:
        """The total exposure time: ``meta["exposure_seconds"]`` (every averaged frame counted) where the
        simulation recorded it, else the sum of :attr:`exposure` (one frame per capture)."""
        return float(self.meta.get("exposure_seconds", np.sum(self.exposure)))


@dataclass
class Demultiplexed:
    """The contents of a demultiplexed file: single-light images of one linear channel.

    Attributes
    ----------
    images : ndarray, shape (n, m)
        Row = light + L * view, as the sampling's rows.
    shape : (int, int)
    channel : str
    sampling : Sampling or None
    """

    images: np.ndarray
    shape: tuple[int, int]
    channel: str
    sampling: Sampling | None = None
    name: str = ""
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.images = np.asarray(self.images)
        if self.images.ndim != 2:
            raise ShapeError(f"images must be (angle pairs, texels), got shape {self.images.shape}")
        if self.sampling is not None and self.sampling.n != self.images.shape[0]:
            raise ShapeError(f"the sampling has {self.sampling.n} angle pairs, the images {self.images.shape[0]}")
        self.shape = tuple(int(v) for v in self.shape)

    def to_btf(self) -> Btf:
        """The images as a BTF in the colour model of their channel, the other channels zero.

        ``Y`` gives a ``yuv`` BTF with U = V = 0, which decodes to grey linear
        RGB (R = G = B = Y); ``R``, ``G`` or ``B`` an ``rgb`` BTF with the
        other two channels zero. NaN (``--on-saturated nan``) is refused as in
        any BTF. ``meta["format"]`` is ``"demultiplexed"``: :func:`linbtf.io.read`
        floors the negative values the capture noise leaves, counts and reports
        them (:func:`linbtf.io.files.floor_lossy`).

        Raises
        ------
        FormatError
            A file without a sampling (demultiplexed from a headerless capture file).
        """
        if self.sampling is None:
            raise FormatError(
                f"{self.name or 'the images'}: no sampling stored (demultiplexed from a capture file "
                "of an earlier version); simulate the captures again with 'linbtf multiplex simulate'"
            )
        from ..color import COLOR_MODELS

        model = CHANNEL_COLOR_MODELS[self.channel]
        channels = COLOR_MODELS[model]
        data = np.zeros((len(channels),) + self.images.shape, dtype=np.float32)
        data[channels.index(self.channel)] = self.images
        return Btf(
            data,
            self.sampling,
            self.shape,
            color_model=model,
            name=self.name,
            meta={**self.meta, "measured_channel": self.channel, "format": "demultiplexed"},
        )


def _header(obj, kind: str) -> dict:
    s = obj.sampling
    return {
        "kind": kind,
        "format": _npz.FORMAT,
        "version": _npz.VERSION,
        "library_version": __version__,
        "name": obj.name,
        "shape": list(obj.shape),
        "channel": obj.channel,
        "sampling": None if s is None else _npz.sampling_header(s),
        "meta": _npz.jsonable(obj.meta),
    }


def write(path: str | os.PathLike, obj: Captures | Demultiplexed) -> Path:
    """Write a capture or a demultiplexed file (compressed ``.npz``), atomically.

    Returns
    -------
    Path
    """
    path = Path(path)
    if isinstance(obj, Captures):
        arrays = {
            "patterns": obj.patterns,
            "captured": obj.captured,
            "saturated": obj.saturated,
            "variance": obj.variance,
            "exposure": obj.exposure,
        }
        if obj.truth is not None:
            arrays["truth"] = obj.truth
        header = _header(obj, "captures")
    elif isinstance(obj, Demultiplexed):
        arrays = {"images": obj.images}
        header = _header(obj, "demultiplexed")
    else:
        raise ArgumentError(f"cannot write a {type(obj).__name__} as captures; expected Captures or Demultiplexed")
    if obj.sampling is not None:
        arrays["light"], arrays["view"] = obj.sampling.light, obj.sampling.view
    arrays[_npz.HEADER_KEY] = np.frombuffer(json.dumps(header).encode("utf-8"), dtype=np.uint8)
    with atomic_write(path) as fh:
        np.savez_compressed(fh, **arrays)
    return path


def _field(f, path, key):
    if key not in f.files:
        raise FormatError(f"{path}: missing array {key!r}")
    return f[key]


def _decode(f, path, header: dict | None) -> Captures | Demultiplexed:
    sampling = None
    if header is not None and header.get("sampling") is not None:
        sh = header["sampling"]
        sampling = Sampling(_field(f, path, "light"), _field(f, path, "view"), grid=sh["grid"], name=sh["name"])
    kind = "captures" if header is None else header["kind"]
    if kind == "demultiplexed":
        images = _field(f, path, "images")
        if images.ndim != 2:
            raise FormatError(f"{path}: field 'images' must be (angle pairs, texels), got shape {images.shape}")
        return Demultiplexed(
            images,
            _check_shape(header["shape"], images.shape[1], path),
            _check_channel(header["channel"], path),
            sampling,
            name=str(header.get("name", "")),
            meta=header.get("meta") or {},
        )
    captured = _field(f, path, "captured")
    if captured.ndim != 3:
        raise FormatError(f"{path}: field 'captured' must be (patterns, views, texels), got shape {captured.shape}")
    truth = f["truth"] if "truth" in f.files else None
    if header is None:  # the headerless form: shape and channel as arrays
        shape = _field(f, path, "shape").tolist()
        channel = str(f["channel"]) if "channel" in f.files else "Y"
        name, meta = "", {}
    else:
        shape, channel = header["shape"], header["channel"]
        name, meta = str(header.get("name", "")), header.get("meta") or {}
    try:
        return Captures(
            _field(f, path, "patterns"),
            captured,
            _field(f, path, "saturated"),
            _field(f, path, "variance"),
            _field(f, path, "exposure"),
            _check_shape(shape, captured.shape[2], path),
            _check_channel(channel, path),
            sampling,
            truth=truth,
            name=name,
            meta=meta,
        )
    except ShapeError as exc:
        raise FormatError(f"{path}: {exc}") from None


def read(path: str | os.PathLike, *, kind: str | None = None) -> Captures | Demultiplexed:
    """Read a capture or a demultiplexed file (or a headerless capture file of an earlier version).

    Parameters
    ----------
    path : path-like
    kind : {"captures", "demultiplexed"}, optional
        What the caller needs; the other kind is then an error.

    Raises
    ------
    FormatError
        Not such a file, truncated or corrupt, a missing field or inconsistent shapes (naming file and field).
    """
    if kind not in (None,) + KINDS:
        raise ArgumentError(f"kind must be one of {KINDS}, got {kind!r}")
    path = Path(path)
    if not path.is_file():
        raise FormatError(f"{path}: no such file")
    try:
        with np.load(path, allow_pickle=False) as f:
            header = None
            if _npz.HEADER_KEY in f.files:
                try:
                    header = json.loads(bytes(f[_npz.HEADER_KEY].astype(np.uint8)).decode("utf-8"))
                except (UnicodeDecodeError, json.JSONDecodeError) as exc:
                    raise FormatError(f"{path}: header {_npz.HEADER_KEY!r} is not valid JSON ({exc})") from None
                if not is_capture_kind(header) or header.get("format") != _npz.FORMAT:
                    raise FormatError(
                        f"{path}: not a capture file (header kind "
                        f"{header.get('kind') if isinstance(header, dict) else None!r})"
                    )
                if header.get("version") != _npz.VERSION:
                    raise FormatError(f"{path}: unsupported format version {header.get('version')!r}")
            elif "captured" not in f.files:
                raise FormatError(
                    f"{path}: not a capture file of 'linbtf multiplex simulate' (no header, no array 'captured')"
                )
            try:
                obj = _decode(f, path, header)
            except KeyError as exc:
                raise FormatError(f"{path}: header lacks the field {exc.args[0]!r}") from None
            except (TypeError, AttributeError) as exc:
                raise FormatError(f"{path}: header fields of the wrong type ({exc})") from None
    except LinbtfError as exc:
        if isinstance(exc, FormatError):
            raise
        raise FormatError(f"{path}: {exc}") from None
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, RuntimeError, NotImplementedError, zlib.error) as exc:
        raise FormatError(f"{path}: corrupt or truncated archive ({exc})") from None
    if not obj.name:
        obj.name = path.stem
    if kind is not None and kind != ("captures" if isinstance(obj, Captures) else "demultiplexed"):
        raise FormatError(
            f"{path}: a {'capture' if isinstance(obj, Captures) else 'demultiplexed'} file, not "
            + (
                "a capture file of 'linbtf multiplex simulate'"
                if kind == "captures"
                else "demultiplexed images (run 'linbtf multiplex demux' on it)"
            )
        )
    return obj


def write_patterns(path: str | os.PathLike, M) -> Path:
    """Write illumination patterns M (p, L) of 0/1, atomically: ``.npy`` binary, any other name text rows of 0/1.

    Returns
    -------
    Path
    """
    path = Path(path)
    M = np.asarray(M)
    if path.suffix == ".npy":
        with atomic_write(path) as fh:
            np.save(fh, M)
    else:
        with atomic_write(path, "w") as fh:
            np.savetxt(fh, M, fmt="%d")
    return path
