"""A linear model as GPU textures: quantised coefficients, a half-float basis, page metadata.

The browser evaluates ``value_c(texel) = sum_i u_c,i(light, view) x_c,i(texel)`` with
``u`` the basis rows of measured pairs blended with the weights of one of
:data:`linbtf.render.METHODS` (:class:`linbtf.render.PairInterpolator`'s barycentric
blend, the nearest pair, or the smooth model whose per-light-set data,
:meth:`linbtf.render.SmoothHemisphere.to_dict`, is ``meta["smooth"]``), recomputed in
``web/directions.js``, and ``x = S V^T`` the texel's coefficients
(:func:`linbtf.render.evaluate`, docs/architecture.md section 1). The layout, shared with
``web/renderer.js``:

- each channel c has its own ``L_c = ceil(K_c / 4)`` RGBA "layers" (``K_c`` its rank,
  padded with zero components to ``4 L_c``): components ``4 l .. 4 l + 3`` of channel c
  form layer ``g = O_c + l``, ``O_c = L_0 + ... + L_{c-1}`` (``meta["layerOffsets"]``,
  ``[O_0, ..., O_C]`` with ``O_C = G`` the layer count). A 21/1/1 model takes 6 + 1 + 1
  layers, not 3 x 6; the page's rank slider at ``k`` shows each channel at
  ``min(k, K_c)``, as :meth:`linbtf.model.LinearModel.channel_ranks`;
- **basis**: float16, entry ``e = row * G + g`` of an RGBA texture ``BASIS_WIDTH`` wide,
  row-major (the texture is indexed by angle pair);
- **coefficients**: one RGBA layer of ``h x w`` texels per g, as unsigned 8 or 16 bit
  integers with a scale and bias per component (``x = q * scale + bias``, the range of
  that component over the texels), or as float16 (scale 1, bias 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..btf import Btf
from ..color import COLOR_MODELS, EPS, YUV_TO_RGB, decode_rgb
from ..errors import ColorError, ShapeError
from ..model import LinearModel
from ..render import capture_exposure, pair_interpolator, smooth_interpolator
from ..workflows.layout import image_layout

__all__ = ["PRECISIONS", "BASIS_WIDTH", "Packed", "pack", "preset_rows"]

#: Coefficient encodings: unsigned 8 / 16 bit with per-component scale and bias, or half floats.
PRECISIONS = {"u8": np.uint8, "u16": np.uint16, "f16": np.float16}
#: Width of the basis texture in RGBA texels (every WebGL2 implementation we know has >= 4096).
BASIS_WIDTH = 4096
#: The largest texture side WebGL2 guarantees in practice (SwiftShader's limit).
MAX_SIDE = 8192
#: Array-texture layers available (SwiftShader and desktop GPUs: 2048; WebGL2 guarantees 256).
MAX_LAYERS = 2048
#: Measured images kept for the comparison: every one when they fit in this many bytes (half-float RGBA)
#: and in :data:`MAX_LAYERS` layers, else those of the presets.
REFERENCE_BYTES = 48 << 20
#: Largest light set whose smooth model the page carries: its matrix G is (d + 4) x d numbers of JSON
#: (151 lights: 0.5 MB), and choosing it costs O(d^3) per candidate; larger sets are shown without "smooth".
MAX_SMOOTH_LIGHTS = 1024


@dataclass
class Packed:
    """The page data of one model: JSON-ready ``meta`` and the binary arrays.

    Attributes
    ----------
    meta : dict
        Everything ``web/main.js`` reads besides the arrays (``rank``, ``layerOffsets``,
        ``coef`` scales and biases, the interpolator, presets, defaults).
    basis : ndarray, float16, shape (basis_height, BASIS_WIDTH, 4)
    coef : ndarray, shape (G, h, w, 4), uint8 / uint16 / float16
    reference : ndarray, float16, shape (R, h, w, 4), or None
        Linear RGB (alpha 1) of the measured images at ``meta["reference"]["rows"]``.
    mask : ndarray, uint8, shape (h, w), or None
        For masked photographs (columns = the object's pixels, :mod:`linbtf.workflows.layout`):
        255 at the columns' pixels, 0 elsewhere; the page shows the image with black outside.
    """

    meta: dict
    basis: np.ndarray
    coef: np.ndarray
    reference: np.ndarray | None = None
    mask: np.ndarray | None = None

    def bytes_per_texel(self) -> dict[str, float]:
        """Data size per texel: the coefficients alone, and with the basis shared out."""
        m = self.coef.shape[1] * self.coef.shape[2]
        return {"coefficients": self.coef.nbytes / m, "with_basis": (self.coef.nbytes + self.basis.nbytes) / m}


def canonical_channels(model: LinearModel) -> tuple[str, ...]:
    """The model's channels in the order the page decodes them (that of its colour model).

    Raises
    ------
    ColorError
        When :func:`linbtf.color.decode_rgb` cannot turn these channels into RGB.
    """
    if model.color_model not in COLOR_MODELS:
        raise ColorError(
            f"model {model.name!r} has colour model {model.color_model!r}; the viewer decodes {sorted(COLOR_MODELS)}"
        )
    names = model.channel_names
    decode_rgb(np.zeros(len(names)), model.color_model, names)  # refuses what it cannot decode
    full = COLOR_MODELS[model.color_model]
    return full if set(names) == set(full) else names


def preset_rows(sampling, count: int) -> np.ndarray:
    """``count`` measured pairs spread over the sampling (greedy farthest point).

    The first is the pair nearest to frontal light and view; each next one the row
    farthest, in the sum of squared chord lengths of light and view, from those taken.
    """
    count = min(int(count), sampling.n)
    L, V = sampling.light, sampling.view
    first = int(pair_interpolator(sampling).nearest(np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 1.0])))
    rows = [first]
    dist = np.sum((L - L[first]) ** 2, axis=1) + np.sum((V - V[first]) ** 2, axis=1)
    for _ in range(count - 1):
        nxt = int(np.argmax(dist))
        rows.append(nxt)
        dist = np.minimum(dist, np.sum((L - L[nxt]) ** 2, axis=1) + np.sum((V - V[nxt]) ** 2, axis=1))
    return np.asarray(rows, dtype=np.int64)


def _quantise(x: np.ndarray, dtype) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-row (component) quantisation of x (P, m): integers q, scale, bias with x ~ q * scale + bias."""
    if dtype == np.float16:
        return x.astype(np.float16), np.ones(len(x)), np.zeros(len(x))
    top = np.iinfo(dtype).max
    lo, hi = x.min(axis=1), x.max(axis=1)
    scale = np.where(hi > lo, (hi - lo) / top, 1.0)
    q = np.rint((x - lo[:, None]) / scale[:, None])
    return np.clip(q, 0, top).astype(dtype), scale, lo


def pack(
    model: LinearModel,
    *,
    precision: str = "u16",
    reference: Btf | None = None,
    presets: int = 24,
    name: str | None = None,
    exposure: float | None = None,
) -> Packed:
    """Textures and metadata of a model for ``web/main.js``.

    Parameters
    ----------
    model : LinearModel
        Any linbtf model whose channels decode to RGB (all of its colour model's,
        or the luminance alone); every channel at its own rank (the page's slider runs
        to the largest, K).
    precision : {"u8", "u16", "f16"}
        Coefficient encoding (:data:`PRECISIONS`).
    reference : Btf, optional
        The measured data of the model (same sampling and texels): its images are
        kept for the side-by-side comparison, every one where they fit
        (:data:`REFERENCE_BYTES`, :data:`MAX_LAYERS`), else those at the presets.
    presets : int
        Number of measured pairs offered as presets (and kept from ``reference``).
    name : str, optional
        Shown in the page; default the model's name.
    exposure : float, optional
        The page's starting exposure; default the model's capture exposure
        (:func:`linbtf.render.capture_exposure`). :func:`~linbtf.view.write_viewer`
        passes that of the source it was given (before any truncation), so the
        page starts where ``linbtf export`` of the same file does.

    Returns
    -------
    Packed
    """
    if precision not in PRECISIONS:
        raise ShapeError(f"precision must be one of {sorted(PRECISIONS)}, got {precision!r}")
    if not isinstance(model, LinearModel):
        raise ShapeError(f"expected a LinearModel, got {type(model).__name__}")
    if presets < 1:
        raise ShapeError(f"presets must be >= 1, got {presets}")
    channels = canonical_channels(model)
    # Masked photographs are shown in their image (the columns at their pixels), not as a 1 x m strip.
    (h, w), pixels = image_layout(model)
    if max(h, w) > MAX_SIDE:
        raise ShapeError(f"a {w} x {h} texture exceeds the {MAX_SIDE}-texel limit of WebGL textures; crop it first")
    ranks = model.ranks
    K = max(ranks[ch] for ch in channels)
    C = len(channels)
    layers = [-(-ranks[ch] // 4) for ch in channels]  # L_c: each channel its own
    offsets = np.concatenate([[0], np.cumsum(layers)]).astype(int)  # O_0 .. O_C
    G = int(offsets[-1])
    n, m = model.sampling.n, model.shape[0] * model.shape[1]

    basis = np.zeros((n, G, 4), dtype=np.float16)
    comps = np.zeros((G * 4, m), dtype=np.float64)  # one column per model column (texel or masked pixel)
    for c, ch in enumerate(channels):
        cm, k, L, o = model[ch], ranks[ch], layers[c], int(offsets[c])
        U = np.zeros((n, 4 * L))
        U[:, :k] = cm.U[:, :k]
        basis[:, o : o + L, :] = U.reshape(n, L, 4).astype(np.float16)
        comps[4 * o : 4 * o + k] = cm.S[:k, None].astype(np.float64) * cm.V[:, :k].T
    if G > MAX_LAYERS:
        raise ShapeError(
            f"{C} channels of ranks {'/'.join(str(ranks[ch]) for ch in channels)} need {G} texture layers "
            f"of 4 components, over the {MAX_LAYERS} that WebGL2 implementations offer; lower --rank"
        )
    texels = n * G
    height = -(-texels // BASIS_WIDTH)
    if height > MAX_SIDE:
        raise ShapeError(
            f"the basis ({n} pairs x {G * 4} components) needs a {BASIS_WIDTH} x {height} texture, "
            f"over the {MAX_SIDE} limit; lower --rank"
        )
    flat = np.zeros((height * BASIS_WIDTH, 4), dtype=np.float16)
    flat[:texels] = basis.reshape(texels, 4)
    q, scale, bias = _quantise(comps, PRECISIONS[precision])  # over the columns alone, not the pixels outside
    mask = None
    if pixels is not None:
        q = _scatter(q, pixels, h * w)
        mask = _scatter(np.full((1, m), 255, dtype=np.uint8), pixels, h * w).reshape(h, w)
    coef = np.ascontiguousarray(q.reshape(G, 4, h, w).transpose(0, 2, 3, 1))

    rows = preset_rows(model.sampling, presets)
    ref_rows = rows
    if reference is not None and n <= MAX_LAYERS and n * m * 8 <= REFERENCE_BYTES:
        ref_rows = np.arange(n, dtype=np.int64)  # every measured image: compare at the nearest measured pair
    if exposure is None:
        exposure = capture_exposure(model)  # the capture's one exposure, as export and the Relight export
    elif not (np.isfinite(exposure) and exposure > 0):
        raise ShapeError(f"exposure must be a positive number, got {exposure!r}")
    ref = None
    if reference is not None:
        ref = _reference_images(model, reference, ref_rows, pixels, (h, w))
    meta = {
        "name": name or model.name,
        "shape": [h, w],
        "masked": mask is not None,
        "colorModel": model.color_model,
        "channels": list(channels),
        "rank": int(K),
        "ranks": [int(ranks[ch]) for ch in channels],
        "layerOffsets": [int(v) for v in offsets],
        "coef": {"format": precision, "scale": scale.tolist(), "bias": bias.tolist()},
        "basis": {"format": "f16", "width": BASIS_WIDTH, "height": int(height)},
        "sampling": {"name": model.sampling.name, "n": int(n)},
        "interpolator": pair_interpolator(model.sampling).to_dict(),
        # The smooth angular model of this model (linbtf.render.angular), one entry per light set of "interpolator".
        "smooth": _smooth_meta(model),
        "presets": rows.tolist(),
        "defaults": {"light": [45.0, 0.0], "view": [0.0, 0.0], "exposure": float(exposure), "method": "interpolate"},
        "reference": {"rows": ref_rows.tolist(), "name": reference.name} if reference is not None else None,
        "eps": EPS,
        "yuvToRgb": YUV_TO_RGB.tolist(),
    }
    return Packed(meta, flat.reshape(height, BASIS_WIDTH, 4), coef, ref, mask)


def _scatter(values: np.ndarray, pixels: np.ndarray, size: int) -> np.ndarray:
    """(P, m) column values at their image pixels of (P, size), zero elsewhere."""
    out = np.zeros((values.shape[0], size), dtype=values.dtype)
    out[:, pixels] = values
    return out


def _smooth_meta(model: LinearModel) -> list | None:
    """Each light set's :meth:`~linbtf.render.SmoothHemisphere.to_dict`, or None over :data:`MAX_SMOOTH_LIGHTS`."""
    if max(len(h.directions) for h in pair_interpolator(model.sampling).lights) > MAX_SMOOTH_LIGHTS:
        return None
    return [h.to_dict() for h in smooth_interpolator(model).lights]


def _reference_images(model: LinearModel, btf: Btf, rows: np.ndarray, pixels, image) -> np.ndarray:
    if btf.sampling != model.sampling or btf.shape != model.shape:
        raise ShapeError(
            f"reference {btf.name!r} ({btf.n} pairs, {btf.shape}) does not match the model "
            f"({model.sampling.n} pairs, {model.shape}): it must be the BTF the model was fitted to"
        )
    if btf.color_model == "custom":
        raise ColorError(f"reference {btf.name!r} has custom channels {btf.channels}; it cannot be shown as RGB")
    rgb = decode_rgb(btf.data[:, rows, :], btf.color_model, btf.channels, axis=0)  # (3, R, m)
    out = np.ones((len(rows), model.shape[0] * model.shape[1], 4), dtype=np.float16)
    out[..., :3] = np.moveaxis(rgb, 0, -1).astype(np.float16)
    if pixels is not None:
        full = np.zeros((len(rows), image[0] * image[1], 4), dtype=np.float16)
        full[:, pixels] = out
        out = full
    return out.reshape(len(rows), *image, 4)
