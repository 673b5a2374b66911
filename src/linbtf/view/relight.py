"""The Relight web format (what OpenLIME shows) of single-view data.

Layout and decoding follow ``shared/docs/relight-web-format.md``: ``info.json``
plus ``plane_j.jpg`` (coefficients 3j, 3j+1, 3j+2 in R, G, B), ``type: "rbf"``,
``colorspace: "mrgb"``: a PCA over each pixel's 3L-vector of 8-bit sRGB values
(RGB interleaved per light), whose reconstruction is

    rgb_c = mean_c / 255 + sum_p (q_p / 255 - bias_p) * scale_p * (b_{p,c} - 127) / range_p

OpenLIME treats the result as sRGB, so the linbtf model is first evaluated at
the view's measured lights (linear RGB, :func:`linbtf.render.texture`), scaled
by the exposure and sRGB-encoded, and that 0-255 data is re-fitted: linbtf's
own model lives in log Y and chroma, which this format cannot express.

Two choices of ours within the format: quantised values are rounded rather
than truncated, and the coefficients are the least-squares fit against the
*quantised* mean and basis (what the decoder will use), not the projection on
the exact eigenvectors.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from ..color import srgb_encode
from ..errors import ArgumentError, ShapeError
from ..io.relight import openlime_weights
from ..linalg import truncated_svd
from ..render import capture_exposure, pair_interpolator, texture
from ..render.evaluate import METHODS
from ..workflows.layout import image_layout, to_image
from .page import as_model, write_file

__all__ = ["write_relight", "QUANTILE", "display_values", "openlime_samples", "FIT_LIGHTS", "FIT_RIDGE"]

#: Share of a plane's coefficients inside its [min, max] (Relight's Q).
QUANTILE = 0.995
#: Unmeasured lights where :func:`openlime_samples` also matches linbtf, and where they are far from every
#: measured light also basis samples: rings at theta 10, 30, 50, 70 degrees of 6, 12, 18, 24 azimuths
#: (offset by half a step from 0).
FIT_LIGHTS = ((10.0, 6), (30.0, 12), (50.0, 18), (70.0, 24))
#: Ridge weight of :func:`openlime_samples` (relative to the mean diagonal of W^T W): pulls the
#: samples towards the images at their own lights where OpenLIME's blend leaves them free.
FIT_RIDGE = 1e-3


def _fit_lights() -> np.ndarray:
    out = []
    for theta, count in FIT_LIGHTS:
        t = np.radians(theta)
        phi = 2 * np.pi * (np.arange(count) + 0.5) / count
        out.append(np.stack([np.sin(t) * np.cos(phi), np.sin(t) * np.sin(phi), np.full(count, np.cos(t))], 1))
    return np.concatenate(out)


def display_values(model, view: int | None, exposure: float | None, *, what: str = "the Relight format", source=None):
    """One view of a model at its measured lights as 8-bit-range sRGB values, the RTI formats' domain.

    ``what`` names the format in the error of a multi-view sampling without ``view``; ``source``
    (default: ``model``) is the file as given, whose :func:`~linbtf.render.capture_exposure` is the
    default exposure.

    Returns
    -------
    display : ndarray, shape (L, h, w, 3)
        ``255 srgb_encode(exposure * texture)`` (clipped to [0, 255] by the encoding).
    light : ndarray, shape (L, 3)
    exposure : float
        As given, or the capture's one exposure (:func:`~linbtf.render.capture_exposure`).
    """
    rows = _view_rows(model.sampling, view, what)
    light, view_dir = model.sampling.light[rows], model.sampling.view[rows[0]]
    rgb = np.stack([texture(model, light[i], view_dir) for i in range(len(rows))])  # (L, h, w, 3)
    if exposure is None:
        exposure = capture_exposure(model if source is None else source)
    elif not (np.isfinite(exposure) and exposure > 0):
        raise ShapeError(f"exposure must be a positive number, got {exposure!r}")
    return 255.0 * srgb_encode(exposure * rgb), light, float(exposure)


def openlime_samples(model, light, view_dir, exposure: float, *, method: str = "smooth"):
    """Basis samples whose OpenLIME blend reproduces linbtf's relighting, and their lights.

    OpenLIME evaluates an ``rbf`` folder at a light ``l`` as ``sum_i w_i(l) D_i`` over the sample
    images ``D_i`` at the folder's ``lights`` (weights :func:`linbtf.io.relight.openlime_weights`,
    in the sRGB domain). With ``T`` linbtf's images
    (``255 srgb_encode(exposure * texture(model, l, view, method=method))``) at the measured
    lights and the :data:`FIT_LIGHTS` (the query lights ``Q``) and ``W`` OpenLIME's weights of the
    samples there, the samples are the ridge solution

        D = (W^T W + r I)^-1 (W^T T + r T_S),   r = FIT_RIDGE * mean(diag(W^T W)),

    ``T_S`` linbtf's images at the sample lights themselves (the ridge's prior).

    The samples are the measured lights and those of the :data:`FIT_LIGHTS` farther from every
    measured light than the measured lights' median spacing (the chord distance to their nearest
    neighbour): where the lights are sparse, samples at the measured lights alone cannot follow
    linbtf both at them and between and beyond them (psm cat, 12 lights: 26.7 dB against the
    smooth model at its own lights and 25.4 at unmeasured ones with them alone; 56.2 and 36.2 with
    the added samples, before the PCA and the 8 bits); where they are dense (the lion's 192) none
    is added, so the PCA's planes are not spent on more samples.

    Returns
    -------
    samples : ndarray, shape (S, h, w, 3)
    sample_lights : ndarray, shape (S, 3)
        The measured lights first, then the added ones.
    """
    light = np.asarray(light, dtype=np.float64)
    extra = _fit_lights()
    chord = np.linalg.norm(light[:, None] - light[None], axis=2)
    np.fill_diagonal(chord, np.inf)
    spacing = float(np.median(chord.min(axis=1))) if len(light) > 1 else np.inf
    far = np.linalg.norm(extra[:, None] - light[None], axis=2).min(axis=1) > spacing
    query = np.concatenate([light, extra])
    keep = np.concatenate([np.ones(len(light), bool), far])
    T = np.stack([255.0 * srgb_encode(exposure * texture(model, li, view_dir, method=method)) for li in query])
    W = openlime_weights(query, query[keep])  # (Q, S)
    G = W.T @ W
    r = FIT_RIDGE * float(np.mean(np.diag(G)))
    flat = T.reshape(len(T), -1)
    D = np.linalg.solve(G + r * np.eye(G.shape[0]), W.T @ flat + r * flat[keep])
    return D.reshape((G.shape[0],) + T.shape[1:]), query[keep]


def _view_rows(sampling, view: int | None, what: str = "the Relight format") -> np.ndarray:
    interp = pair_interpolator(sampling)
    nv = len(interp.view_rows)
    if view is None:
        if nv != 1:
            raise ShapeError(
                f"{what} has no view axis and this sampling has {nv} views: choose one with view= (--view) in [0, {nv})"
            )
        view = 0
    if not isinstance(view, (int, np.integer)) or not 0 <= view < nv:
        raise ShapeError(f"view must be an integer in [0, {nv}) (the sampling's distinct views), got {view!r}")
    return interp.view_rows[int(view)]


def write_relight(
    source,
    out,
    *,
    rank: int | None = None,
    view: int | None = None,
    planes: int = 9,
    quality: int = 95,
    exposure: float | None = None,
    method: str | None = None,
) -> Path:
    """Write the Relight web format of one view of a model (or BTF) into ``out``.

    Parameters
    ----------
    source : LinearModel or Btf
        A BTF is fitted first at ``rank``.
    out : path-like
        The folder; ``info.json`` and ``plane_*.jpg`` are written into it.
    rank : int, optional
        Components of the linbtf model evaluated (required for a BTF).
    view : int, optional
        Which distinct view direction (order of first use in the sampling); needed
        when the sampling has more than one.
    planes : int
        PCA coefficients written (``nplanes``), at most 3 x the number of lights.
    quality : int
        JPEG quality, 1 to 100.
    exposure : float, optional
        Scale of linear RGB before sRGB encoding; default the capture's one
        exposure (:func:`linbtf.render.capture_exposure`), as ``linbtf export``
        and the viewer use.
    method : {None, "smooth", "interpolate", "nearest"}
        None: the basis at each measured light is that light's image (Relight's own
        convention; OpenLIME's Gaussian blend of neighbouring lights then blurs even a
        measured light). A method: basis samples at the measured lights and at the
        :data:`FIT_LIGHTS` are fitted (:func:`openlime_samples`) so that OpenLIME's blend
        reproduces linbtf's evaluation by that method (:func:`linbtf.render.texture`) there.

    Returns
    -------
    Path
        ``out/info.json``.
    """
    model = as_model(source, rank)
    rows = _view_rows(model.sampling, view)
    nl = len(rows)
    if not isinstance(planes, (int, np.integer)) or not 1 <= planes <= 3 * nl:
        raise ShapeError(f"planes must be an integer in [1, {3 * nl}] (3 x {nl} lights), got {planes!r}")
    if not isinstance(quality, (int, np.integer)) or not 1 <= quality <= 100:
        raise ShapeError(f"quality must be an integer in [1, 100], got {quality!r}")
    if method is not None and method not in METHODS:
        raise ArgumentError(
            f"method must be None (the basis at the measured lights) or one of {METHODS}, got {method!r}"
        )
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ArgumentError(f"{out} exists and is not a folder")
    h, w = model.shape
    # the capture's one exposure (of the file as given, before a rank cut), as export and the viewer
    display, light, exposure = display_values(model, view, exposure, source=source)  # (L, h, w, 3), 0-255
    view_dir = model.sampling.view[rows[0]]
    if method is not None:
        display, light = openlime_samples(model, light, view_dir, exposure, method=method)
        nl = len(light)
    data = display.transpose(1, 2, 0, 3).reshape(h * w, 3 * nl)  # entry l * 3 + c
    inside = np.ones(h * w, dtype=bool)
    (H, W), pixels = image_layout(model)
    if pixels is not None:
        # Masked photographs go back into their image (as export --format ptm/rti does), not a 1-pixel strip:
        # the PCA is fitted to the object's pixels; those outside it (not measured) are black as far as
        # the planes allow.
        inside = np.zeros(H * W, dtype=bool)
        inside[pixels] = True
        data, h, w = to_image(data.astype(np.float64), model).reshape(H * W, 3 * nl), H, W

    mean = data[inside].mean(axis=0)
    mean_q = np.clip(np.rint(mean), 0, 255)
    # The components of the data about the *stored* mean: where the mean leaves 0-255 (fitted samples
    # of a bright view can), the first component carries the clipped part instead of losing it.
    _, _, V = truncated_svd((data[inside] - mean_q).astype(np.float32), int(planes), method="gram")
    E = V.T.astype(np.float64)  # (P, 3L) eigenvectors (truncated_svd's V is (3L, P))
    ranges = 127.0 / np.maximum(np.abs(E).max(axis=1), 1e-30)
    basis_q = np.clip(np.rint(127.0 + ranges[:, None] * E), 0, 255)
    E_q = (basis_q - 127.0) / ranges[:, None]  # the basis the decoder will see
    # Least squares through the P x P normal equations (m is large, P small): (m, P), 0-255 units.
    coef = np.linalg.solve(E_q @ E_q.T, E_q @ (data - mean_q).T).T

    lo = np.quantile(coef[inside], (1 - QUANTILE) / 2, axis=0)
    hi = np.quantile(coef[inside], (1 + QUANTILE) / 2, axis=0)
    hi = np.where(hi > lo, hi, lo + 1.0)
    q = np.clip(np.rint(255.0 * (coef - lo) / (hi - lo)), 0, 255).astype(np.uint8)
    info = {
        "width": w,
        "height": h,
        "format": "jpg",
        "type": "rbf",
        "colorspace": "mrgb",
        "nplanes": int(planes),
        "lights": light.reshape(-1).tolist(),
        "sigma": 0.125,
        "quality": int(quality),
        "basis": np.concatenate([mean_q[None], basis_q]).astype(int).reshape(-1).tolist(),
        "materials": [
            {"range": ranges.tolist(), "scale": ((hi - lo) / 255.0).tolist(), "bias": (-lo / (hi - lo)).tolist()}
        ],
        "linbtf": {"model": model.name, "exposure": float(exposure), "view": view_dir.tolist(), "method": method},
    }
    from PIL import Image

    for j in range(-(-planes // 3)):
        plane = np.zeros((h * w, 3), dtype=np.uint8)
        part = q[:, 3 * j : 3 * j + 3]
        plane[:, : part.shape[1]] = part
        buf = io.BytesIO()
        # RGB JPEG (no YCbCr transform) without chroma subsampling, as Relight writes them.
        Image.fromarray(plane.reshape(h, w, 3)).save(buf, "JPEG", quality=int(quality), subsampling=0, keep_rgb=True)
        write_file(out / f"plane_{j}.jpg", buf.getvalue())
    path = out / "info.json"
    write_file(path, json.dumps(info))
    return path
