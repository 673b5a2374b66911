"""Hand-built UBO2014 .btf byte sequences, straight from docs/ubo2014-format.md.

Independent of linbtf.io.ubo: every field is packed here with struct, in the
order and types of the format note, so that the reader and the writer are
tested against the spec rather than against each other.
"""

from __future__ import annotations

import struct

import numpy as np

SCALAR = {2: "<f2", 4: "<f4", 8: "<f8"}


def meta_block(
    version=4,
    names=("R", "G", "B"),
    xml=b"",
    setup=b"hand-built",
    ppmm=10.0,
    rgb_scale=(1.0, 1.0, 1.0),
    cosine=0,
    size_delta=0,
) -> bytes:
    """Section 2; ``size_delta`` corrupts the stated size."""
    body = struct.pack("<I", version)
    body += setup.ljust(80, b"\0") + b"sensor".ljust(80, b"\0") + b"led".ljust(80, b"\0")
    body += struct.pack("<f", ppmm) + struct.pack("<3f", *rgb_scale)
    if version > 1:
        body += struct.pack("<I", cosine)
    if version > 2:
        body += struct.pack("<I", len(xml)) + xml
    if version > 3:
        body += struct.pack("<I", len(names))
        for n in names:
            b = n.encode()
            body += struct.pack("<I", len(b)) + b
    return struct.pack("<I", 4 + len(body) + size_delta) + body


def sampling_block(light_angles, view_angles, per_view_lights=None) -> bytes:
    """Section 3: nV, then per view (theta, phi) and its light list."""
    out = struct.pack("<I", len(view_angles))
    for v, (tv, pv) in enumerate(view_angles):
        lights = light_angles if per_view_lights is None else per_view_lights[v]
        out += struct.pack("<2f", tv, pv) + struct.pack("<I", len(lights))
        for tl, pl in lights:
            out += struct.pack("<2f", tl, pl)
    return out


def factor_block(U, SxV, S, scalar=4, with_scalar_byte=True, rows=None, cols=None, k=None) -> bytes:
    """Section 5 per channel: (u8 s,) u32 k, u32 rows, u32 cols, S, U (R x k), SxV (Q x k)."""
    U, SxV, S = np.asarray(U), np.asarray(SxV), np.asarray(S)
    k = U.shape[1] if k is None else k
    out = struct.pack("<B", scalar) if with_scalar_byte else b""
    out += struct.pack("<III", k, U.shape[0] if rows is None else rows, SxV.shape[0] if cols is None else cols)
    dt = SCALAR[scalar]
    return out + S.astype(dt).tobytes() + U.astype(dt).tobytes() + SxV.astype(dt).tobytes()


def dfmf(
    channels,
    light_angles,
    view_angles,
    W,
    H,
    *,
    color_model=0,
    mean=(0, 0, 0),
    matrix=np.eye(3),
    names=None,
    version=4,
    scalar=4,
    kmax=None,
    rotations=(),
    xml=b"",
    trailing=b"",
    signature=b"!DFMF08FCR",
    cosine=0,
) -> bytes:
    """A whole DFMF file; ``channels`` is a list of (U, SxV, S)."""
    names = names or (("R", "G", "B") if len(channels) == 3 else tuple(f"c{i}" for i in range(len(channels))))
    out = signature + meta_block(version, names, xml, cosine=cosine) + sampling_block(light_angles, view_angles)
    out += struct.pack("<II", W, H)
    out += struct.pack("<I", len(rotations)) + b"".join(np.asarray(r, "<f4").tobytes() for r in rotations)
    kmax = max(np.asarray(c[0]).shape[1] for c in channels) if kmax is None else kmax
    out += struct.pack("<Ii", kmax, color_model) + np.asarray(mean, "<f4").tobytes()
    out += np.asarray(matrix, "<f4").reshape(9).tobytes()
    for U, SxV, S in channels:
        out += factor_block(U, SxV, S, scalar)
    return out + trailing


def fmf(
    U,
    SxV,
    S,
    light_angles,
    view_angles,
    W,
    H,
    *,
    signature=b"!FMF12FCER",
    header_version=2,
    drr=0,
    height_map=None,
    scalar=4,
    names=("R", "G", "B"),
    version=4,
) -> bytes:
    """An FMF file (section 6): one factorisation, rows = C x nL x nV, channel fastest."""
    out = signature + meta_block(version, names) + sampling_block(light_angles, view_angles)
    out += struct.pack("<II", W, H)
    if signature.endswith(b"R"):
        out += struct.pack("<I", 0)
    if signature == b"!FMF12FCER":
        out += struct.pack("<B", header_version)
        if header_version >= 1:
            out += struct.pack("<I", drr)
        if header_version >= 2:
            if height_map is None:
                out += struct.pack("<II", 0, 0)
            else:
                hm = np.asarray(height_map)
                out += struct.pack("<II", hm.shape[1], hm.shape[0]) + hm.astype("<f2").tobytes()
    out += struct.pack("<I", np.asarray(U).shape[1])
    return out + factor_block(U, SxV, S, scalar)
