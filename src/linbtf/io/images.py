"""Decoding single images into linear radiance, with the encoding stated.

One home for what every image-based reader (:mod:`.psm`, :mod:`.imagesets`)
needs: read one file into a float array, undo its transfer function, and
flag the values the sensor clipped.

Encodings
---------
``"srgb"``
    8- or 16-bit integers through the sRGB transfer function (IEC 61966-2-1);
    decoded with its exact inverse to linear values in [0, 1]. This is the
    assumption for JPEG/PNG/TGA files whose encoding is not stated.
``"gamma2.2"``
    Integers through a pure power curve, ``(v / (2**bits - 1)) ** 2.2``: how
    other BTF tools read the Bonn database's JPEGs. It is darker than sRGB in
    the shadows (sRGB has a linear toe: 28 % at code 32, 7 % at code 64) and
    within 2.5 % above mid grey, so the choice is stated, never guessed
    silently.
``"linear"``
    Integers scaled to [0, 1] (``v / (2**bits - 1)``) without a curve.
``"auto"``
    ``srgb`` for 8-bit files, ``linear`` for 16-bit ones (16-bit captures --
    photometric-stereo sets, raw conversions -- are linear by convention; an
    8-bit file is display-encoded). The returned encoding says which.

16-bit PNG files are read at 16 bits through OpenCV (Pillow cuts 16-bit RGB
to 8 bits); they need the optional ``photos`` extra
(``pip install 'linbtf[photos]'``).

``"float"``
    Radiance HDR (``.hdr``) and OpenEXR (``.exr``) files: already linear,
    unbounded; nothing is clamped. They need the optional ``hdr`` extra
    (``pip install 'linbtf[hdr]'``).

Saturation: an integer value equal to the format's maximum (255 for 8-bit) in
any channel marks that pixel as *saturated*: its true radiance is unknown
(at least the decoded value). The flags are returned, never repaired.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..color import srgb_decode
from ..errors import FormatError, NonFiniteError

__all__ = ["read_image", "IMAGE_SUFFIXES", "HDR_SUFFIXES", "ENCODINGS"]

#: Integer image files read through Pillow.
IMAGE_SUFFIXES = (".png", ".tga", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".ppm", ".pgm")
#: Floating-point image files (optional extra ``hdr``).
HDR_SUFFIXES = (".hdr", ".exr")
ENCODINGS = ("srgb", "gamma2.2", "linear", "auto")
#: The exponent of the ``gamma2.2`` encoding.
GAMMA = 2.2

_HDR_HINT = "install the optional extra: pip install 'linbtf[hdr]'"
_PNG16_HINT = "install the optional extra: pip install 'linbtf[photos]'"


def _png_bit_depth(head: bytes) -> int | None:
    """Bit depth from a PNG's IHDR chunk (bytes 24 of the file), or None for anything else."""
    if len(head) >= 26 and head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR":
        return head[24]
    return None


