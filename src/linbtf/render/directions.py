"""Interpolation between measured directions: any (light, view) from the sampled ones.

A BTF is measured at a finite list of angle pairs; the viewer, ``linbtf
export`` and the Mitsuba plugin need it at any light and view. All three use
the weights computed here (the browser recomputes them from
:meth:`PairInterpolator.to_dict`, with the same formulas), so that a texture
looks the same in every one of them.

The scheme, per hemisphere of directions:

1. Project each unit vector to the plane with the azimuthal-equidistant map
   ``p = theta * (cos phi, sin phi)`` (:func:`project`): rings of constant
   theta become circles of radius theta, equally spaced for the ring layouts
   of the UBO2014 and UBO2003 domes, and the projection is smooth over the
   whole hemisphere (the orthographic ``(x, y)`` crowds the horizon).
2. Triangulate the projected points (Delaunay, :class:`scipy.spatial.Delaunay`).
3. A query inside the triangulation gets the barycentric weights of its
   triangle: three non-negative weights summing to 1 that reproduce every
   affine function of ``p`` exactly, and a measured direction exactly (a
   one-hot weight). A query outside the convex hull of the measured
   directions (lower than the lowest ring, or between the 12 lights of a
   photometric-stereo set) is moved to the nearest point of the hull's
   boundary and gets that edge's two linear weights: the data is never
   extrapolated.

For angle pairs (:class:`PairInterpolator`) the views are interpolated first,
over the sampling's distinct view directions; then, for each of the (up to)
three views, the light over that view's own light directions. That is
bilinear-like interpolation on a tensor sampling (ubo2014, ubo2003) and works
unchanged when the light set differs per view (the Dome II turns, where
turning the sample turns the lights) or when there is a single view
(photometric-stereo and RTI photographs).

References
----------
.. [1] C. B. Barber, D. P. Dobkin, H. Huhdanpaa, "The Quickhull algorithm for
   convex hulls", ACM TOMS 22(4), 1996 (the Delaunay triangulation).
.. [2] docs/ubo2014-format.md, section 3 (the dome's direction rings).
"""

from __future__ import annotations

import numpy as np

from ..errors import SamplingError
from ..sampling import Sampling

__all__ = ["project", "HemisphereInterpolator", "PairInterpolator", "pair_interpolator"]

#: Directions closer than this (in the projected plane, radians) count as one.
_SAME = 1e-9


def project(v) -> np.ndarray:
    """Azimuthal-equidistant projection of directions: ``theta * (cos phi, sin phi)``.

    Parameters
    ----------
    v : array_like, shape (..., 3)
        Directions in the sample frame (z = normal); normalised here.

    Returns
    -------
    ndarray, shape (..., 2), float64
        The normal maps to (0, 0), a direction at polar angle theta to a point
        at distance theta (radians) from it, in the direction of its azimuth.
    """
    v = np.asarray(v, dtype=np.float64)
    if v.shape[-1:] != (3,):
        raise SamplingError(f"directions must have shape (..., 3), got {v.shape}")
    if not np.isfinite(v).all():
        raise SamplingError("directions hold NaN or Inf")
    norm = np.linalg.norm(v, axis=-1)
    if (norm == 0).any():
        raise SamplingError("a direction of length zero")
    v = v / norm[..., None]
    r = np.hypot(v[..., 0], v[..., 1])
    theta = np.arctan2(r, v[..., 2])
    # At the pole the azimuth is undefined and theta = 0: the point is the origin either way.
    scale = np.divide(theta, r, out=np.zeros_like(r), where=r > 0)
    return v[..., :2] * scale[..., None]


