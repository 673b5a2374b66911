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
  and specular colour (Walter et al. 2007), written in slope space (Heitz
  2014) so that its width is a 2 x 2 matrix ``alpha^2 I + slope_cov``: the
  sub-texel slopes of the surface's footprint (LEAN mapping) and oriented
  fibres widen and orient the lobe; the diffuse term uses the footprint-mean
  normal, whose length below 1 is the sub-texel normals' spread;
- **ambient / interreflection**: ``ambient * albedo * AO * cos(theta_l)``, with
  the ambient occlusion AO the mean visibility over the sampling's lights,
  plus one bounce into the occluded part, ``interreflection * (1 - AO) *
  albedo * blur(albedo) * cos(theta_l)``: cavities take the tint of the
  material around them.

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
.. [3] Heitz, "Understanding the masking-shadowing function in microfacet-based
   BRDFs", JCGT 3(2), 2014 (the slope-space form of the anisotropic GGX).
.. [4] Olano, Baker, "LEAN mapping", I3D 2010.
"""

from __future__ import annotations

import numpy as np

from ..errors import ShapeError
from ..sampling import Sampling
from .noise import bilinear, blur, gradient
from .surfaces import Surface

__all__ = ["render", "render_blocks", "shadow_maps", "trace_views"]

_F = np.float32
_STEP = 0.5  # march step in texels: below the Nyquist spacing of the height field
_SOFT = 0.15  # height (texels) over which a shadow edge fades, against aliasing
_BOUNCE = 2.0  # texels: the reach (Gaussian sigma) of the neighbourhood an interreflection comes from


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


class _Scene:
    """What every texel block of a render shares: shadow maps, traced views, the shading fields."""

    def __init__(self, surface: Surface, sampling: Sampling):
        h, w = surface.height.shape
        self.n, self.m = sampling.n, h * w
        self.sampling = sampling
        lights_u, self.light_of_row = _unique_directions(sampling.light)
        self.views_u, view_of_row = _unique_directions(sampling.view)
        self.vis = shadow_maps(surface.height, lights_u)
        # Ambient occlusion: cosine-weighted mean visibility over the sampled lights.
        cos_w = np.maximum(lights_u[:, 2], 0).astype(_F)
        ao = np.tensordot(cos_w / max(cos_w.sum(), 1e-12), self.vis, axes=1).astype(np.float64)
        normals = _normals(surface.height) if surface.normal is None else surface.normal.astype(_F)
        albedo = surface.albedo.astype(np.float64)
        # Sky light times occlusion, plus one bounce off the neighbouring material into what is occluded:
        # the bounce carries the neighbours' albedo, so cavities are tinted (albedo x neighbour albedo).
        ambient = surface.ambient * ao[None] * albedo
        if surface.interreflection > 0:
            ambient = ambient + surface.interreflection * (1 - ao)[None] * albedo * blur(albedo, _BOUNCE)
        # Slope-space GGX: width A = alpha^2 I + the sub-texel slope covariance (alpha = roughness^2).
        a2 = surface.roughness.astype(np.float64) ** 4
        cov = np.zeros((3, h, w)) if surface.slope_cov is None else surface.slope_cov.astype(np.float64)
        axx, axy, ayy = a2 + cov[0], cov[1], a2 + cov[2]
        det = axx * ayy - axy * axy
        lobe = np.stack([ayy / det, -axy / det, axx / det, 1 / np.sqrt(det), 0.5 * (axx + ayy)])
        self.fields = np.concatenate(
            [normals, albedo.astype(_F), surface.f0.astype(_F), lobe.astype(_F), ambient.astype(_F)]
        )  # (17, h, w)
        self.hx, self.hy = trace_views(surface.height, self.views_u)
        rows_of_view = np.argsort(view_of_row, kind="stable")
        bounds = np.searchsorted(view_of_row[rows_of_view], np.arange(len(self.views_u) + 1))
        self.view_rows = [rows_of_view[bounds[v] : bounds[v + 1]] for v in range(len(self.views_u))]

    def shade_view(self, vi: int, cols: slice, out: np.ndarray) -> None:
        """Radiance of view ``vi``'s rows at texels ``cols`` into ``out`` (3, n, cols), its own columns."""
        rows = self.view_rows[vi]
        if rows.size == 0:
            return
        inv_pi = _F(1 / np.pi)
        v = self.views_u[vi].astype(_F)
        x, y = self.hx[vi, cols], self.hy[vi, cols]
        f = bilinear(self.fields, x, y)  # (17, b)
        length = np.linalg.norm(f[0:3], axis=0)
        n = f[0:3] / length  # the mean normal's direction; its length < 1 dims the diffuse term
        albedo, f0, amb_c = f[3:6], f[6:9], f[14:17]
        ixx, ixy, iyy, isd, a2 = f[9], f[10], f[11], f[12], f[13]
        # Mean slope of the footprint, the lobe's centre in slope space.
        sx, sy = -n[0] / n[2], -n[1] / n[2]
        L = self.sampling.light[rows].astype(_F)  # (R, 3)
        li = self.light_of_row[rows]
        # Visibility of each row's light at the visible points, bilinear over the shadow maps.
        shadow = bilinear(self.vis, x, y, layers=li)  # (R, b)
        nl = np.maximum(L @ n, 0)  # (R, b)
        nv = np.maximum(v @ n, 1e-4)  # (b,)
        hv = L + v
        hv /= np.linalg.norm(hv, axis=1, keepdims=True)
        vh = np.clip(hv @ v, 0, 1)  # (R,)
        hz = np.maximum(hv[:, 2], 1e-4)
        # Slope of the half vector relative to the lobe's centre; D of an elliptical GGX in slope space
        # (Heitz 2014, eq. 4): D = 1 / (pi sqrt(det A) hz^4 (1 + t^T A^-1 t)^2).
        tx = (-hv[:, 0] / hz)[:, None] - sx
        ty = (-hv[:, 1] / hz)[:, None] - sy
        q = 1 + ixx * tx * tx + 2 * ixy * tx * ty + iyy * ty * ty
        D = isd / (np.pi * (hz**4)[:, None] * q * q)
        g1v = 2 * nv / (nv + np.sqrt(a2 + (1 - a2) * nv * nv))
        g1l = 2 * nl / (nl + np.sqrt(a2 + (1 - a2) * nl * nl) + 1e-12)
        spec = D * g1l * g1v / (4 * nv)  # times nl / nl: the cosine cancels the BRDF's 1/nl
        schlick = ((1 - vh) ** 5)[:, None]
        diffuse = shadow * (inv_pi * nl * length)
        sky = np.maximum(L[:, 2], 0)[:, None]  # (R, 1)
        for c in range(3):
            fres = f0[c] + (1 - f0[c]) * schlick
            out[c, rows] = albedo[c] * diffuse + shadow * fres * spec + amb_c[c] * sky

    def shade(self, cols: slice, out: np.ndarray | None = None) -> np.ndarray:
        """All rows at texels ``cols``: (3, n, b) float32."""
        b = len(range(*cols.indices(self.m)))
        out = np.empty((3, self.n, b), dtype=_F) if out is None else out
        for vi in range(len(self.views_u)):
            self.shade_view(vi, cols, out)
        return out


