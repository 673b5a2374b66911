"""Render a procedural surface for every angle pair of a sampling.

The renderer produces the linear HDR RGB BTF of a :class:`Surface` that is a
height field over a flat, periodic reference plane:

- **parallax and masking**: the camera ray through each texel's point on the
  reference plane (at the mean height) is marched down the height field; the
  first intersection is what the texel shows, so high parts hide low ones and
  appear displaced away from the camera, as in a measured BTF;
- **cast shadows**: a visibility map per light direction, from a march along
  the light over the height field (soft-edged to avoid aliasing), sampled at
  the visible point;
- **reflectance**: Lambertian albedo plus a GGX microfacet lobe with Smith
  masking-shadowing and Schlick's Fresnel, with spatially varying roughness
  and specular colour (Walter et al. 2007), evaluated with the local normal of
  the height field;
- **ambient / interreflection**: ``ambient * albedo * AO * cos(theta_l)``, with
  the ambient occlusion AO the mean visibility over the sampling's lights.

Values are radiance for a directional light of unit irradiance at normal
incidence, so the cosine factor is included (the UBO2014 "cosine flag").
Rendering is grouped by unique view (one ray march each) and unique light
(one shadow map each), vectorised over texels and lights.

References
----------
.. [1] Walter, Marschner, Li, Torrance, "Microfacet models for refraction
   through rough surfaces", EGSR 2007.
.. [2] Dana, van Ginneken, Nayar, Koenderink, "Reflectance and texture of
   real-world surfaces", ACM TOG 18(1), 1999.
"""

from __future__ import annotations

import numpy as np

from ..sampling import Sampling
from .noise import bilinear, gradient
from .surfaces import Surface

__all__ = ["render", "shadow_maps", "trace_views"]

_F = np.float32
_STEP = 0.5  # march step in texels: below the Nyquist spacing of the height field
_SOFT = 0.15  # height (texels) over which a shadow edge fades, against aliasing


def _unique_directions(v: np.ndarray):
    """Unique rows of v (rounded to 1e-9) and the index of each row's unique entry."""
    key = np.round(v, 9)
    uniq, inv = np.unique(key, axis=0, return_inverse=True)
    return uniq, inv.reshape(-1)


def shadow_maps(height: np.ndarray, lights: np.ndarray, *, batch: int = 16) -> np.ndarray:
    """Soft visibility of each texel towards each light.

    Parameters
    ----------
    height : ndarray, shape (h, w)
        Height field in texel units (periodic).
    lights : ndarray, shape (L, 3)
        Unit light directions.
    batch : int
        Lights marched together.

    Returns
    -------
    ndarray, shape (L, h, w), float32
        1 lit, 0 shadowed.
    """
    h, w = height.shape
    hf = height.astype(_F)
    relief = float(hf.max() - hf.min())
    vis = np.ones((len(lights), h, w), dtype=_F)
    yy, xx = np.mgrid[0:h, 0:w].astype(_F)
    horiz = np.hypot(lights[:, 0], lights[:, 1])
    # Lights sorted by elevation so that a batch shares a similar march length.
    order = np.argsort(-lights[:, 2] / np.maximum(horiz, 1e-12))
    for b0 in range(0, len(order), batch):
        idx = order[b0 : b0 + batch]
        idx = idx[horiz[idx] > 1e-9]  # a light at the zenith casts no shadow on a height field
        if idx.size == 0 or relief == 0:
            continue
        d = (lights[idx, :2] / horiz[idx, None]).astype(_F)  # horizontal unit direction
        rise = (lights[idx, 2] / horiz[idx]).astype(_F)  # height gained per texel
        reach = min(relief / max(float(rise.min()), 1e-6), float(max(h, w)))
        margin = np.full((idx.size, h, w), np.inf, dtype=_F)
        for s in np.arange(_STEP, reach + _STEP, _STEP, dtype=_F):
            hs = bilinear(hf, xx[None] + s * d[:, 0, None, None], yy[None] + s * d[:, 1, None, None])
            np.minimum(margin, hf[None] + s * rise[:, None, None] - hs, out=margin)
        vis[idx] = np.clip(0.5 + margin / (2 * _SOFT), 0, 1)
    return vis