class HemisphereInterpolator:
    """Barycentric weights over a Delaunay triangulation of measured directions.

    Parameters
    ----------
    directions : array_like, shape (d, 3)
        The measured directions (sample frame, z = normal); d >= 1.

    Attributes
    ----------
    directions : ndarray, shape (d, 3)
        Normalised copies of the measured directions.
    points : ndarray, shape (d, 2)
        Their projections (:func:`project`).
    triangles : ndarray, shape (t, 3), int64
        Delaunay triangles as indices into ``points`` (t = 0 when the points
        are fewer than three or all on one line).
    hull : ndarray, shape (e, 2), int64
        The boundary edges that queries outside the triangles are moved to
        (for collinear points: the segments between neighbours on the line;
        for a single direction: none).

    Notes
    -----
    Weights are exact barycentric coordinates inside a triangle (a query on a
    shared edge gets the same weights from either triangle). Outside, a query
    ``p`` is replaced by the nearest point ``a + t (b - a)`` of the nearest
    hull edge ``(a, b)``, ``t`` clipped to [0, 1], with weights ``1 - t`` and
    ``t``; among equally near edges the first in ``hull`` wins.
    """

    def __init__(self, directions):
        directions = np.asarray(directions, dtype=np.float64)
        if directions.ndim != 2 or directions.shape[1] != 3 or directions.shape[0] < 1:
            raise SamplingError(f"directions must have shape (d, 3) with d >= 1, got {directions.shape}")
        self.points = project(directions)
        self.directions = directions / np.linalg.norm(directions, axis=1, keepdims=True)
        self.triangles = np.zeros((0, 3), dtype=np.int64)
        self.hull = np.zeros((0, 2), dtype=np.int64)
        self._delaunay = None
        d = len(self.points)
        if d == 1:
            return
        centred = self.points - self.points.mean(axis=0)
        # Rank of the point cloud: below 2 the points lie on a line and have no triangles.
        sv = np.linalg.svd(centred, compute_uv=False)
        if d >= 3 and sv[1] > _SAME * max(1.0, sv[0]):
            from scipy.spatial import Delaunay

            tri = Delaunay(self.points)
            self._delaunay = tri
            self.triangles = tri.simplices.astype(np.int64)
            self.hull = tri.convex_hull.astype(np.int64)
        else:
            axis = np.linalg.svd(centred)[2][0]
            order = np.argsort(centred @ axis, kind="stable")
            self.hull = np.stack([order[:-1], order[1:]], axis=1).astype(np.int64)

    def __len__(self) -> int:
        return len(self.points)

    def weights(self, v) -> tuple[np.ndarray, np.ndarray]:
        """Interpolation weights of query directions.

        Parameters
        ----------
        v : array_like, shape (..., 3)
            Query directions.

        Returns
        -------
        index : ndarray, shape (..., 3), int64
            Indices of the measured directions that take part.
        weight : ndarray, shape (..., 3), float64
            Their weights: >= 0, summing to 1 (unused slots have weight 0).
        """
        p = project(v)
        shape = p.shape[:-1]
        p = p.reshape(-1, 2)
        q = len(p)
        index = np.zeros((q, 3), dtype=np.int64)
        weight = np.zeros((q, 3), dtype=np.float64)
        weight[:, 0] = 1.0  # a single measured direction: everything is that direction
        outside = np.ones(q, dtype=bool) if len(self.hull) else np.zeros(q, dtype=bool)
        if self._delaunay is not None:
            simplex = self._delaunay.find_simplex(p)
            inside = simplex >= 0
            s = simplex[inside]
            t = self._delaunay.transform[s]
            b = np.einsum("qij,qj->qi", t[:, :2], p[inside] - t[:, 2])
            bary = np.column_stack([b, 1.0 - b.sum(axis=1)])
            # Rounding can leave -1e-17 on an edge; weights are a partition of unity, so clip and rescale.
            bary = np.clip(bary, 0.0, None)
            weight[inside] = bary / bary.sum(axis=1, keepdims=True)
            index[inside] = self.triangles[s]
            outside = ~inside
        if outside.any():
            index[outside], weight[outside] = self._to_boundary(p[outside])
        return index.reshape(shape + (3,)), weight.reshape(shape + (3,))

    def _to_boundary(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Weights of the nearest point on the hull edges, for points (q, 2) outside the triangles."""
        a = self.points[self.hull[:, 0]]  # (e, 2)
        ab = self.points[self.hull[:, 1]] - a
        length2 = np.einsum("ij,ij->i", ab, ab)
        index = np.zeros((len(p), 3), dtype=np.int64)
        weight = np.zeros((len(p), 3), dtype=np.float64)
        step = 4096  # (q, e) temporaries stay small for large query batches
        for lo in range(0, len(p), step):
            ap = p[lo : lo + step, None, :] - a[None]  # (q, e, 2)
            t = np.clip(np.einsum("qej,ej->qe", ap, ab) / length2, 0.0, 1.0)
            gap = ap - t[..., None] * ab
            best = np.argmin(np.einsum("qej,qej->qe", gap, gap), axis=1)
            tb = t[np.arange(len(best)), best]
            index[lo : lo + step, :2] = self.hull[best]
            weight[lo : lo + step, 0] = 1.0 - tb
            weight[lo : lo + step, 1] = tb
        return index, weight

    def to_dict(self) -> dict:
        """Everything a client needs to recompute :meth:`weights` (JSON-ready)."""
        return {
            "projection": "azimuthal-equidistant",
            "points": self.points.tolist(),
            "triangles": self.triangles.tolist(),
            "hull": self.hull.tolist(),
        }


class PairInterpolator:
    """Interpolation weights of (light, view) pairs over a sampling's measured pairs.

    Parameters
    ----------
    sampling : Sampling

    Attributes
    ----------
    views : HemisphereInterpolator
        Over the sampling's distinct view directions, in order of first use.
    view_rows : list of ndarray (int64)
        For each distinct view, the rows of the sampling measured from it.
    lights : list of HemisphereInterpolator
        Distinct light sets (views that share their lights, as on a tensor
        sampling, share one interpolator).
    view_light_set : ndarray, shape (v,), int64
        For each distinct view, its entry of ``lights``; its k-th light is
        row ``view_rows[view][k]``.
    """

    def __init__(self, sampling: Sampling):
        if not isinstance(sampling, Sampling):
            raise SamplingError(f"PairInterpolator needs a Sampling, got {type(sampling).__name__}")
        self.sampling = sampling
        view_key = np.round(sampling.view / _SAME).astype(np.int64)
        _, first, inverse = np.unique(view_key, axis=0, return_index=True, return_inverse=True)
        inverse = inverse.reshape(-1)
        order = np.argsort(first, kind="stable")  # distinct views in order of first appearance
        rank = np.empty_like(order)
        rank[order] = np.arange(len(order))
        view_of_row = rank[inverse]
        self.views = HemisphereInterpolator(sampling.view[first[order]])
        self.view_rows = [np.flatnonzero(view_of_row == j) for j in range(len(order))]
        self.lights: list[HemisphereInterpolator] = []
        sets: dict[bytes, int] = {}
        light_set = []
        for rows in self.view_rows:
            key = np.round(sampling.light[rows] / _SAME).astype(np.int64).tobytes()
            if key not in sets:
                sets[key] = len(self.lights)
                self.lights.append(HemisphereInterpolator(sampling.light[rows]))
            light_set.append(sets[key])
        self.view_light_set = np.asarray(light_set, dtype=np.int64)
        # view_rows as one padded table: row of the k-th light of view j = _row_table[j, k].
        self._row_table = np.zeros((len(self.view_rows), max(len(r) for r in self.view_rows)), dtype=np.int64)
        for j, r in enumerate(self.view_rows):
            self._row_table[j, : len(r)] = r

    def weights(self, light, view) -> tuple[np.ndarray, np.ndarray]:
        """Rows and weights that interpolate the given pairs.

        Parameters
        ----------
        light, view : array_like, shape (..., 3)
            Query directions, broadcast against each other.

        Returns
        -------
        rows : ndarray, shape (..., 9), int64
            Sampling rows: slots ``3 a .. 3 a + 2`` are the lights of the
            a-th interpolated view.
        weight : ndarray, shape (..., 9), float64
            Non-negative, summing to 1; a measured pair gets a one-hot weight.
        """
        light, view = np.broadcast_arrays(np.asarray(light, dtype=np.float64), np.asarray(view, dtype=np.float64))
        shape = light.shape[:-1]
        light = light.reshape(-1, 3)
        vi, vw = self.views.weights(view.reshape(-1, 3))
        rows = np.zeros((len(light), 9), dtype=np.int64)
        weight = np.zeros((len(light), 9), dtype=np.float64)
        used = vw > 0
        sets = self.view_light_set[vi]  # (q, 3): the light set of each slot's view
        for s in np.unique(sets[used]):
            mine = used & (sets == s)
            qs = np.flatnonzero(mine.any(axis=1))
            # Each query's light is interpolated once per light set, not once per (slot, view).
            li, lw = self.lights[s].weights(light[qs])
            for a in range(3):
                m = mine[qs, a]
                sel = qs[m]
                rows[sel, 3 * a : 3 * a + 3] = self._row_table[vi[sel, a, None], li[m]]
                weight[sel, 3 * a : 3 * a + 3] = vw[sel, a, None] * lw[m]
        return rows.reshape(shape + (9,)), weight.reshape(shape + (9,))

    def nearest(self, light, view) -> np.ndarray:
        """The measured row nearest to each pair (:meth:`Sampling.nearest`'s metric).

        Parameters
        ----------
        light, view : array_like, shape (..., 3)

        Returns
        -------
        ndarray, shape (...), int64
            Rows minimising the sum of the squared chord lengths of light and view.
        """
        light, view = np.broadcast_arrays(np.asarray(light, dtype=np.float64), np.asarray(view, dtype=np.float64))
        shape = light.shape[:-1]
        light = light.reshape(-1, 3) / np.linalg.norm(light.reshape(-1, 3), axis=1, keepdims=True)
        view = view.reshape(-1, 3) / np.linalg.norm(view.reshape(-1, 3), axis=1, keepdims=True)
        s = self.sampling
        out = np.empty(len(light), dtype=np.int64)
        step = max(1, (1 << 22) // s.n)
        for lo in range(0, len(light), step):
            # |a - b|^2 = 2 - 2 a.b for unit vectors: the argmin of the chord sum is the argmax of the dots.
            dots = light[lo : lo + step] @ s.light.T + view[lo : lo + step] @ s.view.T
            out[lo : lo + step] = np.argmax(dots, axis=1)
        return out.reshape(shape)

    def to_dict(self) -> dict:
        """Everything a client needs to recompute :meth:`weights` (JSON-ready)."""
        return {
            "views": self.views.to_dict(),
            "lights": [h.to_dict() for h in self.lights],
            "view_light_set": self.view_light_set.tolist(),
            "view_rows": [r.tolist() for r in self.view_rows],
        }


def pair_interpolator(sampling: Sampling) -> PairInterpolator:
    """The (cached) :class:`PairInterpolator` of a sampling: triangulated once per sampling."""
    return sampling.cached("render.PairInterpolator", lambda: PairInterpolator(sampling))
