"""Show a BTF the way a renderer would: mapped onto a lit sphere.

For every pixel of an orthographic view of a unit sphere, the light and view
directions are expressed in the local tangent frame, the nearest sampled
angle pair is looked up (a k-d tree over the six coordinates of (light, view)),
and the texel is found from the sphere's (u, v) coordinates, tiled. This is
the nearest-neighbour BTF lookup of a real-time renderer, without
interpolation, so what the picture shows is the data itself.
"""

from __future__ import annotations

import numpy as np

from ..btf import Btf
from ..errors import ShapeError

__all__ = ["render_sphere"]


def render_sphere(btf: Btf, *, light=(0.5, 0.6, 0.62), size: int = 192, tiles: float = 3.0) -> np.ndarray:
    """Render an RGB BTF on a sphere lit by a directional light.

    Parameters
    ----------
    btf : Btf
        Any colour model; converted to linear RGB.
    light : (3,) array_like
        Light direction in the camera frame (camera on +z, orthographic).
    size : int
        Image side in pixels.
    tiles : float
        Repetitions of the texture around the sphere's equator.

    Returns
    -------
    ndarray, shape (size, size, 3), float32
        Linear RGB radiance; 0 outside the sphere and where the light is below
        the local horizon.
    """
    from scipy.spatial import cKDTree

    if btf.color_model == "custom":
        raise ShapeError("render_sphere needs a BTF in a colour model, not custom channels")
    rgb = btf.to_color_model("rgb")
    L = np.asarray(light, dtype=np.float64)
    L = L / np.linalg.norm(L)
    t = (np.arange(size) + 0.5) / size * 2 - 1
    px, py = np.meshgrid(t, -t)
    inside = px**2 + py**2 < 1
    N = np.stack([px[inside], py[inside], np.sqrt(1 - px[inside] ** 2 - py[inside] ** 2)], axis=1)
    T = np.cross([0.0, 1.0, 0.0], N)
    T /= np.maximum(np.linalg.norm(T, axis=1, keepdims=True), 1e-12)
    Bt = np.cross(N, T)
    V = np.array([0.0, 0.0, 1.0])
    l_loc = np.stack([T @ L, Bt @ L, N @ L], axis=1)
    v_loc = np.stack([T @ V, Bt @ V, N @ V], axis=1)
    lit = l_loc[:, 2] > 0
    tree = cKDTree(np.hstack([btf.sampling.light, btf.sampling.view]))
    _, rows = tree.query(np.hstack([l_loc[lit], v_loc[lit]]))
    h, w = btf.shape
    u = (np.arctan2(N[:, 0], N[:, 2]) / (2 * np.pi) + 0.5) * tiles
    v = (np.arcsin(np.clip(N[:, 1], -1, 1)) / np.pi + 0.5) * tiles / 2
    col = (np.floor(u * w).astype(int) % w) + w * (np.floor((1 - v) * h).astype(int) % h)
    values = np.zeros((N.shape[0], 3), dtype=np.float32)
    values[lit] = rgb.data[:, rows, col[lit]].T
    img = np.zeros((size, size, 3), dtype=np.float32)
    img[inside] = values
    return img
