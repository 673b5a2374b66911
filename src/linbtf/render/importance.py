"""Importance sampling of light directions from a model's own mean ABRDF.

For a view ``v``, a BSDF sampler should draw the light ``l`` with density
close to ``B(l, v) = f(l, v) cos(theta_l)``, the integrand that the path
tracer weighs. :class:`LobeSampler` tabulates, for every measured view, the
texel-averaged luminance of the data at that view's measured lights, and
draws:

1. the measured view nearest to ``v`` (largest dot product);
2. one Delaunay triangle of that view's lights (the triangulation of
   :class:`~linbtf.render.directions.HemisphereInterpolator`, in the
   azimuthal-equidistant plane ``p = theta (cos phi, sin phi)``) with
   probability proportional to the mean of its three vertices' values times
   its solid angle;
3. a point uniform in that triangle in the plane, mapped back to the sphere.

Its density in solid angle is ``P(t) / area_p(t) * theta / sin(theta)``
(``dA_p = theta dtheta dphi`` against ``d omega = sin(theta) dtheta dphi``).
The plugin mixes it with cosine-weighted sampling (``mix`` of the samples),
which covers the directions outside the measured hull (below the lowest
ring) and keeps the weight ``eval / pdf`` bounded where the table is low.

References
----------
.. [1] E. Veach, "Robust Monte Carlo methods for light transport
   simulation", PhD thesis, Stanford 1997, section 9.2 (mixtures of
   sampling densities: the one-sample model).
.. [2] J. Lawrence, S. Rusinkiewicz, R. Ramamoorthi, "Efficient BRDF
   importance sampling using a factored representation", ACM TOG 23(3), 2004
   (sampling measured reflectance from tabulated data).
"""

from __future__ import annotations

import numpy as np

from ..btf import Btf
from ..color import RGB_TO_YUV, decode_rgb
from ..errors import ArgumentError
from ..model import LinearModel
from .directions import pair_interpolator, project

__all__ = ["LobeSampler", "mean_luminance"]

#: Share of cosine-weighted samples in the plugin's mixture.
DEFAULT_MIX = 0.3


def mean_luminance(source, *, rank: int | None = None) -> np.ndarray:
    """Texel-averaged luminance of every row, shape (n,), >= 0.

    For a model, per channel ``U (S * mean_texels V)``, i.e. the mean over
    texels in the fitted channel space (for log Y, a geometric mean of the
    luminance), then decoded; negative decoded values are clipped to 0.
    """
    if isinstance(source, LinearModel):
        names = source.channel_names
        ranks = source.channel_ranks(rank)
        vals = []
        for name in names:
            cm = source.channels[name]
            r = ranks[name]
            vals.append(cm.U[:, :r].astype(np.float64) @ (cm.S[:r] * cm.V[:, :r].mean(axis=0)))
        values = np.stack(vals, axis=-1)
    elif isinstance(source, Btf):
        names = source.channels
        values = source.data.mean(axis=2, dtype=np.float64).T
    else:
        raise ArgumentError(f"source must be a LinearModel or a Btf, got {type(source).__name__}")
    rgb = decode_rgb(values, source.color_model, names)
    return np.clip(rgb @ RGB_TO_YUV[0], 0.0, None)


def _unproject(p: np.ndarray) -> np.ndarray:
    """Inverse of the azimuthal-equidistant projection: (q, 2) -> unit vectors (q, 3)."""
    theta = np.hypot(p[:, 0], p[:, 1])
    s = np.where(theta > 0, np.sin(theta) / np.where(theta > 0, theta, 1.0), 1.0)
    return np.column_stack([p[:, 0] * s, p[:, 1] * s, np.cos(theta)])


def _jacobian(theta: np.ndarray) -> np.ndarray:
    """``dA_p / d omega = theta / sin(theta)`` (1 at the pole)."""
    s = np.sin(theta)
    return np.where(theta > 1e-8, theta / np.where(theta > 1e-8, s, 1.0), 1.0)


