"""The RTI community's per-pixel files: PTM 1.2 (``.ptm``) and CHI's HSH ``.rti``.

Both store, per pixel and colour channel, the coefficients of a fixed function
of the light direction ``l = (l_x, l_y, l_z)`` (x to the right of the image, y
up, z towards the camera: the sample frame of an RTI ``.lp`` file), quantised
to bytes with a per-term scale and bias. The decoded value is the pixel's
display value (sRGB-encoded, 0-255 or 0-1), which a viewer shows as it is.

PTM 1.2 (Malzbender and Gelb, "Polynomial Texture Map (.ptm) File Format", HP Labs, version 1.2, 11/2001)
---------------------------------------------------------------------------------------------------------
ASCII header of newline-separated sections, then binary data (little endian)::

    PTM_1.2
    PTM_FORMAT_RGB | PTM_FORMAT_LRGB
    <width> <height>            (on one line or two)
    <6 floating-point scales>
    <6 integer biases>
    <data>

- coefficient ``a_k = (byte_k - bias_k) * scale_k``, k = 0..5, and the
  channel value ``C = a0 lu^2 + a1 lv^2 + a2 lu lv + a3 lu + a4 lv + a5``
  with ``(lu, lv) = (l_x, l_y)`` of the unit light vector, in 0-255;
- ``PTM_FORMAT_RGB``: three consecutive blocks (red, green, blue), each the
  6 coefficient bytes of every pixel;
- ``PTM_FORMAT_LRGB``: the 6 luminance coefficient bytes of every pixel,
  then the 3 colour bytes (R, G, B) of every pixel; the value is
  ``colour_c * L(lu, lv) / 255``;
- pixels in scan-line order from the **bottom** row up (the spec's origin is
  the lower left, as OpenGL textures), left to right within a row.

HSH ``.rti`` (Cultural Heritage Imaging's "universal RTI" written by its hshfitter, read by RTIViewer)
------------------------------------------------------------------------------------------------------
Lines starting with ``#`` are comments (the first is ``#HSH1.2``); then three
text lines (CHI's tools end them with CR LF), then binary little-endian data::

    3                          (RTI type: 3 = hemispherical harmonics)
    <width> <height> <bands>   (bands = 3 colour channels)
    <terms> <basis type> <element size>   (terms 4 or 9 = order 2 or 3; 2; 1 byte)
    float32[terms] scale, float32[terms] bias
    <data>: per pixel, per band, the ``terms`` coefficient bytes (terms innermost)

- coefficient ``c_t = byte_t / 255 * scale_t + bias_t``, the channel value
  ``sum_t c_t H_t(theta, phi)`` in 0-1;
- pixels row by row from the **top** row (unlike PTM);
- ``H_t`` is RTIViewer's hemispherical-harmonics basis (:func:`hsh_rti_basis`,
  the order OpenLIME's ``hsh`` type uses too), ``theta = acos(l_z)``,
  ``phi = atan2(l_y, l_x)``.

The two formats share one home for their fit: :func:`linbtf.acquisition.sparse.baselines.light_fit_operator`,
the per-pixel least squares of linbtf's PTM and HSH baselines (``linbtf evaluate``).

Reading gives a :class:`RtiFile` (header facts and dequantised coefficients),
whose :meth:`RtiFile.evaluate` relights it at any light, and
:func:`read_rti_btf` samples it at a stated dome of lights as a one-view
:class:`~linbtf.btf.Btf` in linear RGB, which every verb reads.

References
----------
.. [1] T. Malzbender, D. Gelb, H. Wolters, "Polynomial texture maps", SIGGRAPH 2001.
.. [2] T. Malzbender, D. Gelb, "Polynomial Texture Map (.ptm) File Format", HP Laboratories, 2001.
.. [3] P. Gautron, J. Krivanek, S. Pattanaik, K. Bouatouch, "A novel hemispherical basis for accurate
   and efficient rendering", EGSR 2004 (the HSH functions).
.. [4] Cultural Heritage Imaging, RTIBuilder / hshfitter and RTIViewer (the ``.rti`` container).
"""

from __future__ import annotations

import dataclasses
import os
import struct
from pathlib import Path

import numpy as np

from .._atomic import atomic_write
from ..errors import FormatError, ShapeError