#: Texels shaded together by :func:`render_blocks`: temporaries of 151 rows x 1,024 texels stay in
#: the cache (shading a whole 400 x 400 view at once made 97 MB temporaries, memory-bound).
SHADE_TEXELS = 1024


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

    scene = _Scene(surface, sampling)
    out = np.empty((3, scene.n, scene.m), dtype=_F)
    for vi in tqdm(range(len(scene.views_u)), desc="render", unit="view", disable=not progress, leave=False):
        scene.shade_view(vi, slice(0, scene.m), out)
    return out


def render_blocks(surface: Surface, sampling: Sampling, width: int, *, workers: int | None = None, then=None):
    """The BTF of :func:`render`, a block of ``width`` texel columns at a time, in order.

    Only the per-surface fields (shadow maps, traced views: about 2 x 151 x
    h w float32 for ``ubo2014``) and a few blocks in flight are held, never
    the whole BTF, so a material larger than memory can be rendered
    straight into a store (:func:`linbtf.synth.material_to_store`). Each block
    is shaded :data:`SHADE_TEXELS` texels at a time (cache-sized temporaries).

    Parameters
    ----------
    surface : Surface
    sampling : Sampling
    width : int
        Texel columns per block (the last one may be narrower).
    workers : int, optional
        Threads shading blocks concurrently (numpy releases the GIL in its
        array operations); default: the cores this process may use.
    then : callable, optional
        Applied to each block in its worker thread before it is yielded
        (e.g. the colour conversion of a store's channels, which would
        otherwise run serially in the consumer: 60 % of the time of a
        ``ubo2014`` store in a 32 x 32 profile).

    Yields
    ------
    start : int
        First texel column of the block.
    block : ndarray, shape (3, n, b), float32
        Equal to ``render(surface, sampling)[:, :, start:start + b]``.
    """
    import os
    from concurrent.futures import ThreadPoolExecutor

    if width < 1:
        raise ShapeError(f"render_blocks: width must be >= 1, got {width}")
    scene = _Scene(surface, sampling)
    if workers is None:
        workers = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)

    def block(a: int) -> np.ndarray:
        b = min(a + width, scene.m)
        out = np.empty((3, scene.n, b - a), dtype=_F)
        for t in range(a, b, SHADE_TEXELS):
            u = min(t + SHADE_TEXELS, b)
            scene.shade(slice(t, u), out[:, :, t - a : u - a])  # in place: no copy of the shaded texels
        return out if then is None else then(out)

    starts = list(range(0, scene.m, width))
    if workers <= 1:
        for a in starts:
            yield a, block(a)
        return
    with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="linbtf-render") as pool:
        # At most `workers` blocks ahead: bounded memory, output in order.
        pending = [pool.submit(block, a) for a in starts[:workers]]
        for i, a in enumerate(starts):
            result = pending[i].result()
            pending[i] = None  # type: ignore[call-overload]  # drop the finished block's memory
            if i + workers < len(starts):
                pending.append(pool.submit(block, starts[i + workers]))
            yield a, result
