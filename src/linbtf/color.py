"""Colour transforms: linear RGB, YUV and the UBO2014 log-luminance model.

Models are fitted per channel after a decorrelating transform (docs/architecture.md
section 1). The UBO2014 files store ``(log(Y + eps), U / (Y + eps),
V / (Y + eps))`` with eps = 1e-5 and the YUV matrix of docs/ubo2014-format.md
section 7; the paper fits its linear models on the first of these, log(Y).

Decoding uses the matrix ``M`` of the format note, mapping (Y, U, V) to (R, G,
B); encoding uses its exact inverse (computed in float64), so that an
encode/decode round trip is exact up to floating-point rounding.

All functions take the channel axis as ``axis`` (default: last), compute in
float64 and return the input's floating dtype (float32 stays float32).

References
----------
.. [1] docs/ubo2014-format.md, section 7 (colour models 0, 1, 11; the other
   ids :func:`decode_ubo_rgb` decodes).
.. [2] IEC 61966-2-1:1999, the sRGB transfer function (:func:`srgb_encode`,
   :func:`srgb_decode`).
"""

from __future__ import annotations

import numpy as np

from .errors import ColorError, ShapeError

__all__ = [
    "EPS",
    "first_negative",
    "YUV_TO_RGB",
    "RGB_TO_YUV",
    "COLOR_MODELS",
    "rgb_to_yuv",
    "yuv_to_rgb",
    "rgb_to_logyuv",
    "logyuv_to_rgb",
    "convert",
    "decode_rgb",
    "srgb_encode",
    "srgb_decode",
    "UBO_COLOR_MODEL_IDS",
    "decode_ubo_rgb",
    "tonemap",
    "ROUNDING_EPS",
    "rounding_floor",
]

EPS = 1e-5
YUV_TO_RGB = np.array([[1.0, 0.0, 1.13983], [1.0, -0.39465, -0.5806], [1.0, 2.03211, 0.0]], dtype=np.float64)
RGB_TO_YUV = np.linalg.inv(YUV_TO_RGB)

#: Linear RGB that linbtf's own decoding brings below zero by at most ``ROUNDING_EPS * eps(float32) * peak``
#: (peak: the largest magnitude of the values decoded together) is rounding, and counts as zero. The data
#: linbtf converts are float32 (files, BTFs), so a round trip rgb -> ubo2014 -> rgb gives a channel that was
#: exactly 0 back a few float32 ulps of its texel's luminance off zero (the float32 U/Y and log Y times Y + eps:
#: -1.8e-9 for a red-free texel of Y near 0.01); 4 ulps of the peak covers that for data up to a peak of
#: about e^8 (the log's rounding grows with ``|log Y|``) while staying far below any measured radiance.
ROUNDING_EPS = 4


def rounding_floor(rgb, *, peak: float | None = None) -> np.ndarray:
    """``rgb`` with the values within float rounding below zero set to 0, anything else kept.

    Parameters
    ----------
    rgb : array_like
        Linear RGB that linbtf decoded itself (never measured data: a
        negative measurement is an error, not rounding).
    peak : float, optional
        The data's scale (default: the largest ``|rgb|``). The tolerance is
        ``ROUNDING_EPS * eps(float32) * peak``.

    Returns
    -------
    ndarray
        A new array of ``rgb``'s dtype; values in ``[-tol, 0)`` are 0, values
        below ``-tol`` stay negative (for the checks downstream to refuse).
    """
    rgb = np.array(rgb, copy=True)
    if not rgb.size:
        return rgb
    scale = float(np.max(np.abs(rgb))) if peak is None else float(peak)
    tol = ROUNDING_EPS * float(np.finfo(np.float32).eps) * scale
    rgb[(rgb < 0) & (rgb >= -tol)] = 0
    return rgb


#: Channel names of each colour model linbtf understands.
COLOR_MODELS: dict[str, tuple[str, ...]] = {
    "rgb": ("R", "G", "B"),
    "yuv": ("Y", "U", "V"),
    "ubo2014": ("logY", "U/Y", "V/Y"),
}


def _prepare(x, axis: int, what: str):
    """Validate the colour axis; return the data with it first, and the output dtype."""
    x = np.asarray(x)
    if not np.issubdtype(x.dtype, np.floating):
        x = x.astype(np.float64)
    if x.ndim == 0 or x.shape[axis] != 3:
        raise ColorError(f"{what}: the colour axis ({axis}) must have length 3, got shape {x.shape}")
    return np.moveaxis(x, axis, 0), x.dtype


