"""Writing any :class:`~linbtf.model.LinearModel` as a DFMF ``.btf`` file, atomically.

Each channel's factors are stored as ``U`` (R x k) and ``SxV = V diag(S)``
(Q x k) in half or single precision (format note, sections 1-5); the meta
block's XML field records linbtf's colour model and version, so that
:func:`~.header.open_btf` reads the channels back as they were.

References
----------
.. [1] docs/ubo2014-format.md.
.. [2] den Brok, Weinmann, Klein, "Linear models for material BTFs and possible
   applications", MAM 2015 (the per-channel factorisation, section 3.1).
"""

from __future__ import annotations

import os
import struct
import xml.sax.saxutils
from pathlib import Path

import numpy as np

from ... import color
from ..._atomic import atomic_write
from ...btf import cosine_in_data
from ...errors import ArgumentError, DtypeError, SamplingError, ShapeError
from ...model import LinearModel
from ...sampling import Sampling, cartesian_to_spherical
from ...version import __version__
from . import layout
from .layout import COLOR_MODEL_IDS, ID_OF_LINBTF_MODEL, META_VERSION, SCALARS

__all__ = ["write_dfmf"]


def _padded(text: str, what: str) -> bytes:
    raw = text.encode("utf-8")
    if len(raw) > 80:
        raise ShapeError(f"DFMF meta field {what} is {len(raw)} bytes; at most 80 fit")
    return raw.ljust(80, b"\0")


def _meta_block(names, xml: str, meta: dict, *, cosine: bool) -> bytes:
    body = [struct.pack("<I", META_VERSION)]
    body.append(_padded(str(meta.get("measurement_setup", "")), "measurement_setup"))
    body.append(_padded(str(meta.get("image_sensor", "")), "image_sensor"))
    body.append(_padded(str(meta.get("light_source", "")), "light_source"))
    body.append(struct.pack("<f", float(meta.get("ppmm", 0.0))))
    body.append(struct.pack("<3f", *[float(v) for v in meta.get("rgb_scale", (1.0, 1.0, 1.0))]))
    body.append(struct.pack("<I", int(cosine)))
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
        raise SamplingError(f"DFMF needs a tensor-product sampling (grid nL x nV); {s.name!r} is a list of pairs")
    nl, nv = s.grid
    lights = s.light.reshape(nv, nl, 3)
    views = s.view.reshape(nv, nl, 3)
    if not (
        np.array_equal(lights, np.broadcast_to(lights[:1], lights.shape))
        and np.array_equal(views, np.broadcast_to(views[:, :1], views.shape))
    ):
        raise SamplingError(
            f"DFMF needs the same light list for every view; sampling {s.name!r} "
            "is not a tensor product in row order light + nL * view"
        )
    lt, lp = cartesian_to_spherical(lights[0])
    vt, vp = cartesian_to_spherical(views[:, 0])
    light_block = struct.pack("<I", nl) + np.stack([lt, lp], axis=1).astype("<f4").tobytes()
    out = [struct.pack("<I", nv)]
    for v in range(nv):
        out.append(struct.pack("<2f", vt[v], vp[v]))
        out.append(light_block)
    return b"".join(out)


def _linbtf_xml(model: LinearModel, color_model: str) -> str:
    """linbtf's own fields in the XML field: what a .npz holds that DFMF has no field for (read back by
    :func:`linbtf.io.ubo.layout.linbtf_fields`): name, colour model, channels, sampling name, and the
    model's metadata (kind, seed, provenance, masked pixels) but its per-pixel flags."""
    import json

    from ..npz import jsonable

    q = xml.sax.saxutils.quoteattr
    meta = {k: v for k, v in model.meta.items() if k not in layout.XML_META_SKIP}
    return (
        f"<linbtf version={q(__version__)} name={q(model.name)} color_model={q(color_model)} "
        f"channels={q(','.join(model.channel_names))} sampling={q(model.sampling.name)} "
        f"meta={q(json.dumps(jsonable(meta)))}/>"
    )


def write_dfmf(path: str | os.PathLike, model: LinearModel, *, dtype: str = "half") -> Path:
    """Write a :class:`LinearModel` as a DFMF ``.btf`` file (format note, sections 1-5), atomically.

    Each channel is stored as ``U`` (R x k) and ``SxV = V diag(S)`` (Q x k),
    with S as the informational singular values. The colour model id is 0, 1
    or 11 for linbtf's ``rgb``, ``yuv``, ``ubo2014``; a model read from a
    file with another id (``meta["ubo_color_model"]``, 3 channels) keeps
    it, mean and matrix included; any other ``custom`` model is written with
    id 0 and its channel names (meta block version 4), and the XML field
    records linbtf's colour model and version. The cosine flag (meta block)
    is :func:`linbtf.btf.cosine_in_data` of the model's ``meta``. Models of a subset of a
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
        range (65504; use ``dtype="single"``).
    DtypeError
        ``dtype`` is neither ``"half"`` nor ``"single"``.
    """
    if not isinstance(model, LinearModel):
        raise ArgumentError(f"write_dfmf needs a LinearModel, got {type(model).__name__}")
    scalars = {"half": 2, "single": 4}
    if dtype not in scalars:
        raise DtypeError(f"DFMF dtype must be 'half' or 'single', got {dtype!r}")
    s = scalars[dtype]
    np_dtype = np.dtype(SCALARS[s])
    names = list(model.channel_names)
    cm_name = model.color_model
    ubo_id = model.meta.get("ubo_color_model") if isinstance(model.meta, dict) else None
    mean, matrix = np.zeros(3), np.eye(3)
    if cm_name in ID_OF_LINBTF_MODEL and set(names) <= set(color.COLOR_MODELS[cm_name]):
        cm = ID_OF_LINBTF_MODEL[cm_name]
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
    # The cosine flag says what the data is (linbtf.btf.cosine_in_data: recorded by every importer and
    # reader, included where nothing is recorded), not what some other file's header said.
    header = [
        b"!DFMF08FCR",
        _meta_block(names, _linbtf_xml(model, cm_name), ubo_meta, cosine=cosine_in_data(model.meta)),
        _sampling_bytes(model.sampling),
        struct.pack("<II", w, h),
        struct.pack("<I", 0),
    ]
    kmax = max(cm_.rank for cm_ in model.channels.values())
    header.append(
        struct.pack("<Ii", kmax, cm)
        + np.asarray(mean, "<f4").tobytes()
        + np.asarray(matrix, "<f4").reshape(9).tobytes()
    )
    top = float(np.finfo(np_dtype).max)

    def encoded(a: np.ndarray, what: str) -> bytes:
        a = np.asarray(a, dtype=np.float64)
        big = np.abs(a) > top
        if big.any():
            raise ShapeError(
                f"{what}: {int(big.sum())} value(s) beyond the {dtype} range (max |v| "
                f"{float(np.abs(a).max()):.6g} > {top:.6g}); write with dtype='single'"
            )
        return a.astype(np_dtype).tobytes()

    path = Path(path)
    with atomic_write(path) as fh:
        fh.write(b"".join(header))
        for ch, cmod in model.channels.items():
            k = cmod.rank
            fh.write(struct.pack("<BIII", s, k, R, Q))
            fh.write(encoded(cmod.S, f"channel {ch!r}: S"))
            fh.write(encoded(cmod.U, f"channel {ch!r}: U"))
            step = max(1, layout.CHUNK_VALUES // max(1, k))
            for r0 in range(0, Q, step):
                fh.write(encoded(cmod.V[r0 : r0 + step] * cmod.S, f"channel {ch!r}: SxV"))
    return path