__all__ = [
    "RtiFile",
    "PTM_FORMATS",
    "HSH_TERMS",
    "is_ptm",
    "is_hsh",
    "read_rti",
    "read_rti_btf",
    "rti_header",
    "sample_linear",
    "encode_ptm",
    "encode_hsh",
    "write_ptm",
    "write_hsh",
    "write_encoded",
    "decode_rti",
    "hsh_rti_basis",
    "ptm_rti_basis",
    "dome_lights",
    "MAX_SIDE",
]

#: The PTM 1.2 layouts linbtf reads and writes (uncompressed).
PTM_FORMATS = ("PTM_FORMAT_RGB", "PTM_FORMAT_LRGB")
#: HSH term counts linbtf reads and writes (orders 2 and 3).
HSH_TERMS = (4, 9)
#: Largest width or height accepted from a header (before anything is allocated).
MAX_SIDE = 1 << 16


def ptm_rti_basis(light) -> np.ndarray:
    """The PTM functions ``lu^2, lv^2, lu lv, lu, lv, 1`` at light directions, shape (d, 6)."""
    from ..acquisition.sparse.baselines import ptm_basis

    return ptm_basis(light)


def hsh_rti_basis(light, terms: int) -> np.ndarray:
    """RTIViewer's hemispherical harmonics (4 or 9 terms) at unit light directions, shape (d, terms).

    With ``c = cos theta``, ``s = sqrt(c - c^2)``: ``1/sqrt(2 pi)``,
    ``sqrt(6/pi) cos(phi) s``, ``sqrt(3/(2 pi)) (2c - 1)``, ``sqrt(6/pi) sin(phi) s``, and for 9 terms
    ``sqrt(30/pi) cos(2 phi) (c^2 - c)``, ``sqrt(30/pi) cos(phi) (2c - 1) s``,
    ``sqrt(5/(2 pi)) (6c^2 - 6c + 1)``, ``sqrt(30/pi) sin(phi) (2c - 1) s``, ``sqrt(30/pi) sin(2 phi) (c^2 - c)``.
    They span the same functions as :func:`linbtf.acquisition.sparse.baselines.hsh_basis` of order 2 or 3
    (another order, signs and scale), so a fit predicts the same values in either.
    """
    if terms not in HSH_TERMS:
        raise ShapeError(f"HSH files with {terms} terms are not supported (only {HSH_TERMS})")
    L = np.asarray(light, dtype=np.float64).reshape(-1, 3)
    c = np.clip(L[:, 2], 0.0, 1.0)
    phi = np.arctan2(L[:, 1], L[:, 0])
    s = np.sqrt(np.maximum(c - c * c, 0.0))
    cols = [
        np.full_like(c, 1 / np.sqrt(2 * np.pi)),
        np.sqrt(6 / np.pi) * np.cos(phi) * s,
        np.sqrt(3 / (2 * np.pi)) * (2 * c - 1),
        np.sqrt(6 / np.pi) * np.sin(phi) * s,
    ]
    if terms == 9:
        k = np.sqrt(30 / np.pi)
        cols += [
            k * np.cos(2 * phi) * (c * c - c),
            k * np.cos(phi) * (2 * c - 1) * s,
            np.sqrt(5 / (2 * np.pi)) * (6 * c * c - 6 * c + 1),
            k * np.sin(phi) * (2 * c - 1) * s,
            k * np.sin(2 * phi) * (c * c - c),
        ]
    return np.stack(cols, axis=1)


def dome_lights() -> np.ndarray:
    """The lights a PTM/HSH file is sampled at as a BTF: rings at theta 0, 15, ..., 75 degrees.

    1, 6, 12, 18, 24 and 30 lights (91 in all), azimuths evenly spaced from 0; shape (91, 3).
    """
    out = []
    for ring, count in enumerate((1, 6, 12, 18, 24, 30)):
        theta = np.radians(15.0 * ring)
        phi = 2 * np.pi * np.arange(count) / count
        out.append(
            np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.full(count, np.cos(theta))], axis=1)
        )
    return np.concatenate(out)


def dome_name(fmt: str, lights: int) -> str:
    """The sampling name of a file of ``fmt`` read at ``lights`` lights (``ptm-dome-91``, ``hsh-dome-91``)."""
    return f"{'hsh' if fmt == 'HSH' else 'ptm'}-dome-{lights}"


