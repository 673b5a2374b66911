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
from typing import Any, cast

import numpy as np

from .._atomic import atomic_write
from ..basis import Basis
from ..btf import Btf
from ..errors import ArgumentError, FormatError, LinbtfError, NonFiniteError
from ..model import ChannelModel, LinearModel
from ..sampling import Sampling
from ..version import __version__

__all__ = [
    "read",
    "write",
    "read_header",
    "encode",
    "decode",
    "btf_header",
    "jsonable",
    "sampling_header",
    "HEADER_KEY",
    "FORMAT",
    "VERSION",
]

FORMAT = "linbtf-npz"
VERSION = 1
#: The archive entry that holds the JSON header (every linbtf .npz kind, :mod:`linbtf.io.captures` too).
HEADER_KEY = "__linbtf__"
_HEADER = HEADER_KEY


def jsonable(obj):
    """Metadata as JSON: numpy scalars and arrays become Python numbers and lists (dict keys strings).

    Shared by every linbtf writer (``.npz``, Zarr stores, the ``.btf`` writer's XML field).
    """
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return obj


def sampling_header(s: Sampling) -> dict:
    """The header entry of a sampling: its name and grid (its directions are arrays beside the header)."""
    return {"name": s.name, "grid": list(s.grid) if s.grid else None}


def btf_header(sampling: Sampling, shape, channels, color_model: str, name: str, meta: dict) -> dict:
    """The complete header of a BTF: what :func:`encode` writes for a :class:`~linbtf.btf.Btf`, and what a
    store streamed column block by column block (:func:`linbtf.io.store.create_btf_store`) writes.

    Parameters
    ----------
    sampling : Sampling
    shape : (int, int)
        (h, w) texels.
    channels : sequence of str
    color_model, name : str
    meta : dict
        Provenance; made JSON-able (:func:`jsonable`).

    Returns
    -------
    dict
        JSON-able: ``kind`` ("btf"), ``shape`` [h, w], ``channels``, ``color_model``, ``name``,
        ``format``, ``version``, ``library_version``, ``sampling``, ``meta``.
    """
    return {
        "kind": "btf",
        "shape": [int(v) for v in shape],
        "channels": list(channels),
        "color_model": color_model,
        "name": name,
        **_common_header(sampling, meta),
    }


def _common_header(sampling: Sampling, meta: dict) -> dict:
    return {
        "format": FORMAT,
        "version": VERSION,
        "library_version": __version__,
        "sampling": sampling_header(sampling),
        "meta": jsonable(meta),
    }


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
        header = btf_header(obj.sampling, obj.shape, obj.channels, obj.color_model, obj.name, obj.meta)
        arrays["data"] = obj.data
    elif isinstance(obj, LinearModel):
        header = {
            "kind": "model",
            "shape": list(obj.shape),
            "channels": list(obj.channels),
            "color_model": obj.color_model,
            "name": obj.name,
            "norm2": {},
            **_common_header(obj.sampling, obj.meta),
        }
        for i, (ch, cm) in enumerate(obj.channels.items()):
            arrays[f"U{i}"], arrays[f"S{i}"], arrays[f"V{i}"] = cm.U, cm.S, cm.V
            if cm.spectrum is not None:
                arrays[f"spectrum{i}"] = cm.spectrum
            header["norm2"][ch] = cm.norm2
    elif isinstance(obj, Basis):
        header = {
            "kind": "basis",
            "channel": obj.channel,
            "color_model": obj.color_model,
            "materials": list(obj.materials),
            **_common_header(obj.sampling, obj.meta),
        }
        arrays["U"], arrays["S"] = obj.U, obj.S
    else:
        raise ArgumentError(f"cannot write a {type(obj).__name__}; expected a Btf, a LinearModel or a Basis")
    arrays["light"], arrays["view"] = obj.sampling.light, obj.sampling.view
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
        np.savez(fh, **cast("dict[str, Any]", arrays))  # the stubs read a key as allow_pickle
    return path


def _field(npz, path, key):
    if key not in npz.files:
        raise FormatError(f"{path}: missing array {key!r}")
    return npz[key]


def read_header(path: str | os.PathLike) -> dict:
    """The JSON header of a linbtf ``.npz`` without reading its arrays (what it holds: ``header["kind"]``).

    Raises
    ------
    FormatError
        Not a linbtf ``.npz``, or a header that is not a JSON object (:func:`read` names the details).
    """
    try:
        with np.load(path, allow_pickle=False) as npz:
            header = json.loads(bytes(_field(npz, path, _HEADER).astype(np.uint8)).decode("utf-8"))
    except LinbtfError:
        raise
    except Exception as exc:  # noqa: BLE001 -- zip, zlib, JSON and OS errors alike: not a readable header
        raise FormatError(f"{path}: no readable linbtf header ({exc})") from None
    if not isinstance(header, dict):
        raise FormatError(f"{path}: the linbtf header is not a JSON object")
    return header


def read(path: str | os.PathLike) -> Btf | LinearModel | Basis:
    """Read a BTF, model or basis written by :func:`write`.

    Raises
    ------
    FormatError
        A file that is not a linbtf archive, is truncated or corrupt, lacks a
        field, or holds inconsistent shapes; the message names file and field.
    NonFiniteError
        A BTF whose values hold NaN or Inf (the message names the file and the first entry).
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
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, RuntimeError, NotImplementedError, zlib.error) as exc:
        if isinstance(exc, LinbtfError):
            if isinstance(exc, FormatError):
                raise
            if isinstance(exc, NonFiniteError):  # NaN/Inf values: the content, not the format, is wrong
                raise NonFiniteError(f"{path}: {exc}") from None
            raise FormatError(f"{path}: {exc}") from None
        raise FormatError(f"{path}: corrupt or truncated archive ({exc})") from None


def decode(npz, path, header) -> Btf | LinearModel | Basis:
    """The object stored by :func:`encode`'s ``header`` and the arrays in ``npz``.

    ``npz`` is any mapping of names to arrays with a ``files`` list of its
    names (an open ``.npz``, or a view of a Zarr group); ``path`` names the
    source in error messages.
    """
    sh = header["sampling"]
    sampling = Sampling(_field(npz, path, "light"), _field(npz, path, "view"), grid=sh["grid"], name=sh["name"])
    if header["kind"] == "basis":
        return Basis(
            _field(npz, path, "U"),
            _field(npz, path, "S"),
            sampling,
            channel=header["channel"],
            color_model=header["color_model"],
            materials=list(header["materials"]),
            meta=header.get("meta", {}),
        )
    common = dict(
        sampling=sampling,
        shape=tuple(header["shape"]),
        color_model=header["color_model"],
        name=header["name"],
        meta=header.get("meta", {}),
    )
    if header["kind"] == "btf":
        return Btf(_field(npz, path, "data"), channels=tuple(header["channels"]), **common)
    if header["kind"] == "model":
        chans = {}
        for i, ch in enumerate(header["channels"]):
            spectrum = npz[f"spectrum{i}"] if f"spectrum{i}" in npz.files else None
            chans[ch] = ChannelModel(
                _field(npz, path, f"U{i}"),
                _field(npz, path, f"S{i}"),
                _field(npz, path, f"V{i}"),
                norm2=float(header["norm2"][ch]),
                spectrum=spectrum,
            )
        return LinearModel(chans, **common)
    raise FormatError(f"{path}: unknown content kind {header['kind']!r}")