def _refuse(x: np.ndarray, what: str, nonnegative: bool) -> None:
    """The error for the whole input, raised once a chunk fails a check (the counts cover all of x)."""
    bad = ~np.isfinite(x)
    if bad.any():
        raise ColorError(f"{what}: {int(bad.sum())} non-finite value(s) (NaN or Inf) in the input")
    neg = x < 0
    if nonnegative and neg.any():
        raise ColorError(
            f"{what}: {int(neg.sum())} negative value(s), min {float(x.min()):.6g}; linear radiance is non-negative"
        )


#: Columns of a (3, N) colour array transformed together: 3 x 2^14 float64 (384 KiB) stay in the
#: cache through the chain of point-wise steps, where whole-array float64 temporaries made the
#: conversion of a store's block memory-bound (a third of a full-size render).
_CHUNK = 1 << 14


def _transform(x, axis: int, what: str, *, before=None, matrix=None, after=None, nonnegative=False):
    """Check and transform colour data chunk by chunk in float64; the result in the input's dtype.

    Each chunk of columns of the (3, N) data is checked (finite; non-negative
    where ``nonnegative``), copied to float64, passed through ``before``
    (in place), multiplied by ``matrix`` (3 x 3), passed through ``after``
    (in place) and cast into the output. The arithmetic is that of the
    whole-array formula, element by element.
    """
    x3, dtype = _prepare(x, axis, what)
    flat = x3.reshape(3, -1)  # a view for colour-first C-ordered data, else one copy
    out = np.empty(flat.shape, dtype=dtype)
    buf = np.empty((3, min(_CHUNK, flat.shape[1])), dtype=np.float64)
    tmp = np.empty_like(buf) if matrix is not None else None
    for j in range(0, flat.shape[1], _CHUNK):
        c = flat[:, j : j + _CHUNK]
        w = c.shape[1]
        if not np.isfinite(c).all() or (nonnegative and (c < 0).any()):
            _refuse(flat, what, nonnegative)
        v = buf[:, :w]
        v[...] = c
        if before is not None:
            before(v)
        if matrix is not None:
            np.matmul(matrix, v, out=tmp[:, :w])
            v = tmp[:, :w]
        if after is not None:
            after(v)
        out[:, j : j + w] = v
    return np.moveaxis(out.reshape(x3.shape), 0, axis)


def rgb_to_yuv(rgb, *, axis: int = -1) -> np.ndarray:
    """Linear RGB to YUV with the exact inverse of the UBO2014 matrix.

    Parameters
    ----------
    rgb : array_like, shape (..., 3, ...)
        Non-negative, finite linear RGB; channels along ``axis``.
    axis : int
        The colour axis.

    Returns
    -------
    ndarray, same shape as ``rgb``
    """
    return _transform(rgb, axis, "rgb_to_yuv", matrix=RGB_TO_YUV, nonnegative=True)


def yuv_to_rgb(yuv, *, axis: int = -1) -> np.ndarray:
    """YUV to linear RGB with the UBO2014 matrix ``M`` (format note, section 7)."""
    return _transform(yuv, axis, "yuv_to_rgb", matrix=YUV_TO_RGB)


def rgb_to_logyuv(rgb, *, axis: int = -1, eps: float = EPS) -> np.ndarray:
    """Linear RGB to the UBO2014 model (log(Y + eps), U/(Y + eps), V/(Y + eps)).

    Parameters
    ----------
    rgb : array_like
        Non-negative, finite linear RGB; channels along ``axis``.
    axis : int
        The colour axis.
    eps : float
        The offset that keeps the logarithm finite for black (1e-5 in UBO2014).

    Returns
    -------
    ndarray, same shape as ``rgb``
        Channels ``logY``, ``U/Y``, ``V/Y``.
    """

    def after(yuv):
        # For non-negative RGB, Y >= 0 up to rounding; clamp that rounding away, never more.
        y = np.maximum(yuv[0], 0.0)
        y += eps
        yuv[1] /= y
        yuv[2] /= y
        np.log(y, out=yuv[0])

    return _transform(rgb, axis, "rgb_to_logyuv", matrix=RGB_TO_YUV, after=after, nonnegative=True)


