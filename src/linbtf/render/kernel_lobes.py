"""The lobe sampler of the linbtf BSDF as Dr.Jit code (a part of :class:`~linbtf.render.kernel.Kernel`).

The tables are those of :class:`~linbtf.render.importance.LobeSampler` (per
measured view, the cumulative probabilities of its light triangles, their
probabilities and plane areas), flattened. The draw and the density are the
NumPy sampler's, over the same triangulation (checked when the tables are
built): the nearest measured view from the view grid, a triangle by binary
search of its cumulative table, a uniform point in it mapped back to the
sphere; the density locates the light in the same triangles. Mixed with
cosine-weighted sampling (share ``mix``), as the NumPy sampler.
"""

from __future__ import annotations

import numpy as np

from .tables import TOL

__all__ = ["LobeSampling"]


class LobeSampling:
    """Methods of :class:`~linbtf.render.kernel.Kernel` that sample lights from the lobe tables."""

    def _lobe_tables(self, lobes):
        t = self.t
        cdf, prob, area, off, cnt, has = [], [], [], [], [], []
        at = 0
        for j, c in enumerate(lobes.cdf):
            off.append(at)
            cnt.append(len(c))
            has.append(1 if len(c) else 0)
            if len(c):
                s = t.view_light_set[j]
                if not np.array_equal(lobes._tri[s].simplices, self.t.pairs.lights[s].triangles):
                    from .material import RenderError  # (material imports this module)

                    raise RenderError("the lobe sampler's triangulation differs from the interpolator's")
                cdf.append(c / c[-1])
                prob.append(lobes.prob[j])
                area.append(lobes._area_p[j])
                at += len(c)
        cat = (lambda x: np.concatenate(x)) if at else (lambda x: np.zeros(1))
        self.lo_cdf, self.lo_prob, self.lo_area = self._f(cat(cdf)), self._f(cat(prob)), self._f(cat(area))
        self.lo_off, self.lo_cnt, self.lo_has = self._u(off), self._u(cnt), self._u(has)
        self.lo_max = int(max(cnt)) if cnt else 0
        # Triangle vertices in the plane, per light set, indexed like the bank's triangles.
        tri_off, pts = [], []
        nt = 0
        for gr, hemi in zip(t.lights, t.pairs.lights):
            tri_off.append(nt)
            nt += len(gr.vertices)
            if len(gr.vertices):
                pts.append(hemi.points[gr.vertices])  # (t, 3, 2)
        P = np.concatenate(pts) if pts else np.zeros((1, 3, 2))
        self.lo_pts = [[self._f(P[:, v, k]) for k in range(2)] for v in range(3)]
        self.lo_tri_off = self._u(tri_off)

    def _lobe_view(self, view, active):
        vx, vy, _ = self.project(view)
        j, _ = self.nearest(self.vn, self._unit(view), vx, vy, 0, active)
        return j

    def mix_of(self, j, active):
        """Share of cosine samples: ``mix``, or 1 where the nearest view has no light triangles."""
        has = self._gather(self.lo_has, j, active)
        return self._sel(has > 0, self.mix, 1.0)

    def lobe_pdf(self, view, light, active):
        """The mixture's density in solid angle of ``light`` given ``view``."""
        dr, g = self.dr, self._gather
        cos = dr.maximum(light[2], 0.0) / np.pi
        j = self._lobe_view(view, active)
        mix = self.mix_of(j, active)
        lx, ly, theta = self.project(light)
        s = g(self.view_set, j, active)
        t_local, found = self._located_triangle(lx, ly, s, active)
        ok = (
            active & found & (g(self.lo_has, j, active) > 0)
            if self.jit
            else (active and found and g(self.lo_has, j) > 0)
        )
        k = g(self.lo_off, j, ok) + t_local
        a = g(self.lo_area, k, ok)
        ok = ok & (a > 0) if self.jit else (ok and a > 0)
        jac = self._sel(theta > 1e-8, theta / self._sel(theta > 1e-8, dr.sin(theta), 1.0), 1.0)
        lobe = self._sel(ok, g(self.lo_prob, k, ok) / self._sel(ok, a, 1.0) * jac, 0.0)
        return mix * cos + (1 - mix) * lobe

    def _located_triangle(self, px, py, set_index, active):
        """Index (local to its set) of the first grid-candidate triangle containing the point."""
        dr, g = self.dr, self._gather
        bank = self.lb
        zero_u = self.UInt(0) if self.jit else 0
        false = self.mi.Bool(False) if self.jit else False
        if not bank.has_tri:
            return zero_u, false
        cell = self._cell(px, py, set_index, active)
        start, end = g(bank.tri_start, cell), g(bank.tri_start, cell + 1)

        def cond(i, found, t):
            return active & ~found & (i < end) if self.jit else (active and not found and i < end)

        def body(i, found, t):
            tri = g(bank.tri_items, i)
            T = [g(a, tri) for a in bank.tf]
            dx, dy = px - T[4], py - T[5]
            c0, c1 = T[0] * dx + T[1] * dy, T[2] * dx + T[3] * dy
            ok = (
                (c0 >= -TOL) & (c1 >= -TOL) & (1 - c0 - c1 >= -TOL)
                if self.jit
                else (c0 >= -TOL and c1 >= -TOL and 1 - c0 - c1 >= -TOL)
            )
            return i + 1, found | ok if self.jit else (found or ok), self._sel(ok, tri, t)

        _, found, tri = dr.while_loop((start, false, zero_u), cond, body)
        return tri - g(self.lo_tri_off, set_index, active), found

    def lobe_sample(self, view, u1, u2, active):
        """Draw a light: cosine-weighted with probability ``mix``, else from the nearest view's lobes.

        Returns ``(light [x, y, z], pdf)``.
        """
        dr, g = self.dr, self._gather
        r, phi = dr.sqrt(u2[0]), 2 * np.pi * u2[1]
        cx, cy, cz = r * dr.cos(phi), r * dr.sin(phi), dr.sqrt(dr.maximum(1 - u2[0], 0.0))
        j = self._lobe_view(view, active)
        mix = self.mix_of(j, active)
        lobe = active & (u1 >= mix) if self.jit else (active and u1 >= mix)
        u = self._sel(lobe, (u1 - mix) / self._sel(lobe, 1 - mix, 1.0), 0.0)
        off, cnt = g(self.lo_off, j, lobe), g(self.lo_cnt, j, lobe)
        # First triangle whose cumulative probability exceeds u (numpy.searchsorted side="right").
        if self.jit:
            # Past a view's own triangles the predicate is False: monotone over the longest table's range.
            t = dr.binary_search(0, self.lo_max, lambda k: (k < cnt) & (g(self.lo_cdf, off + k, lobe & (k < cnt)) <= u))
            t = dr.minimum(t, dr.maximum(cnt, 1) - 1)
        else:
            cdf = self.lo_cdf[off : off + cnt] if lobe else np.zeros(1)
            t = min(int(np.searchsorted(cdf, u, side="right")), max(cnt, 1) - 1)
        a, b = u2[0], u2[1]
        fold = a + b > 1
        a, b = self._sel(fold, 1 - a, a), self._sel(fold, 1 - b, b)
        s = g(self.view_set, j, lobe)
        k = g(self.lo_tri_off, s, lobe) + t
        p = [[g(self.lo_pts[v][c], k, lobe) for c in range(2)] for v in range(3)]
        px = p[0][0] + a * (p[1][0] - p[0][0]) + b * (p[2][0] - p[0][0])
        py = p[0][1] + a * (p[1][1] - p[0][1]) + b * (p[2][1] - p[0][1])
        theta = dr.sqrt(px * px + py * py)
        sc = self._sel(theta > 0, dr.sin(theta) / self._sel(theta > 0, theta, 1.0), 1.0)
        light = [self._sel(lobe, px * sc, cx), self._sel(lobe, py * sc, cy), self._sel(lobe, dr.cos(theta), cz)]
        return light, self.lobe_pdf(view, light, active)