def _read_png16(path, name: str, data: bytes | None) -> np.ndarray:
    """A 16-bit PNG at full depth, (H, W) or (H, W, 3) uint16, RGB order (OpenCV decodes BGR)."""
    try:
        import cv2
    except ImportError:
        raise FormatError(f"{name}: reading a 16-bit PNG at 16 bits needs OpenCV; {_PNG16_HINT}") from None
    raw = data if data is not None else Path(path).read_bytes()
    arr = cv2.imdecode(np.frombuffer(raw, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    if arr is None or arr.dtype != np.uint16:
        raise FormatError(f"{name}: not a readable 16-bit PNG")
    if arr.ndim == 3:
        arr = arr[:, :, 2::-1] if arr.shape[2] >= 3 else arr[:, :, :1]  # BGR(A) to RGB, alpha dropped
    return arr


#: The display curves of integer images: code / max (in [0, 1]) to linear.
_CURVES = {"srgb": srgb_decode, "gamma2.2": lambda v: v**GAMMA}


def _code_table(bits: int, encoding: str) -> np.ndarray:
    """Lookup table of the decoded value of every integer code under a curve of :data:`_CURVES` (exact, float64)."""
    top = (1 << bits) - 1
    return _CURVES[encoding](np.arange(top + 1, dtype=np.float64) / top)


def read_image(
    path: str | os.PathLike, *, encoding: str = "srgb", source: str | None = None, data: bytes | None = None
) -> tuple[np.ndarray, np.ndarray, str]:
    """Read one image as linear float32 with its saturation flags.

    Parameters
    ----------
    path : path-like
        The image; the suffix picks the decoder (Pillow for integer formats,
        the ``hdr`` extra for ``.hdr``/``.exr``).
    encoding : {"srgb", "gamma2.2", "linear", "auto"}
        Transfer function of integer images (ignored for float images);
        ``auto``: sRGB for 8 bits, linear for 16.
    source : str, optional
        Name used in error messages (e.g. ``"archive.zip:tl000 pl000 ...jpg"``).
    data : bytes, optional
        The file's bytes, when it comes from an archive rather than the disk.

    Returns
    -------
    rgb : ndarray, shape (H, W, 3), float32
        Linear RGB values (C = 3): RGBA loses alpha, grey becomes R = G = B.
    saturated : ndarray, shape (H, W), bool
        True where any channel holds the format's largest integer code.
    encoding : str
        What was decoded, for the caller's ``meta`` (e.g. ``"srgb-8bit"``).

    Raises
    ------
    FormatError
        An unreadable, truncated or unsupported file, or an unknown encoding.
    """
    name = source or str(path)
    suffix = Path(name).suffix.lower()
    if encoding not in ENCODINGS:
        raise FormatError(f"{name}: unknown encoding {encoding!r}; choose one of {ENCODINGS}")
    if suffix in HDR_SUFFIXES:
        rgb = _read_float_image(path, suffix, name, data)
        return rgb, np.zeros(rgb.shape[:2], dtype=bool), f"float-{suffix[1:]}"
    import io as _io

    from PIL import Image, UnidentifiedImageError

    try:
        if data is not None:
            head = data[:32]
        else:
            with open(path, "rb") as fh:
                head = fh.read(32)
    except FileNotFoundError:
        raise FormatError(f"{name}: no such image file") from None
    except OSError as exc:
        raise FormatError(f"{name}: unreadable ({exc})") from None
    if _png_bit_depth(head) == 16:
        arr = _read_png16(path, name, data)
        if arr.ndim == 3 and arr.shape[2] == 1:
            arr = arr[:, :, 0]
        return _decode_codes(arr, 16, encoding)
    try:
        with Image.open(_io.BytesIO(data) if data is not None else path) as im:
            im.load()
            mode = im.mode
            if mode in ("P", "PA", "LA", "RGBA", "CMYK", "YCbCr", "1"):
                im = im.convert("L" if mode in ("LA", "1") else "RGB")
            arr = np.asarray(im)
    except FileNotFoundError:
        raise FormatError(f"{name}: no such image file") from None
    except Image.DecompressionBombError as exc:
        raise FormatError(f"{name}: implausibly large image ({exc})") from None
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as exc:
        raise FormatError(f"{name}: not a readable image ({exc})") from None
    if arr.dtype == np.uint8:
        bits = 8
    elif arr.dtype in (np.uint16, np.int32) and arr.min(initial=0) >= 0 and arr.max(initial=0) < 65536:
        # Pillow opens 16-bit grey images as I;16 / I (int32) images.
        bits = 16
    else:
        raise FormatError(f"{name}: unsupported pixel type {arr.dtype} (mode {mode})")
    return _decode_codes(arr, bits, encoding)


def _decode_codes(arr: np.ndarray, bits: int, encoding: str) -> tuple[np.ndarray, np.ndarray, str]:
    """Integer codes (H, W[, 3]) to linear float32 RGB, saturation flags and the encoding used."""
    if arr.ndim == 2:
        # Grey images become R = G = B, so that every image set is an RGB BTF.
        arr = np.repeat(arr[:, :, None], 3, axis=2)
    codes = arr.astype(np.int64 if bits == 16 else np.uint8, copy=False)
    top = (1 << bits) - 1
    saturated = (codes == top).any(axis=2)
    if encoding == "auto":
        encoding = "srgb" if bits == 8 else "linear"
    if encoding in _CURVES:
        rgb = _code_table(bits, encoding)[codes].astype(np.float32)
    else:
        rgb = (codes / top).astype(np.float32)
    return rgb, saturated, f"{encoding}-{bits}bit"


def _read_float_image(path, suffix: str, name: str, data: bytes | None) -> np.ndarray:
    """Radiance HDR through OpenCV, OpenEXR through the OpenEXR bindings (both in extra ``hdr``)."""
    import tempfile

    from .._atomic import announce

    tmp = None
    try:
        if data is not None:
            # Both libraries read from a path; archive members go through a temporary file.
            fd, tmp = tempfile.mkstemp(suffix=suffix)
            announce("temporary", tmp)
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
            path = tmp
        if not Path(path).is_file():
            raise FormatError(f"{name}: no such image file")
        if suffix == ".exr":
            try:
                import OpenEXR
            except ImportError:
                raise FormatError(f"{name}: reading .exr needs the OpenEXR package; {_HDR_HINT}") from None
            try:
                with OpenEXR.File(str(path)) as f:
                    # Copy the pixels out inside the context: closing the file empties its channels.
                    chans = {k: np.array(v.pixels) for k, v in f.channels().items()}
            except Exception as exc:  # the bindings raise plain RuntimeError on bad files
                raise FormatError(f"{name}: not a readable OpenEXR file ({exc})") from None
            if "RGB" in chans:
                arr = chans["RGB"]
            elif all(c in chans for c in "RGB"):
                arr = np.stack([chans[c] for c in "RGB"], axis=-1)
            elif "Y" in chans:
                arr = chans["Y"][:, :, None]
            else:
                raise FormatError(f"{name}: OpenEXR file has no R, G, B or Y channels ({sorted(chans)})")
        else:
            try:
                import cv2
            except ImportError:
                raise FormatError(f"{name}: reading .hdr needs OpenCV; {_HDR_HINT}") from None
            arr = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
            if arr is None:
                raise FormatError(f"{name}: not a readable Radiance HDR file")
            arr = arr[:, :, ::-1] if arr.ndim == 3 else arr[:, :, None]  # OpenCV stores BGR
    finally:
        if tmp is not None:
            os.unlink(tmp)
    arr = np.ascontiguousarray(arr, dtype=np.float32)
    if arr.ndim == 2:
        arr = arr[:, :, None]
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = np.repeat(arr, 3, axis=2)
    if arr.ndim != 3 or arr.shape[2] not in (3, 4):
        raise FormatError(f"{name}: unexpected image shape {arr.shape}")
    if arr.shape[2] == 4:
        arr = arr[:, :, :3]
    if not np.isfinite(arr).all():
        raise NonFiniteError(f"{name}: image holds NaN or Inf values")
    return arr