@dataclasses.dataclass
class RtiFile:
    """A decoded ``.ptm`` or ``.rti`` file.

    Attributes
    ----------
    format : str
        ``"PTM_FORMAT_RGB"``, ``"PTM_FORMAT_LRGB"`` or ``"HSH"``.
    width, height : int
    coefficients : ndarray, shape (height, width, C, T), float32
        Dequantised coefficients (8-bit data: float32 holds them to 1e-7), rows top-down: C = 3 channels (RGB PTM, HSH) or
        1 (the luminance of LRGB), T = 6 (PTM) or 4/9 (HSH).
    color : ndarray or None, shape (height, width, 3), float32
        LRGB only: the colour bytes.
    scale, bias : list
        The header's per-term values (PTM bias: integers).
    path : str
    """

    format: str
    width: int
    height: int
    coefficients: np.ndarray
    color: np.ndarray | None
    scale: list
    bias: list
    path: str

    @property
    def terms(self) -> int:
        return int(self.coefficients.shape[3])

    def basis(self, light) -> np.ndarray:
        """The file's functions of the light at directions ``light`` (d, 3): shape (d, T)."""
        if self.format == "HSH":
            return hsh_rti_basis(light, self.terms)
        return ptm_rti_basis(light)

    def evaluate(self, light) -> np.ndarray:
        """Display values in [0, 1] (sRGB-encoded, as the viewers show them, unclipped) at ``light``.

        Parameters
        ----------
        light : array_like, shape (3,) or (d, 3)

        Returns
        -------
        ndarray, shape (height, width, 3) or (d, height, width, 3), float64
        """
        L = np.asarray(light, dtype=np.float64)
        F = self.basis(L.reshape(-1, 3))  # (d, T)
        with np.errstate(over="ignore", invalid="ignore"):
            v = np.einsum("dt,hwct->dhwc", F, self.coefficients)
            if self.format == "PTM_FORMAT_LRGB":
                v = v * self.color[None] / 255.0  # colour_c * L / 255
        if not np.isfinite(v).all():
            raise FormatError(f"{self.path}: its scale and bias decode to values that are not finite")
        if self.format != "HSH":
            v = v / 255.0
        return v[0] if L.ndim == 1 else v

    def header(self) -> dict:
        """The header facts as ``linbtf info`` shows them."""
        return {
            "format": self.format,
            "width": self.width,
            "height": self.height,
            "terms": self.terms,
            "scale": [float(s) for s in self.scale],
            "bias": [float(b) if self.format == "HSH" else int(b) for b in self.bias],
        }


def is_ptm(path) -> bool:
    with open(path, "rb") as fh:
        return fh.read(7) == b"PTM_1.2"


def is_hsh(path) -> bool:
    with open(path, "rb") as fh:
        return fh.read(7) == b"#HSH1.2"


def _lines(raw: bytes, start: int, count: int, path, what: str, *, comments: bool) -> tuple[list[str], int]:
    """``count`` text lines of ``raw`` from ``start`` (``#`` lines skipped if ``comments``), and the offset after."""
    out, pos = [], start
    while len(out) < count:
        end = raw.find(b"\n", pos, pos + 4096)
        if end < 0:
            raise FormatError(f"{path}: the header ends before its {what}")
        line = raw[pos:end].rstrip(b"\r ").decode("ascii", errors="replace")
        pos = end + 1
        if comments and line.startswith("#"):
            continue
        out.append(line)
    return out, pos


def _int(token: str, path, what: str) -> int:
    try:
        return int(token)
    except ValueError:
        raise FormatError(f"{path}: {what} {token!r} is not an integer") from None


def _size(w: int, h: int, path) -> None:
    if not (1 <= w <= MAX_SIDE and 1 <= h <= MAX_SIDE):
        raise FormatError(f"{path}: image size {w} x {h} outside 1 .. {MAX_SIDE}")


