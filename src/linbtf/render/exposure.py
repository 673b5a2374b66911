"""One automatic exposure per capture, shared by every image linbtf writes of it.

``linbtf export`` (PNG), the browser viewer's starting exposure and the Relight
web export all scale linear RGB by one number before the sRGB encoding. Chosen
per image, each relit image of a capture would be exposed for itself (a
grazing light brightened, a frontal one darkened) and images of one capture
would not compare. The rule, once, here:

    exposure = 1 / P, with P the :data:`PERCENTILE` th percentile of linear RGB
    (all three channels) over the source's values at its **measured** (light,
    view) pairs: up to :data:`MAX_ROWS` rows evenly spread over the sampling,
    times up to :data:`MAX_TEXELS` texels evenly spread over the image.

It depends on the capture alone (not on the light asked for), so every export,
the viewer and the Relight export of one model agree; it is computed once per
object and kept with it. For a model the values are its reconstruction at the
measured pairs (a model of a BTF and the BTF itself get nearly, not exactly,
the same number). A capture whose percentile is not positive (black) gets 1.
"""

from __future__ import annotations

import weakref

import numpy as np

from ..btf import Btf
from ..color import decode_rgb
from ..errors import ShapeError
from ..model import LinearModel
from .evaluate import evaluate_rows

__all__ = ["MAX_ROWS", "MAX_TEXELS", "PERCENTILE", "capture_exposure"]

#: The percentile of linear RGB mapped to white (1.0 before the sRGB encoding).
PERCENTILE = 99.5
#: Measured rows sampled (evenly spread): a dome's thousands of rows give the same percentile as a spread sample.
MAX_ROWS = 64
#: Texels sampled per row (evenly spread over the image).
MAX_TEXELS = 16384

_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _spread(n: int, k: int) -> np.ndarray:
    return np.unique(np.linspace(0, n - 1, min(n, k)).round().astype(np.int64))


def capture_exposure(source) -> float:
    """The automatic exposure of a model or BTF (the rule of this module).

    Parameters
    ----------
    source : LinearModel or Btf

    Returns
    -------
    float
        ``1 / P`` (positive), P the :data:`PERCENTILE` th percentile of the
        linear RGB of ``source`` at its measured pairs (1.0 when P <= 0).
    """
    if not isinstance(source, (LinearModel, Btf)):
        raise ShapeError(f"expected a LinearModel or a Btf, got {type(source).__name__}")
    cached = _CACHE.get(source)
    if cached is not None:
        return cached
    rows = _spread(source.sampling.n, MAX_ROWS)
    texels = _spread(source.shape[0] * source.shape[1], MAX_TEXELS)
    if isinstance(source, LinearModel):
        q_rows = np.repeat(rows, len(texels))[:, None]
        rgb = evaluate_rows(source, q_rows, np.ones(q_rows.shape), np.tile(texels, len(rows)))
    else:
        # Only the sampled entries are read (np.ix_), not the rows whole: the data may be out of core.
        values = np.stack(
            [np.asarray(source.data[c][np.ix_(rows, texels)], dtype=np.float64) for c in range(source.data.shape[0])]
        )  # (C, R, T)
        rgb = decode_rgb(values, source.color_model, source.channels, axis=0)
    rgb = np.asarray(rgb, dtype=np.float64)
    rgb = rgb[np.isfinite(rgb)]
    top = float(np.percentile(rgb, PERCENTILE)) if rgb.size else 0.0
    exposure = 1.0 / top if top > 0 else 1.0
    _CACHE[source] = exposure
    return exposure