def logyuv_to_rgb(c, *, axis: int = -1, eps: float = EPS) -> np.ndarray:
    """The UBO2014 model back to linear RGB (colour model 11 of the format note).

    ``Y = exp(c0) - eps``, ``U = c1 (Y + eps)``, ``V = c2 (Y + eps)``, then ``M``.
    HDR values are kept: nothing is clamped.
    """

    def before(yuv):
        ye = np.exp(yuv[0])
        np.subtract(ye, eps, out=yuv[0])
        yuv[1] *= ye
        yuv[2] *= ye

    return _transform(c, axis, "logyuv_to_rgb", before=before, matrix=YUV_TO_RGB)


_TO_RGB = {"rgb": lambda x, *, axis: np.asarray(x), "yuv": yuv_to_rgb, "ubo2014": logyuv_to_rgb}
_FROM_RGB = {"rgb": lambda x, *, axis: np.asarray(x), "yuv": rgb_to_yuv, "ubo2014": rgb_to_logyuv}


def convert(x, source: str, target: str, *, axis: int = -1) -> np.ndarray:
    """Convert between any two of :data:`COLOR_MODELS` (through linear RGB).

    Parameters
    ----------
    x : array_like
        Colour data with channels along ``axis``.
    source, target : str
        Names from :data:`COLOR_MODELS`.
    """
    for name in (source, target):
        if name not in COLOR_MODELS:
            raise ColorError(f"unknown colour model {name!r}; known: {sorted(COLOR_MODELS)}")
    if source == target:
        return np.asarray(x)
    rgb = _TO_RGB[source](x, axis=axis)
    if source != "rgb":
        # Decoding produces tiny negative RGB from rounding (a black texel of a round trip); that is
        # zero, not negative radiance for the next check to refuse. Beyond rounding stays negative.
        rgb = rounding_floor(rgb)
    return _FROM_RGB[target](rgb, axis=axis)


#: The luminance channel of each colour model, and the value of its chroma channels for grey.
_LUMINANCE = {"rgb": None, "yuv": "Y", "ubo2014": "logY"}


def decode_rgb(values, color_model: str, channels, *, axis: int = -1) -> np.ndarray:
    """Linear RGB of values in a colour model's channels, all or luminance alone.

    The one decoding of fitted or measured channel values for display and
    rendering (the viewer, ``linbtf export``, the Mitsuba plugin).

    Parameters
    ----------
    values : array_like, shape (..., C, ...)
        Channel values along ``axis``, in the order of ``channels``.
    color_model : str
        A name from :data:`COLOR_MODELS`.
    channels : sequence of str
        The channels present: all of the model's (any order), or its
        luminance channel alone (``logY`` of ``ubo2014``, ``Y`` of ``yuv``),
        which decodes to grey (chroma 0), or one channel of ``rgb``.

    Returns
    -------
    ndarray, shape (..., 3, ...), float64
        Linear RGB along ``axis``; HDR values are kept and nothing is clamped,
        so a lossy model may decode to small negative values.

    Raises
    ------
    ColorError
        For an unknown colour model, channels the model does not have, or a
        subset that is not the luminance channel.
    """
    if color_model not in COLOR_MODELS:
        raise ColorError(f"unknown colour model {color_model!r}; known: {sorted(COLOR_MODELS)}")
    names = COLOR_MODELS[color_model]
    channels = tuple(channels)
    x = np.moveaxis(np.asarray(values, dtype=np.float64), axis, -1)
    if x.shape[-1] != len(channels):
        raise ColorError(f"decode_rgb: {x.shape[-1]} value(s) along axis {axis} for channels {channels}")
    unknown = [c for c in channels if c not in names]
    if unknown or len(set(channels)) != len(channels):
        raise ColorError(f"decode_rgb: channels {channels} are not distinct channels of {color_model!r} {names}")
    if len(channels) == len(names):
        full = x[..., [channels.index(c) for c in names]]
        return np.moveaxis(convert(full, color_model, "rgb"), -1, axis).astype(np.float64, copy=False)
    luminance = _LUMINANCE[color_model]
    if len(channels) == 1 and color_model == "rgb":
        return np.moveaxis(np.repeat(x, 3, axis=-1), -1, axis)
    if channels != (luminance,):
        raise ColorError(f"decode_rgb: {color_model!r} decodes all of {names} or {luminance!r} alone, not {channels}")
    full = np.zeros(x.shape[:-1] + (3,), dtype=np.float64)
    full[..., 0] = x[..., 0]  # the luminance is the first channel of yuv and ubo2014; chroma 0 is grey
    return np.moveaxis(convert(full, color_model, "rgb"), -1, axis).astype(np.float64, copy=False)