def _read_ptm(raw: bytes, path, *, header_only: bool = False):
    (version, fmt), pos = _lines(raw, 0, 2, path, "format line", comments=False)
    if version.strip() != "PTM_1.2":
        raise FormatError(f"{path}: version {version.strip()!r}; linbtf reads PTM_1.2")
    fmt = fmt.strip()
    if fmt not in PTM_FORMATS:
        raise FormatError(
            f"{path}: format {fmt!r} is not supported (linbtf reads {', '.join(PTM_FORMATS)}; "
            "the JPEG, LUT and LUM variants are not)"
        )
    tokens: list[str] = []
    while len(tokens) < 14:  # width, height, 6 scales, 6 biases: any line breaks between them
        (line,), pos = _lines(raw, pos, 1, path, "size, scale and bias", comments=False)
        tokens += line.split()
    if len(tokens) != 14:
        raise FormatError(f"{path}: the size, scale and bias lines hold {len(tokens)} values, not 2 + 6 + 6")
    w, h = _int(tokens[0], path, "width"), _int(tokens[1], path, "height")
    _size(w, h, path)
    try:
        scale = np.array([float(t) for t in tokens[2:8]])
    except ValueError:
        raise FormatError(f"{path}: a scale in {tokens[2:8]} is not a number") from None
    if not np.isfinite(scale).all():
        raise FormatError(f"{path}: the scales {tokens[2:8]} are not finite")
    bias = [_int(t, path, "bias") for t in tokens[8:14]]
    if not all(-(2**31) <= b < 2**31 for b in bias):
        raise FormatError(f"{path}: a bias in {tokens[8:14]} is outside the 32-bit integers")
    bias = np.array(bias, dtype=np.int64)
    m = w * h
    need = m * (18 if fmt == "PTM_FORMAT_RGB" else 9)
    data = np.frombuffer(raw, dtype=np.uint8, offset=pos)
    if data.size != need:
        raise FormatError(f"{path}: {data.size} data bytes after the header, {fmt} of {w} x {h} holds {need}")
    if header_only:
        return {
            "format": fmt,
            "width": w,
            "height": h,
            "terms": 6,
            "scale": scale.tolist(),
            "bias": [int(b) for b in bias],
        }
    a = data[: m * 6 * (3 if fmt == "PTM_FORMAT_RGB" else 1)].astype(np.float32)
    if fmt == "PTM_FORMAT_RGB":
        q = a.reshape(3, h, w, 6).transpose(1, 2, 0, 3)  # block per channel
        color = None
    else:
        q = a.reshape(1, h, w, 6).transpose(1, 2, 0, 3)
        color = data[m * 6 :].reshape(h, w, 3).astype(np.float32)[::-1].copy()
    with np.errstate(over="ignore", invalid="ignore"):  # a scale beyond float32: refused at evaluation
        coef = ((q - bias.astype(np.float32)) * scale.astype(np.float32))[::-1].copy()  # bottom row first
    return RtiFile(fmt, w, h, coef, color, scale.tolist(), bias.tolist(), str(path))


def _read_hsh(raw: bytes, path, *, header_only: bool = False):
    (kind, size, basis), pos = _lines(raw, 0, 3, path, "three header lines", comments=True)
    if kind.strip() != "3":
        raise FormatError(f"{path}: RTI type {kind.strip()!r}; linbtf reads type 3 (HSH)")
    size_t, basis_t = size.split(), basis.split()
    if len(size_t) != 3 or len(basis_t) != 3:
        raise FormatError(f"{path}: the size line {size!r} and the basis line {basis!r} must hold three integers")
    w, h, bands = (_int(t, path, "size value") for t in size_t)
    terms, _basis_type, elem = (_int(t, path, "basis value") for t in basis_t)
    _size(w, h, path)
    if bands != 3:
        raise FormatError(f"{path}: {bands} bands; linbtf reads 3 (RGB)")
    if terms not in HSH_TERMS:
        raise FormatError(f"{path}: {terms} HSH terms; linbtf reads {' or '.join(map(str, HSH_TERMS))}")
    if elem != 1:
        raise FormatError(f"{path}: element size {elem}; linbtf reads 1-byte coefficients")
    head = raw[pos : pos + 8 * terms]
    if len(head) < 8 * terms:
        raise FormatError(f"{path}: the file ends inside its scale and bias")
    vals = np.array(struct.unpack(f"<{2 * terms}f", head), dtype=np.float64)
    if not np.isfinite(vals).all():
        raise FormatError(f"{path}: a scale or bias is not finite")
    scale, bias = vals[:terms], vals[terms:]
    data = np.frombuffer(raw, dtype=np.uint8, offset=pos + 8 * terms)
    need = w * h * 3 * terms
    if data.size != need:
        raise FormatError(f"{path}: {data.size} data bytes after the header, {w} x {h} x 3 x {terms} expected")
    if header_only:
        return {
            "format": "HSH",
            "width": w,
            "height": h,
            "terms": terms,
            "scale": scale.tolist(),
            "bias": bias.tolist(),
        }
    with np.errstate(over="ignore", invalid="ignore"):  # a scale beyond float32: refused at evaluation
        coef = data.reshape(h, w, 3, terms).astype(np.float32) * (scale / 255.0).astype(np.float32) + bias.astype(
            np.float32
        )
    return RtiFile("HSH", w, h, coef, None, scale.tolist(), bias.tolist(), str(path))


