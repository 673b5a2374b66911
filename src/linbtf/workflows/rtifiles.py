"""``.ptm`` and ``.rti`` files of a model or BTF: the PTM and HSH baselines, written for RTIViewer and Relight.

One view of a model (or BTF) is evaluated at that view's measured lights
(:func:`linbtf.render.texture`, linear RGB), scaled by the exposure and
sRGB-encoded as the RTI viewers expect (they show the decoded value as it is),
and a per-pixel function of the light is fitted to those display values by
least squares -- the same fit (:func:`linbtf.acquisition.sparse.baselines.light_fit_operator`)
that ``linbtf evaluate`` scores as its ``ptm`` and ``hsh2``/``hsh3`` baselines:

- ``ptm``: PTM_FORMAT_RGB, six biquadratic coefficients per channel (0-255 units);
- ``ptm-lrgb``: PTM_FORMAT_LRGB, the PTM of the luminance (mean of R, G, B) and a
  colour per pixel, the least-squares scale of the fitted luminance to each channel;
- ``rti``: CHI's HSH ``.rti``, order 3 (9 terms; ``terms=4``: order 2), 0-1 units.

The byte layouts are :mod:`linbtf.io.rti`'s. Both store 8-bit coefficients, each term's
range shared by every pixel: an ill-conditioned fit (HSH of order 3 on the 12 lights of
a photometric-stereo set: coefficients up to 200 for values in 0-1) loses most of its
precision there (psm cat: 38.6 dB before quantisation, 14.9 dB as written). So every
file is scored as written (its bytes decoded as a viewer decodes them,
:func:`linbtf.io.rti.decode_rti`), and the HSH fit takes the ridge weight of
:data:`HSH_RIDGES` (0, the least-squares fit, first) whose file scores best.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import ArgumentError, ShapeError

__all__ = ["RTI_FORMATS", "write_rti_file", "fit_rti_coefficients"]

#: ``linbtf export --format`` values written here.
RTI_FORMATS = ("ptm", "ptm-lrgb", "rti")

#: Ridge weights tried for an HSH file (relative to the mean diagonal of the fit's normal
#: matrix, :func:`~linbtf.acquisition.sparse.baselines.light_fit_operator`): the one whose file,
#: as written, predicts the fitted display values best is kept; a larger one only where it is
#: strictly better, so a well-conditioned light set (the lion's 240 lights) keeps least squares.
HSH_RIDGES = (0.0, 1e-5, 1e-4, 1e-3, 1e-2)


def fit_rti_coefficients(display, light, fmt: str, *, terms: int = 9, ridge: float = 0.0):
    """Per-pixel coefficients of a ``.ptm`` / ``.rti`` file fitted to display values.

    Parameters
    ----------
    display : ndarray, shape (L, h, w, 3)
        sRGB-encoded values in 0-255 at the L lights.
    light : ndarray, shape (L, 3)
    fmt : {"ptm", "ptm-lrgb", "rti"}
    terms : {4, 9}
        HSH terms of ``rti``.
    ridge : float
        ``rti``: the ridge weight of the fit (0: least squares).

    Returns
    -------
    coefficients : ndarray, shape (h, w, C, T)
        In the file's units (0-255 for PTM, 0-1 for HSH); C = 1 for LRGB.
    color : ndarray, shape (h, w, 3), or None
        The LRGB colour (0-255).
    """
    from ..acquisition.sparse.baselines import light_fit_operator
    from ..io.rti import hsh_rti_basis, ptm_rti_basis

    v = np.asarray(display, dtype=np.float64)
    if fmt == "rti":
        P = light_fit_operator(hsh_rti_basis(light, terms), f"HSH with {terms} terms", ridge=ridge)
        return np.einsum("tl,lhwc->hwct", P, v / 255.0), None
    F = ptm_rti_basis(light)
    P = light_fit_operator(F, "PTM")
    if fmt == "ptm":
        return np.einsum("tl,lhwc->hwct", P, v), None
    lum = v.mean(axis=3)  # (L, h, w)
    a = np.einsum("tl,lhw->hwt", P, lum)
    fitted = np.einsum("lt,hwt->lhw", F, a)
    color = 255.0 * np.einsum("lhw,lhwc->hwc", fitted, v) / np.maximum((fitted**2).sum(0), 1e-12)[..., None]
    return a[:, :, None, :], np.clip(color, 0, 255)


def write_rti_file(
    source,
    path,
    *,
    fmt: str,
    rank: int | None = None,
    view: int | None = None,
    exposure: float | None = None,
    terms: int = 9,
) -> dict:
    """Write one view of a model or BTF as a ``.ptm`` or ``.rti`` file.

    Parameters
    ----------
    source : LinearModel, Btf or path-like
        A BTF's images are fitted as they are, or with ``rank`` its rank-``rank`` model's
        (as ``linbtf view``); a model is cut to ``rank``.
    path : path-like
        The file written (atomically).
    fmt : {"ptm", "ptm-lrgb", "rti"}
    rank : int, optional
    view : int, optional
        Which distinct view (needed when the sampling has several).
    exposure : float, optional
        Linear scale before sRGB encoding; default the capture's one exposure
        (:func:`linbtf.render.capture_exposure`: its 99.5th percentile to white), as the
        Relight export, ``export`` and the viewer.
    terms : {4, 9}
        HSH terms of ``rti``.

    Returns
    -------
    dict
        What was written: ``output``, ``format``, ``lights``, ``exposure``, ``fit_psnr_db`` (the
        fitted function against the display values it was fitted to, 8-bit PSNR, before
        quantisation), ``file_psnr_db`` (the same of the file as written: its bytes decoded),
        ``ridge`` (the HSH fit's ridge weight, :data:`HSH_RIDGES`; 0 for PTM).
    """
    from .. import io
    from ..io.rti import RtiFile, decode_rti, encode_hsh, encode_ptm, write_encoded
    from ..linalg import psnr as linalg_psnr
    from ..view.page import as_model
    from ..view.relight import display_values
    from .layout import image_layout, to_image

    if fmt not in RTI_FORMATS:
        raise ArgumentError(f"format must be one of {RTI_FORMATS}, got {fmt!r}")
    if fmt == "rti" and terms not in (4, 9):
        raise ShapeError(f"terms must be 4 or 9 (HSH order 2 or 3), got {terms!r}")
    from ..btf import Btf

    if isinstance(source, (str, Path)):
        source = io.read(source)
    # A BTF's own images are fitted as they are (the evaluator's baselines do the same); with a rank, its model's.
    model = source if isinstance(source, Btf) and rank is None else as_model(source, rank)
    what = "a .rti file" if fmt == "rti" else "a .ptm file"
    display, light, exposure = display_values(model, view, exposure, what=what)  # (L, h, w, 3) in 0-255
    inside: slice | tuple = slice(None)
    if image_layout(model)[1] is not None:  # masked photographs: back into their image, black outside
        inside = (slice(None), to_image(np.ones(model.shape[0] * model.shape[1]), model, fill=0.0) > 0)
        image = to_image(display.reshape(len(light), -1, 3).transpose(1, 0, 2), model)  # (H, W, L, 3)
        display = np.ascontiguousarray(image.transpose(2, 0, 1, 3))

    def score(values) -> float:  # 8-bit PSNR against the display values, inside the mask
        mse = float(np.mean(((255.0 * np.clip(values, 0, 1) - display) ** 2)[inside]))
        return float(linalg_psnr(mse, 255.0))

    name = {"ptm": "PTM_FORMAT_RGB", "ptm-lrgb": "PTM_FORMAT_LRGB", "rti": "HSH"}[fmt]
    best: tuple[float, float, float, bytes] | None = None
    for ridge in HSH_RIDGES if fmt == "rti" else (0.0,):
        coef, color = fit_rti_coefficients(display, light, fmt, terms=terms, ridge=ridge)
        raw = encode_hsh(coef) if fmt == "rti" else encode_ptm(coef, color=color)
        written = score(decode_rti(raw, name=str(path)).evaluate(light))
        if best is None or written > best[0]:
            h, w = coef.shape[:2]
            fitted = RtiFile(name, w, h, coef, color, [], [], str(path)).evaluate(light)  # unquantised, 0-1
            best = (written, score(fitted), ridge, raw)
    assert best is not None  # one candidate at least
    written, psnr, ridge, raw = best
    out = write_encoded(path, raw)
    return {
        "output": str(out),
        "format": fmt,
        "lights": len(light),
        "exposure": float(exposure),
        "fit_psnr_db": round(psnr, 2),
        "file_psnr_db": round(written, 2),
        "ridge": ridge,
    }


def export_file_light(path, out, light, *, exposure: float | None = None) -> dict:
    """The image of a ``.ptm`` / ``.rti`` file or Relight folder at any light, from its own function.

    Not the BTF :func:`linbtf.io.read` samples (a dome of lights, interpolated between): the file's
    coefficients evaluated at ``light`` exactly (:meth:`linbtf.io.rti.RtiFile.evaluate`; a Relight
    folder as OpenLIME blends it, :meth:`linbtf.io.relight.RelightFolder.evaluate`).

    Parameters
    ----------
    path : path-like
    out : path-like
        ``.png`` (the display values, times ``exposure`` in linear light) or ``.exr`` (linear float).
    light : array_like, shape (3,)
        A unit direction, z >= 0.
    exposure : float, optional
        Default 1: the file's own look.

    Returns
    -------
    dict
        ``output``, ``light``, ``exposure``, ``negative_count`` (values below 0 set to 0).
    """
    from .. import io
    from ..color import srgb_decode
    from ..io import relight, rti
    from .export import write_exr, write_png

    fmt = io.detect(path)
    if fmt not in ("ptm", "rti", "relight"):
        raise ArgumentError(f"{path}: a {fmt} container, not a .ptm, .rti or Relight folder")
    f = relight.read_relight(path) if fmt == "relight" else rti.read_rti(path)
    v = f.evaluate(np.asarray(light, dtype=np.float64))
    neg = int((v < 0).sum())
    linear = srgb_decode(np.maximum(v, 0.0))
    if exposure is None:
        exposure = 1.0
    elif not (np.isfinite(exposure) and exposure > 0):
        raise ShapeError(f"exposure must be a positive number, got {exposure!r}")
    out = Path(out)
    if out.suffix.lower() == ".exr":
        write_exr(out, linear * exposure)
    else:
        write_png(out, linear, exposure)
    return {"output": str(out), "light": [float(x) for x in light], "exposure": float(exposure), "negative_count": neg}