class LobeSampler:
    """Light directions drawn from the mean ABRDF of a model's nearest measured view.

    Parameters
    ----------
    source : LinearModel or Btf
    rank : int, optional
        Components of a model used for the table.

    Attributes
    ----------
    views : ndarray, shape (v, 3)
        The sampling's distinct views.
    cdf : list of ndarray
        Per view, the cumulative triangle probabilities of its light set.
    """

    def __init__(self, source, *, rank: int | None = None):
        interp = pair_interpolator(source.sampling)
        self.interp = interp
        self.views = interp.views.directions
        g = mean_luminance(source, rank=rank)
        self.prob, self.cdf, self._area_p = [], [], []
        # One Delaunay triangulation per light set (the same points as the interpolator's), shared by
        # sample and pdf, so that the density is that of the sampler by construction.
        self._tri = {}
        for s, hemi in enumerate(interp.lights):
            if len(hemi.triangles):
                from scipy.spatial import Delaunay

                self._tri[s] = Delaunay(hemi.points)
        for j, rows in enumerate(interp.view_rows):
            s = interp.view_light_set[j]
            if s not in self._tri:  # fewer than 3 non-collinear lights: nothing to triangulate
                self.prob.append(np.zeros(0))
                self.cdf.append(np.zeros(0))
                self._area_p.append(np.zeros(0))
                continue
            tri = self._tri[s].simplices
            pts = interp.lights[s].points[tri]  # (t, 3, 2)
            e1, e2 = pts[:, 1] - pts[:, 0], pts[:, 2] - pts[:, 0]
            area_p = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
            centre = pts.mean(axis=1)
            # Solid angle of a triangle ~ its plane area / the Jacobian at its centre.
            omega = area_p / _jacobian(np.hypot(centre[:, 0], centre[:, 1]))
            omega = np.where(area_p > 0, omega, 0.0)  # a sliver of collinear points is never drawn
            weight = g[rows][tri].mean(axis=1) * omega
            total = weight.sum()
            p = weight / total if total > 0 else omega / omega.sum()
            self.prob.append(p)
            self.cdf.append(np.cumsum(p))
            self._area_p.append(area_p)

    def nearest_view(self, view: np.ndarray) -> np.ndarray:
        """Index of the measured view nearest to each of ``view`` (q, 3)."""
        return np.argmax(view @ self.views.T, axis=1)

    def sample(self, view: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Draw one light per view.

        Parameters
        ----------
        view : ndarray, shape (q, 3)
        u : ndarray, shape (q, 3)
            Uniform numbers in [0, 1): triangle choice, then two for the point.

        Returns
        -------
        light : ndarray, shape (q, 3)
            Unit directions (z >= 0); (0, 0, 1) where the view has no triangles.
        ok : ndarray, shape (q,), bool
            False where the view's light set has no triangles.
        """
        j = self.nearest_view(view)
        light = np.tile([0.0, 0.0, 1.0], (len(view), 1))
        ok = np.zeros(len(view), dtype=bool)
        for jj in np.unique(j):
            sel = np.flatnonzero(j == jj)
            cdf = self.cdf[jj]
            if cdf.size == 0:
                continue
            tri = self._tri[self.interp.view_light_set[jj]]
            t = np.minimum(np.searchsorted(cdf, u[sel, 0] * cdf[-1], side="right"), len(cdf) - 1)
            a, b = u[sel, 1], u[sel, 2]
            fold = a + b > 1  # the unit square folded onto the triangle: uniform in its area
            a, b = np.where(fold, 1 - a, a), np.where(fold, 1 - b, b)
            pts = tri.points[tri.simplices[t]]  # (s, 3, 2)
            p = pts[:, 0] + a[:, None] * (pts[:, 1] - pts[:, 0]) + b[:, None] * (pts[:, 2] - pts[:, 0])
            light[sel] = _unproject(p)
            ok[sel] = True
        return light, ok

    def pdf(self, view: np.ndarray, light: np.ndarray) -> np.ndarray:
        """Density in solid angle of :meth:`sample` at ``light`` given ``view`` (both (q, 3)), shape (q,)."""
        j = self.nearest_view(view)
        out = np.zeros(len(view))
        p = project(light)
        theta = np.hypot(p[:, 0], p[:, 1])
        for jj in np.unique(j):
            sel = np.flatnonzero(j == jj)
            if self.cdf[jj].size == 0:
                continue
            t = self._tri[self.interp.view_light_set[jj]].find_simplex(p[sel])
            inside = t >= 0
            tt = t[inside]
            inside[inside] = self._area_p[jj][tt] > 0
            tt = t[inside]
            out[sel[inside]] = self.prob[jj][tt] / self._area_p[jj][tt] * _jacobian(theta[sel[inside]])
        return out