def _parse(path, header_only: bool):
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise FormatError(f"{path}: cannot read ({exc.strerror})") from None
    return _decode(raw, path, header_only)


def decode_rti(raw: bytes, *, name: str = "<bytes>") -> RtiFile:
    """:func:`read_rti` of a file's bytes (``name`` in errors): what a viewer decodes from them.

    The writer scores the file it is about to write by it (:func:`linbtf.workflows.rtifiles.write_rti_file`).
    """
    return _decode(bytes(raw), name, False)


def _decode(raw: bytes, path, header_only: bool):
    if raw.startswith(b"PTM_1."):
        return _read_ptm(raw, path, header_only=header_only)
    if raw.startswith(b"#HSH1.2"):
        return _read_hsh(raw, path, header_only=header_only)
    raise FormatError(f"{path}: neither a PTM 1.2 nor an HSH .rti file (first bytes {raw[:8]!r})")


def read_rti(path: str | os.PathLike) -> RtiFile:
    """Read a ``.ptm`` (PTM 1.2, RGB or LRGB) or ``.rti`` (HSH) file, recognised by its first bytes.

    Raises
    ------
    FormatError
        Another format, or a header or size that does not hold (naming the field).
    """
    return _parse(path, False)


def rti_header(path: str | os.PathLike) -> dict:
    """The header of a ``.ptm`` / ``.rti`` file (:meth:`RtiFile.header`'s fields), its size checked,
    its coefficients not decoded."""
    return _parse(path, True)


def sample_linear(evaluate, lights: np.ndarray, m: int, path) -> tuple[np.ndarray, int]:
    """Display values of a per-pixel file at ``lights`` as BTF data: linear RGB, (3, d, m) float32.

    ``evaluate(light)`` gives one light's display values (h, w, 3) in 0-1 of the file at ``path`` (named
    in errors); they are decoded from
    sRGB one light at a time (the peak memory is the float32 result), negatives set to 0.

    Returns
    -------
    data : ndarray, shape (3, d, m), float32
    negative_count : int
    """
    from ..color import srgb_decode

    data = np.empty((3, len(lights), m), dtype=np.float32)
    neg = 0
    for i, light in enumerate(lights):
        v = evaluate(light).reshape(m, 3)
        neg += int((v < 0).sum())
        with np.errstate(over="ignore"):
            data[:, i] = srgb_decode(np.maximum(v, 0.0)).T
    if not np.isfinite(data).all():
        raise FormatError(f"{path}: decodes to values beyond float32 (its scale and bias)")
    return data, neg


def read_rti_btf(path: str | os.PathLike, *, lights=None, max_bytes: int | None = None):
    """A ``.ptm``/``.rti`` file sampled at ``lights`` as a one-view BTF in linear RGB.

    Parameters
    ----------
    path : path-like
    lights : array_like, shape (d, 3), optional
        Unit light directions (default :func:`dome_lights`, 91 lights).
    max_bytes : int, optional
        Refuse a BTF larger than this (3 x d x pixels float32).

    Returns
    -------
    Btf
        ``color_model="rgb"``: the display values decoded from sRGB, negatives (a
        polynomial below zero at a grazing light) set to 0 and counted in
        ``meta["negative_count"]``; the header in ``meta["rti"]``.
    """
    from ..btf import Btf
    from ..sampling import Sampling

    f = read_rti(path)
    L = dome_lights() if lights is None else np.asarray(lights, dtype=np.float64).reshape(-1, 3)
    nbytes = 3 * len(L) * f.width * f.height * 4
    if max_bytes is not None and nbytes > max_bytes:
        raise FormatError(
            f"{path}: {f.width} x {f.height} pixels at {len(L)} lights is {nbytes / 2**30:.1f} GiB "
            f"as a BTF, over the {max_bytes / 2**30:.1f} GiB limit; use linbtf.io.rti.read_rti "
            "and RtiFile.evaluate per light"
        )
    data, neg = sample_linear(f.evaluate, L, f.height * f.width, path)
    sampling = Sampling(L, np.tile([0.0, 0.0, 1.0], (len(L), 1)), grid=(len(L), 1), name=dome_name(f.format, len(L)))
    meta = {
        "layout": "photometric-stereo",
        "source": str(path),
        "rti": f.header(),
        "negative_count": neg,
        "encoding": "srgb",
        "image_shape": [f.height, f.width],
        "frame": "sample (z = normal)",
    }
    return Btf(data, sampling, (f.height, f.width), color_model="rgb", name=Path(path).stem, meta=meta)