def trace_views(height: np.ndarray, views: np.ndarray):
    """Visible surface point of every texel for each view direction.

    The camera ray through texel (x, y) of the reference plane (the mean
    height) is followed from above the highest point down to its first
    intersection with the height field, refined by a secant step.

    Parameters
    ----------
    height : ndarray, shape (h, w)
    views : ndarray, shape (V, 3)

    Returns
    -------
    x, y : ndarray, shape (V, h * w), float32
        Texel coordinates of the visible points (periodic, not wrapped).
    """
    h, w = height.shape
    hf = height.astype(_F)
    href, hmax, hmin = float(hf.mean()), float(hf.max()), float(hf.min())
    yy, xx = np.mgrid[0:h, 0:w].reshape(2, -1).astype(_F)
    out_x = np.empty((len(views), h * w), dtype=_F)
    out_y = np.empty_like(out_x)
    for vi, v in enumerate(views):
        horiz = float(np.hypot(v[0], v[1]))
        if horiz < 1e-9 or hmax == hmin:
            out_x[vi], out_y[vi] = xx, yy
            continue
        d = v[:2] / horiz
        rise = float(v[2]) / horiz
        # s: signed horizontal distance from the reference point towards the camera.
        s_top = (hmax - href) / rise + _STEP
        s_bot = (hmin - href) / rise - _STEP
        steps = np.arange(s_top, s_bot - _STEP, -_STEP, dtype=_F)
        found = np.zeros(h * w, dtype=bool)
        s_hit = np.full(h * w, steps[-1], dtype=_F)
        g_prev = np.full(h * w, np.inf, dtype=_F)
        s_prev = np.full(h * w, steps[0], dtype=_F)
        for s in steps:
            g = (href + s * rise) - bilinear(hf, xx + s * d[0], yy + s * d[1])
            new = (~found) & (g <= 0)
            if new.any():
                # Secant between the last point above the surface and the first below it.
                gp = g_prev[new]
                t = np.where(np.isfinite(gp), gp / np.maximum(gp - g[new], 1e-12), 0.0)
                s_hit[new] = s_prev[new] - t * (s_prev[new] - s)
                found |= new
                if found.all():
                    break
            g_prev = np.where(found, g_prev, g)
            s_prev = np.where(found, s_prev, s)
        out_x[vi] = xx + s_hit * d[0]
        out_y[vi] = yy + s_hit * d[1]
    return out_x, out_y


def _normals(height: np.ndarray) -> np.ndarray:
    gx, gy = gradient(height.astype(np.float64))
    n = np.stack([-gx, -gy, np.ones_like(gx)])
    return (n / np.linalg.norm(n, axis=0)).astype(_F)  # (3, h, w)


def render(surface: Surface, sampling: Sampling, *, progress: bool = False) -> np.ndarray:
    """Linear RGB BTF of a surface on a sampling.

    Parameters
    ----------
    surface : Surface
    sampling : Sampling
    progress : bool
        Show a progress bar over view directions.

    Returns
    -------
    ndarray, shape (3, n, h * w), float32
        Row r is angle pair r of ``sampling``; column x + w * y is texel (x, y).
    """
    from tqdm.auto import tqdm

    h, w = surface.height.shape
    m = h * w
    lights_u, light_of_row = _unique_directions(sampling.light)
    views_u, view_of_row = _unique_directions(sampling.view)

    vis = shadow_maps(surface.height, lights_u)
    # Ambient occlusion: cosine-weighted mean visibility over the sampled lights.
    cos_w = np.maximum(lights_u[:, 2], 0).astype(_F)
    ao = np.tensordot(cos_w / max(cos_w.sum(), 1e-12), vis, axes=1)

    normals = _normals(surface.height)
    fields = np.concatenate([normals, surface.albedo.astype(_F), surface.f0.astype(_F),
                             (surface.roughness.astype(_F) ** 4)[None], ao[None]])  # alpha^2, alpha = roughness^2
    hx, hy = trace_views(surface.height, views_u)

    out = np.empty((3, sampling.n, m), dtype=_F)
    rows_of_view = np.argsort(view_of_row, kind="stable")
    bounds = np.searchsorted(view_of_row[rows_of_view], np.arange(len(views_u) + 1))
    inv_pi = _F(1 / np.pi)
    for vi in tqdm(range(len(views_u)), desc="render", unit="view", disable=not progress, leave=False):
        rows = rows_of_view[bounds[vi] : bounds[vi + 1]]
        if rows.size == 0:
            continue
        v = views_u[vi].astype(_F)
        x, y = hx[vi], hy[vi]
        f = bilinear(fields, x, y)  # (12, m)
        n = f[0:3] / np.linalg.norm(f[0:3], axis=0)
        albedo, f0, a2, ambient_occ = f[3:6], f[6:9], f[9], f[10]
        L = sampling.light[rows].astype(_F)  # (R, 3)
        li = light_of_row[rows]
        # Visibility of each row's light at the visible points, bilinear over the shadow maps.
        shadow = bilinear(vis[li], x, y)  # (R, m)
        nl = np.maximum(L @ n, 0)  # (R, m)
        nv = np.maximum(v @ n, 1e-4)  # (m,)
        hv = L + v
        hv /= np.linalg.norm(hv, axis=1, keepdims=True)
        nh = np.clip(hv @ n, 0, 1)
        vh = np.clip(hv @ v, 0, 1)  # (R,)
        denom = nh * nh * (a2 - 1) + 1
        D = a2 / (np.pi * denom * denom)
        g1v = 2 * nv / (nv + np.sqrt(a2 + (1 - a2) * nv * nv))
        g1l = 2 * nl / (nl + np.sqrt(a2 + (1 - a2) * nl * nl) + 1e-12)
        spec = D * g1l * g1v / (4 * nv)  # times nl / nl: the cosine cancels the BRDF's 1/nl
        schlick = ((1 - vh) ** 5)[:, None]
        amb = surface.ambient * ambient_occ * np.maximum(L[:, 2], 0)[:, None]  # (R, m)
        for c in range(3):
            fres = f0[c] + (1 - f0[c]) * schlick
            out[c, rows] = shadow * (albedo[c] * inv_pi * nl + fres * spec) + albedo[c] * amb
    return out
