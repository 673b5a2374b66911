"""Tileable procedural fields: spectral noise, Worley cells, periodic sampling.

Every field is periodic over the (h, w) tile, so a synthetic sample has no
border: cast shadows and parallax wrap around instead of stopping at an edge,
and a material can be tiled over a rendered surface without seams.
"""

from __future__ import annotations

import numpy as np

from ..errors import ShapeError

__all__ = ["spectral_noise", "worley", "bilinear", "smoothstep", "gradient", "blur"]


def spectral_noise(
    shape, rng: np.random.Generator, *, beta: float = 2.0, scale=(1.0, 1.0), lowest: float = 1.0
) -> np.ndarray:
    """Periodic 1/f^beta noise by spectral synthesis, zero mean and unit variance.

    Parameters
    ----------
    shape : (int, int)
        (h, w) of the tile.
    rng : numpy.random.Generator
    beta : float
        Power-spectrum exponent: 2 is fractal Brownian, larger is smoother.
    scale : (float, float)
        Frequency stretch along (y, x); a larger value along one axis makes the
        field vary faster along it (anisotropic grain, threads).
    lowest : float
        Frequencies (in cycles per tile) below this are removed.

    Returns
    -------
    ndarray, shape (h, w), float64
    """
    h, w = shape
    fy = np.fft.fftfreq(h)[:, None] * h * scale[0]
    fx = np.fft.rfftfreq(w)[None, :] * w * scale[1]
    f = np.hypot(fy, fx)
    amp = np.where(f >= lowest, np.maximum(f, 1e-9) ** (-beta / 2.0), 0.0)
    white = rng.standard_normal((h, w))
    field = np.fft.irfft2(np.fft.rfft2(white) * amp, s=(h, w))
    std = field.std()
    return (field - field.mean()) / std if std > 0 else field


def worley(shape, n_points: int, rng: np.random.Generator):
    """Periodic Worley (cellular) distances to the nearest and second-nearest seed.

    Parameters
    ----------
    shape : (int, int)
    n_points : int
        Number of cell seeds in the tile.
    rng : numpy.random.Generator

    Returns
    -------
    f1, f2 : ndarray, shape (h, w)
        Distances in texels to the nearest and second-nearest seed.
    cell : ndarray of int, shape (h, w)
        Index of the nearest seed (the cell a texel belongs to).
    """
    h, w = shape
    n_points = max(2, int(n_points))
    seeds = rng.uniform(0, 1, (n_points, 2)) * (h, w)
    y, x = np.mgrid[0:h, 0:w]
    # The seeds in chunks, keeping the two nearest so far: (chunk, h, w) temporaries of at most
    # ~64 MB each. All seeds at once took 8 n_points h w bytes per temporary, several times over:
    # 15 GB at 400 x 400 texels (1,800 cells), which the full UBO2014 material was killed for.
    # Each distance is computed by the same operations, so f1 and f2 do not depend on the chunking.
    step = max(1, (1 << 23) // (h * w))
    f1 = np.full((h, w), np.inf)
    f2 = np.full((h, w), np.inf)
    cell = np.zeros((h, w), dtype=np.intp)
    for a in range(0, n_points, step):
        sd = seeds[a : a + step]
        dy = np.abs(y[None] - sd[:, 0, None, None])
        dx = np.abs(x[None] - sd[:, 1, None, None])
        # The two nearest so far and this chunk's distances: argpartition with kth = 1 puts the
        # nearest at 0 and the second at 1. Index 0 or 1 keeps the cell (1 only on a tie with f1).
        cand = np.concatenate([f1[None], f2[None], np.hypot(np.minimum(dy, h - dy), np.minimum(dx, w - dx))])
        order = np.argpartition(cand, 1, axis=0)[:2]
        f1, f2 = np.take_along_axis(cand, order, axis=0)
        cell = np.where(order[0] >= 2, order[0] - 2 + a, cell)
    return f1, f2, cell


def smoothstep(e0: float, e1: float, x):
    """Hermite step from 0 at ``e0`` to 1 at ``e1``."""
    t = np.clip((np.asarray(x, dtype=np.float64) - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def gradient(field: np.ndarray):
    """Periodic central differences (d/dx, d/dy) of an (h, w) field, per texel."""
    gx = 0.5 * (np.roll(field, -1, axis=1) - np.roll(field, 1, axis=1))
    gy = 0.5 * (np.roll(field, -1, axis=0) - np.roll(field, 1, axis=0))
    return gx, gy


def blur(field: np.ndarray, sigma: float) -> np.ndarray:
    """Periodic Gaussian blur of ``(..., h, w)`` fields over the last two axes (``sigma`` in texels).

    Multiplies the spectrum by the Gaussian's transfer function
    ``exp(-2 pi^2 sigma^2 f^2)``, so the blur wraps around the tile like every field here.
    """
    h, w = field.shape[-2:]
    fy = np.fft.fftfreq(h)[:, None]
    fx = np.fft.rfftfreq(w)[None, :]
    gain = np.exp(-2.0 * np.pi**2 * sigma**2 * (fy * fy + fx * fx))
    return np.fft.irfft2(np.fft.rfft2(field, axes=(-2, -1)) * gain, s=(h, w), axes=(-2, -1))


def bilinear(field: np.ndarray, x, y, *, layers=None) -> np.ndarray:
    """Sample a periodic field at real texel coordinates, bilinearly.

    Parameters
    ----------
    field : ndarray, shape (..., h, w)
        Leading axes are carried along (e.g. colour channels first).
    x, y : ndarray, same shape
        Coordinates in texels; texel (i, j) sits at x = j, y = i.
    layers : ndarray of int, shape (R,), optional
        Sample only these layers of a (L, h, w) field: the result equals
        ``bilinear(field[layers], x, y)`` without the (R, h, w) copy that
        ``field[layers]`` makes (the shadow maps of a 400 x 400 texel view
        are 97 MB; copying them for every block of texels was two thirds of
        a full-size render).

    Returns
    -------
    ndarray, shape field.shape[:-2] + x.shape (``(R,) + x.shape`` with ``layers``)
    """
    h, w = field.shape[-2:]
    x0f = np.floor(x)
    y0f = np.floor(y)
    fx = (x - x0f).astype(field.dtype, copy=False)
    fy = (y - y0f).astype(field.dtype, copy=False)
    x0 = x0f.astype(np.intp) % w
    y0 = y0f.astype(np.intp) % h
    x1 = (x0 + 1) % w
    y1 = (y0 + 1) % h
    if layers is None:

        def at(yi, xi):
            return field[..., yi, xi]
    else:
        if field.ndim != 3:
            raise ShapeError(f"bilinear: layers= needs a (L, h, w) field, got shape {field.shape}")
        li = np.asarray(layers, dtype=np.intp).reshape((-1,) + (1,) * np.ndim(x))

        def at(yi, xi):
            return field[li, yi, xi]  # one gather of (R,) + x.shape values

    top = at(y0, x0) * (1 - fx) + at(y0, x1) * fx
    bot = at(y1, x0) * (1 - fx) + at(y1, x1) * fx
    return top * (1 - fy) + bot * fy