# -- writing ---------------------------------------------------------------------------------------


def _ptm_quantise(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bytes, scales and integer biases of coefficients ``a`` (..., 6): ``a = (byte - bias) * scale``."""
    flat = a.reshape(-1, 6)
    lo = np.minimum(flat.min(axis=0), 0.0)
    hi = np.maximum(flat.max(axis=0), 0.0)
    scale = np.maximum(hi - lo, 1e-12) / 254.0  # one step of slack for the rounded bias
    bias = np.clip(np.rint(-lo / scale), 0, 255).astype(np.int64)
    q = np.clip(np.rint(a / scale + bias), 0, 255).astype(np.uint8)
    return q, scale, bias


def encode_ptm(coefficients, *, color=None) -> bytes:
    """The bytes of a PTM 1.2 file.

    Parameters
    ----------
    coefficients : ndarray, shape (h, w, 3, 6) or (h, w, 1, 6)
        Rows top-down; 3 channels: ``PTM_FORMAT_RGB``; 1 (luminance) with ``color``:
        ``PTM_FORMAT_LRGB``. Values in 0-255 units.
    color : ndarray, shape (h, w, 3), optional
        LRGB colour, 0-255 (rounded to bytes).
    """
    a = np.asarray(coefficients, dtype=np.float64)
    if a.ndim != 4 or a.shape[3] != 6 or a.shape[2] not in (1, 3) or (a.shape[2] == 1) != (color is not None):
        raise ShapeError(f"PTM coefficients must be (h, w, 3, 6), or (h, w, 1, 6) with a colour, got {a.shape}")
    if not np.isfinite(a).all():
        raise ShapeError("PTM coefficients must be finite")
    h, w = a.shape[:2]
    q, scale, bias = _ptm_quantise(a)
    fmt = "PTM_FORMAT_RGB" if color is None else "PTM_FORMAT_LRGB"
    head = (
        f"PTM_1.2\n{fmt}\n{w}\n{h}\n"
        + " ".join(f"{s:.9g}" for s in scale)
        + "\n"
        + " ".join(str(int(b)) for b in bias)
        + "\n"
    ).encode("ascii")
    body = q[::-1].transpose(2, 0, 1, 3).tobytes()  # bottom row first; a block per channel
    if color is not None:
        c = np.asarray(color, dtype=np.float64)
        if c.shape != (h, w, 3):
            raise ShapeError(f"the LRGB colour must be ({h}, {w}, 3), got {c.shape}")
        body += np.clip(np.rint(c), 0, 255).astype(np.uint8)[::-1].tobytes()
    return head + body


def encode_hsh(coefficients) -> bytes:
    """The bytes of an HSH ``.rti`` file of ``coefficients`` (h, w, 3, T), rows top-down, values in 0-1 units."""
    a = np.asarray(coefficients, dtype=np.float64)
    if a.ndim != 4 or a.shape[2] != 3 or a.shape[3] not in HSH_TERMS:
        raise ShapeError(f"HSH coefficients must be (h, w, 3, 4 or 9), got {a.shape}")
    if not np.isfinite(a).all():
        raise ShapeError("HSH coefficients must be finite")
    h, w, _, T = a.shape
    flat = a.reshape(-1, T)
    lo, hi = flat.min(axis=0), flat.max(axis=0)
    scale = np.maximum(hi - lo, 1e-12).astype(np.float32)
    bias = lo.astype(np.float32)
    q = np.clip(np.rint((a - bias) / scale * 255.0), 0, 255).astype(np.uint8)
    head = f"#HSH1.2\r\n3\r\n{w} {h} 3\r\n{T} 2 1\r\n".encode("ascii")
    return head + struct.pack(f"<{T}f", *scale) + struct.pack(f"<{T}f", *bias) + q.tobytes()


def write_encoded(path, data: bytes) -> Path:
    """Write a ``.ptm``/``.rti`` file's bytes (:func:`encode_ptm`, :func:`encode_hsh`) to ``path`` atomically."""
    with atomic_write(path) as fh:
        fh.write(data)
    return Path(path)


def write_ptm(path, coefficients, *, color=None) -> Path:
    """Write :func:`encode_ptm`'s bytes to ``path`` atomically."""
    return write_encoded(path, encode_ptm(coefficients, color=color))


def write_hsh(path, coefficients) -> Path:
    """Write :func:`encode_hsh`'s bytes to ``path`` atomically."""
    return write_encoded(path, encode_hsh(coefficients))