def srgb_encode(linear) -> np.ndarray:
    """The sRGB transfer function (IEC 61966-2-1) of values clipped to [0, 1]."""
    x = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def srgb_decode(encoded) -> np.ndarray:
    """The inverse sRGB transfer function (IEC 61966-2-1): encoded [0, 1] to linear.

    Inverse of :func:`srgb_encode` on [0, 1]:
    ``v / 12.92`` for ``v <= 0.04045``, else ``((v + 0.055) / 1.055) ** 2.4``.

    Parameters
    ----------
    encoded : array_like
        Values in [0, 1].

    Returns
    -------
    ndarray, float64, same shape
    """
    v = np.asarray(encoded, dtype=np.float64)
    return np.where(v <= 0.04045, v / 12.92, np.power((v + 0.055) / 1.055, 2.4))


#: Colour model ids of the UBO2014 ``.btf`` format (format note, section 7) and their names.
UBO_COLOR_MODEL_IDS: dict[int, str] = {
    0: "RGB",
    1: "YUV",
    3: "PCA",
    4: "YCoCg",
    9: "logY,U,V",
    10: "logY,logU,logV",
    11: "logY,U/Y,V/Y",
    12: "logRGB",
}
_YCOCG_TO_RGB = np.array([[1.0, 1.0, -1.0], [1.0, 0.0, 1.0], [1.0, -1.0, -1.0]])


def decode_ubo_rgb(c, model_id: int, *, mean=None, matrix=None, axis: int = 0) -> np.ndarray:
    """A ``.btf`` file's stored channels to linear RGB, for every colour model id of the format.

    (Models fitted by linbtf decode with :func:`decode_rgb`; this is the
    decoding of the ids other writers store, format note section 7.)

    Parameters
    ----------
    c : array_like, 3 along ``axis``
        Stored channel values.
    model_id : int
        One of :data:`UBO_COLOR_MODEL_IDS`.
    mean, matrix : array_like, shapes (3,) and (3, 3)
        The header's colour mean and transformation matrix (used by PCA, id 3:
        ``RGB = T^T c + mean``).
    axis : int
        The channel axis.

    Returns
    -------
    ndarray, same shape, float32; HDR values unclamped (Inf where exp overflows).

    Raises
    ------
    ShapeError
        ``c`` has no 3 channels along ``axis``.
    ColorError
        An unknown colour model id.
    """
    x = np.moveaxis(np.asarray(c, dtype=np.float64), axis, 0)
    if x.shape[0] != 3:
        raise ShapeError(f"colour decoding needs 3 channels, got {x.shape[0]}")
    eps = EPS
    M = YUV_TO_RGB
    with np.errstate(over="ignore", invalid="ignore"):
        if model_id == 0:
            rgb = x
        elif model_id == 1:
            rgb = np.tensordot(M, x, axes=1)
        elif model_id == 11:
            # One home for the UBO2014 model (Y = exp(c0) - eps; U = c1 (Y + eps); ...).
            rgb = logyuv_to_rgb(x, axis=0)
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
            raise ColorError(f"unknown .btf colour model id {model_id}; known: {sorted(UBO_COLOR_MODEL_IDS)}")
    return np.moveaxis(rgb.astype(np.float32), 0, axis)


def tonemap(rgb, *, exposure: float | None = None, percentile: float = 99.5) -> np.ndarray:
    """HDR linear RGB to displayable sRGB in [0, 1].

    Parameters
    ----------
    rgb : array_like, shape (..., 3)
    exposure : float, optional
        Scale applied before encoding; by default the ``percentile`` of the
        data maps to 1.
    """
    rgb = np.asarray(rgb, dtype=np.float64)
    if exposure is None:
        ref = np.percentile(rgb, percentile) if rgb.size else 1.0
        exposure = 1.0 / ref if ref > 0 else 1.0
    return srgb_encode(rgb * exposure)


def first_negative(data: np.ndarray, channels) -> tuple[str, int, int, float] | None:
    """The first negative entry of (C, n, m) data: (channel, row, column, value), or None.

    Linear radiance (R, G, B; Y of YUV) is non-negative; the readers and the
    comparison name the first value that is not.
    """
    for c in range(data.shape[0]):
        neg = data[c] < 0
        if neg.any():
            r, j = np.argwhere(neg)[0]
            return channels[c], int(r), int(j), float(data[c, r, j])
    return None
