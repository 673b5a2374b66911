"""linbtf's own ``.npz`` container for BTFs and fitted models.

Layout: a NumPy ``.npz`` (zip) archive holding the arrays and one entry
``__linbtf__``, a UTF-8 JSON header (as uint8) with the format name and
version, what the file holds (``"btf"`` or ``"model"``), the library version
and every piece of metadata (spatial shape, channels, colour model, sampling
grid and name, provenance). Pickles are never written nor read.

Writes are atomic (:func:`linbtf._atomic.atomic_write`): an interrupted write
leaves no file that reads as valid.
"""

from __future__ import annotations

import json
import os
import zipfile
import zlib
from pathlib import Path

import numpy as np

from .._atomic import atomic_write
from ..basis import Basis
from ..btf import Btf
from ..errors import FormatError, LinbtfError
from ..model import ChannelModel, LinearModel
from ..sampling import Sampling

__all__ = ["read", "write"]

FORMAT = "linbtf-npz"
VERSION = 1
_HEADER = "__linbtf__"


def _library_version() -> str:
    from .. import __version__

    return __version__


def _jsonable(obj):
    """Metadata as JSON: numpy scalars and arrays become Python numbers and lists."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return obj


def _sampling_header(s: Sampling) -> dict:
    return {"name": s.name, "grid": list(s.grid) if s.grid else None}


def encode(obj: Btf | LinearModel | Basis) -> tuple[dict, dict[str, np.ndarray]]:
    """The header and the named arrays that store ``obj``; shared by every linbtf container.

    Returns
    -------
    header : dict
        JSON-able: ``format``, ``version``, ``kind`` (``"btf"``, ``"model"`` or
        ``"basis"``), library version, sampling, metadata.
    arrays : dict of str to ndarray
        ``data`` (C, n, m) for a BTF; ``U{i}`` (n, k), ``S{i}`` (k,), ``V{i}``
        (m, k) and ``spectrum{i}`` per channel i of a model; ``U`` and ``S``
        of a basis; ``light`` and ``view`` (n, 3) always.
    """
    arrays: dict[str, np.ndarray] = {}
    if isinstance(obj, Btf):
        header = {"kind": "btf", "shape": list(obj.shape), "channels": list(obj.channels),
                  "color_model": obj.color_model, "name": obj.name}
        arrays["data"] = obj.data
    elif isinstance(obj, LinearModel):
        header = {"kind": "model", "shape": list(obj.shape), "channels": list(obj.channels),
                  "color_model": obj.color_model, "name": obj.name, "norm2": {}}
        for i, (ch, cm) in enumerate(obj.channels.items()):
            arrays[f"U{i}"], arrays[f"S{i}"], arrays[f"V{i}"] = cm.U, cm.S, cm.V
            if cm.spectrum is not None:
                arrays[f"spectrum{i}"] = cm.spectrum
            header["norm2"][ch] = cm.norm2
    elif isinstance(obj, Basis):
        header = {"kind": "basis", "channel": obj.channel, "color_model": obj.color_model,
                  "materials": list(obj.materials)}
        arrays["U"], arrays["S"] = obj.U, obj.S
    else:
        raise TypeError(f"cannot write a {type(obj).__name__}; expected a Btf, a LinearModel or a Basis")
    sampling = obj.sampling
    arrays["light"], arrays["view"] = sampling.light, sampling.view
    header.update(format=FORMAT, version=VERSION, library_version=_library_version(),
                  sampling=_sampling_header(sampling), meta=_jsonable(obj.meta))
    return header, arrays


def write(path: str | os.PathLike, obj: Btf | LinearModel | Basis) -> Path:
    """Write a BTF, a model or a basis to ``path`` (``.npz``), atomically.

    Returns
    -------
    Path
        The written path.
    """
    path = Path(path)
    header, arrays = encode(obj)
    arrays[_HEADER] = np.frombuffer(json.dumps(header).encode("utf-8"), dtype=np.uint8)
    with atomic_write(path) as fh:
        np.savez(fh, **arrays)
    return path


def _field(npz, path, key):
    if key not in npz.files:
        raise FormatError(f"{path}: missing array {key!r}")
    return npz[key]


def read(path: str | os.PathLike) -> Btf | LinearModel | Basis:
    """Read a BTF, model or basis written by :func:`write`.

    Raises
    ------
    FormatError
        A file that is not a linbtf archive, is truncated or corrupt, lacks a
        field, or holds inconsistent shapes; the message names file and field.
    """
    path = Path(path)
    if not path.is_file():
        raise FormatError(f"{path}: no such file")
    with open(path, "rb") as fh:
        magic = fh.read(4)
    if magic != b"PK\x03\x04":
        raise FormatError(f"{path}: not a linbtf .npz file (no zip signature)")
    try:
        with np.load(path, allow_pickle=False) as npz:
            raw = _field(npz, path, _HEADER)
            try:
                header = json.loads(bytes(raw.astype(np.uint8)).decode("utf-8"))
            except (UnicodeDecodeError, json.JSONDecodeError) as exc:
                raise FormatError(f"{path}: header {_HEADER!r} is not valid JSON ({exc})") from None
            if not isinstance(header, dict) or header.get("format") != FORMAT:
                raise FormatError(f"{path}: header field 'format' is not {FORMAT!r}")
            if header.get("version") != VERSION:
                raise FormatError(f"{path}: unsupported format version {header.get('version')!r}")
            try:
                return decode(npz, path, header)
            except KeyError as exc:
                raise FormatError(f"{path}: header lacks the field {exc.args[0]!r}") from None
            except (TypeError, AttributeError) as exc:
                raise FormatError(f"{path}: header fields of the wrong type ({exc})") from None
    # zipfile answers some corrupt flag bits with RuntimeError ("encrypted") or NotImplementedError,
    # and a corrupt deflate stream with zlib.error (found by tests/test_io_fuzz.py).
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, RuntimeError, NotImplementedError,
            zlib.error) as exc:
        if isinstance(exc, LinbtfError):
            if isinstance(exc, FormatError):
                raise
            raise FormatError(f"{path}: {exc}") from None
        raise FormatError(f"{path}: corrupt or truncated archive ({exc})") from None


def decode(npz, path, header) -> Btf | LinearModel | Basis:
    """The object stored by :func:`encode`'s ``header`` and the arrays in ``npz``.

    ``npz`` is any mapping of names to arrays with a ``files`` list of its
    names (an open ``.npz``, or a view of a Zarr group); ``path`` names the
    source in error messages.
    """
    sh = header["sampling"]
    sampling = Sampling(_field(npz, path, "light"), _field(npz, path, "view"), grid=sh["grid"],
                        name=sh["name"])
    if header["kind"] == "basis":
        return Basis(_field(npz, path, "U"), _field(npz, path, "S"), sampling, header["channel"],
                     header["color_model"], list(header["materials"]), header.get("meta", {}))
    common = dict(sampling=sampling, shape=tuple(header["shape"]), color_model=header["color_model"],
                  name=header["name"], meta=header.get("meta", {}))
    if header["kind"] == "btf":
        return Btf(_field(npz, path, "data"), channels=tuple(header["channels"]), **common)
    if header["kind"] == "model":
        chans = {}
        for i, ch in enumerate(header["channels"]):
            spectrum = npz[f"spectrum{i}"] if f"spectrum{i}" in npz.files else None
            chans[ch] = ChannelModel(_field(npz, path, f"U{i}"), _field(npz, path, f"S{i}"),
                                     _field(npz, path, f"V{i}"), norm2=float(header["norm2"][ch]),
                                     spectrum=spectrum)
        return LinearModel(chans, **common)
    raise FormatError(f"{path}: unknown content kind {header['kind']!r}")
