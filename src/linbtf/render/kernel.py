"""The linbtf BSDF's evaluation and sampling as Dr.Jit code: one kernel for every variant.

:class:`Kernel` takes the flat tables of :class:`~linbtf.render.tables.KernelTables`
(and the lobe sampler's, :class:`~linbtf.render.importance.LobeSampler`) as
arrays of the current Mitsuba variant and computes, for a wavefront of
(light, view, uv) queries, what :class:`~linbtf.render.material.Material`
computes in NumPy:

1. the direction weights: grid point location in the azimuthal-equidistant
   plane (barycentric, :mod:`.directions`), a grid of candidate directions
   (nearest), or the Gaussian kernel values and polynomial tail of the query light
   against precomputed smooth rows (:mod:`.angular`);
2. the texel taps under ``frac(uv * scale)``: nearest (the NumPy evaluation's
   texel), bilinear, or trilinear over the mip levels of the coefficient
   planes;
3. per channel ``sum_s w_s sum_t b_t <A[row_s], X[texel_t]>`` (model: four
   coefficients per gather) or ``sum_s w_s sum_t b_t B[row_s, texel_t]`` (BTF);
4. the light cosine of the measured rows, interpolated with the same weights,
   divided out where the data includes it; the colour model decoded.

Nothing leaves the JIT: the loops over grid candidates, coefficients and
smooth rows are :func:`drjit.while_loop` (recorded symbolically in the JIT
variants, run as Python loops in ``scalar_rgb``), the lookups are
:func:`drjit.gather`. The same code traces for ``llvm_*`` and ``cuda_*``
(the types come from the variant); in ``scalar_rgb`` the tables are NumPy
arrays read one query at a time, and the coefficient dot products are NumPy
dots of a table row.
"""

from __future__ import annotations

import numpy as np

from .angular import TAILS
from .kernel_lobes import LobeSampling
from .tables import EXTENT, GRID, TOL, KernelTables

__all__ = ["FILTERS", "Kernel"]

#: Texel filters: the nearest texel (the NumPy evaluation's), bilinear, bilinear over mip levels.
FILTERS = ("nearest", "bilinear", "mipmap")


class _Bank:
    """Several LocateGrids (or NearestGrids) as one set of flat arrays with per-set offsets."""


class Kernel(LobeSampling):
    """A material's tables in Dr.Jit arrays of the current variant, and the functions over them.

    Parameters
    ----------
    mi : module
        Mitsuba, with its variant set.
    tables : KernelTables
    scale : float
        Texture tiling.
    filter : {"nearest", "bilinear", "mipmap"}
    lobes : LobeSampler, optional
        The light sampler's tables; without it :meth:`sample` and :meth:`pdf`
        are not available (cosine sampling is done by the plugin itself).
    mix : float
        Share of cosine-weighted samples in the lobes mixture.
    stochastic : bool
        Stochastic filtering: each query reads one of its direction rows and one of its texel taps,
        drawn with probability proportional to their weights (:meth:`pick`), instead of all of them;
        the estimate's expectation is the weighted mean of the decoded values (filtering after
        decoding), see the notes.

    Notes
    -----
    With ``stochastic`` a query of the barycentric or nearest method reads ``2 r`` coefficients per
    channel instead of ``(rows + taps) r`` (9 + 4 for bilinear texels), the technique of Pharr et
    al. [1]_ that neural and other compressed textures use where a tap is expensive. The draw
    ``xi`` comes from a hash of the query itself (:meth:`query_random`: TEA over the bits of the uv,
    light and view), so that the same query gives the same value in every variant. For a linear
    colour model the expectation over ``xi`` is exactly the deterministic evaluation; for the log
    luminance model it blends decoded values (and each row's value over its own light cosine)
    where the deterministic one blends logarithms. Every draw is exact at measured pairs and texel
    centres; for a Lambertian surface every draw of the log model is exact, and the linear models'
    draws are in expectation. The ``smooth`` method draws one of its view slots and one texel; its
    light rows stay summed, and a drawn slot's value is divided by that slot's own cosine (so its
    expectation equals the deterministic value where the data has one view, as photographs do).

    References
    ----------
    .. [1] M. Pharr, B. Wronski, M. Salvi, M. Fajardo, "Filtering After Shading With Stochastic
       Texture Filtering", Proc. ACM Comput. Graph. Interact. Tech. 7(1), 2024.
    """

    #: Coefficient packets (of 4) per iteration of the rank loop.
    UNROLL = 1

    def __init__(
        self,
        mi,
        tables: KernelTables,
        *,
        scale: float = 1.0,
        filter: str = "bilinear",
        lobes=None,
        mix: float = 0.3,
        stochastic: bool = False,
    ):
        import drjit as dr

        self.mi, self.dr, self.t = mi, dr, tables
        self.jit = dr.is_jit_v(mi.Float)
        self.scale, self.filter, self.mix = float(scale), filter, float(mix)
        self.stochastic = bool(stochastic)
        self.Float, self.UInt = mi.Float, mi.UInt32
        if self.jit:
            import importlib

            # The variant's 4-wide float array (drjit.llvm.ad.Array4f, drjit.cuda.ad.Array4f): packet gathers.
            self.Array4f = importlib.import_module(mi.Float.__module__).Array4f
        t = tables
        # -- direction banks ----------------------------------------------------------------------
        self.vb = self._locate_bank([t.views])
        self.lb = self._locate_bank(t.lights)
        self.vn = self._nearest_bank([t.view_nearest])
        self.ln = self._nearest_bank(t.light_nearest)
        self.n_sets = len(t.lights)
        self.lmax = t.row_table.shape[1]
        self.row_table = self._u(t.row_table.ravel())
        self.view_set = self._u(t.view_light_set)
        self.cos_rows = self._f(t.cos_rows)
        # The cosines by place in the row table (what :meth:`cosine` reads): no row lookups for the cosine.
        self.cos_keys = self._f(t.cos_rows[t.row_table.ravel()])
        # -- smooth rows ---------------------------------------------------------------------------
        self.smooth = t.method == "smooth" and any(s is not None for s in t.smooth_sets)
        if self.smooth:
            dirs, off, cnt, inv2s2, nterms = [], [], [], [], []
            at = 0
            for s in t.smooth_sets:
                off.append(at)
                if s is None:
                    cnt.append(0)
                    inv2s2.append(0.0)
                    nterms.append(0)
                else:
                    dirs.append(s[0])
                    cnt.append(len(s[0]))
                    inv2s2.append(1.0 / (2 * s[1] ** 2))
                    nterms.append(len(TAILS[str(s[2])]))
                    at += len(s[0])
            self.sm_dirs = [self._f(np.concatenate(dirs)[:, k]) for k in range(3)]
            self.sm_off, self.sm_cnt, self.sm_inv = self._u(off), self._u(cnt), self._f(inv2s2)
            self.sm_nterms = self._u(nterms)
            # The tails' terms x^a y^b z^c by their powers: every tail begins with the shorter ones' terms
            # (angular.TAILS, tested), so the longest tail's powers serve every set (it reads its first nterms).
            powers = np.asarray(max(TAILS.values(), key=len), dtype=np.int64)
            self.sm_pow = [self._u(powers[:, k]) for k in range(3)]
            self.sm_row = self._u(np.where(t.smooth_offset < 0, 0, t.smooth_offset))
        # -- texel planes: every mip level of a channel in one array ------------------------------
        self.levels = len(t.level_shapes) if filter == "mipmap" else 1
        self.level_offset = np.cumsum([0] + [h * w for h, w in t.level_shapes])
        self.channels = []
        for i in t.channel_index:
            self.channels.append(None if i is None else i)
        self.planes, self.angular = {}, {}
        for i in {i for i in t.channel_index if i is not None}:
            flat = np.concatenate(t.planes(i, self.levels), axis=0)
            # A model's planes stay (texels, r4) in scalar_rgb (a texel's row is one NumPy dot); a BTF's are flat.
            self.planes[i] = self._f(flat.ravel()) if self.jit or not t.is_model else flat
            if t.is_model:
                self.angular[i] = t.angular[i] if not self.jit else self._f(t.angular[i].ravel())
        # -- the lobe sampler ----------------------------------------------------------------------
        self.lobes = lobes is not None
        if self.lobes:
            self._lobe_tables(lobes)

    # -- array helpers -------------------------------------------------------------------------------

    def _f(self, a):
        a = np.ascontiguousarray(a, dtype=np.float32).ravel()
        return self.Float(a) if self.jit else a

    def _u(self, a):
        a = np.ascontiguousarray(a, dtype=np.uint32).ravel()
        return self.UInt(a) if self.jit else a.astype(np.int64)

    def _sel(self, cond, a, b):
        """``dr.select`` in the JIT variants; a Python conditional in ``scalar_rgb`` (Dr.Jit's select
        refuses a Python bool with two Python floats)."""
        if self.jit:
            return self.dr.select(cond, a, b)
        return a if cond else b

    def _gather(self, src, idx, active=True):
        """``src[idx]`` (a gather in the JIT variants)."""
        if self.jit:
            return self.dr.gather(type(src), src, idx, active)
        return src.dtype.type(0) if not active else src[int(idx)].item()

    def pick(self, items, weights, u):
        """One of ``items`` drawn with probability ``weights / W`` by ``u`` in [0, 1), and ``W = sum(weights)``.

        The inverse of the weights' cumulative sum; an item of weight 0 is never drawn (all weights 0:
        the first item, with ``W = 0``). ``items`` and ``weights`` are lists of equal length (UInt32 and
        Float of the variant, or numbers).
        """
        total = weights[0]
        for w in weights[1:]:
            total = total + w
        t = u * total
        chosen, acc = items[0], weights[0]
        for item, w in zip(items[1:], weights[1:]):
            take = (t >= acc) & (w > 0) if self.jit else (t >= acc and w > 0)
            chosen = self._sel(take, item, chosen)
            acc = acc + w
        return chosen, total

    def query_random(self, light, view, uv):
        """Two numbers in [0, 1) from a hash of the query (TEA, 4 rounds, over the bits of uv, light, view).

        The same query gives the same numbers in every variant; nearby queries give independent ones.
        """
        mi, dr = self.mi, self.dr
        if self.jit:

            def bits(x):
                return dr.reinterpret_array(self.UInt, self.Float(x))

            def unit(b):
                return dr.reinterpret_array(self.Float, (b >> 9) | 0x3F800000) - 1.0
        else:

            def bits(x):
                return int(np.float32(x).view(np.uint32))

            def unit(b):
                return float(np.uint32((int(b) >> 9) | 0x3F800000).view(np.float32)) - 1.0

        a, b = mi.sample_tea_32(bits(uv[0]), bits(uv[1]))
        a, b = mi.sample_tea_32(a ^ bits(light[0]), b ^ bits(light[1]))
        a, b = mi.sample_tea_32(a ^ bits(view[0]), b ^ bits(view[1]))
        return unit(a), unit(b)

    def _locate_bank(self, grids):
        tri_tf, tri_v, tri_start, tri_items = [], [], [0], []
        e_a, e_ab, e_v, e_start, e_items = [], [], [], [0], []
        nt = ne = 0
        for gr in grids:
            tri_tf.append(gr.transform)
            tri_v.append(gr.vertices)
            tri_items.append(gr.tri_items.astype(np.int64) + nt)
            tri_start.extend((gr.tri_start[1:].astype(np.int64) + tri_start[-1]).tolist())
            e_a.append(gr.edge_a)
            e_ab.append(gr.edge_ab)
            e_v.append(gr.edges)
            e_items.append(gr.edge_items.astype(np.int64) + ne)
            e_start.extend((gr.edge_start[1:].astype(np.int64) + e_start[-1]).tolist())
            nt += len(gr.vertices)
            ne += len(gr.edges)
        bank = _Bank()
        bank.has_tri, bank.has_edge = nt > 0, ne > 0
        if nt:
            tf = np.concatenate(tri_tf)
            bank.tf = [self._f(tf[:, k]) for k in range(6)]
            v = np.concatenate(tri_v)
            bank.tv = [self._u(v[:, k]) for k in range(3)]
            bank.tri_start, bank.tri_items = self._u(tri_start), self._u(np.concatenate(tri_items))
        if ne:
            a, ab, v = np.concatenate(e_a), np.concatenate(e_ab), np.concatenate(e_v)
            bank.ea = [self._f(a[:, k]) for k in range(2)]
            bank.eab = [self._f(ab[:, k]) for k in range(2)]
            bank.elen2 = self._f(np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-30))
            bank.ev = [self._u(v[:, k]) for k in range(2)]
            bank.e_start, bank.e_items = self._u(e_start), self._u(np.concatenate(e_items))
        return bank

    def _nearest_bank(self, grids):
        dirs, local, start, items = [], [], [0], []
        nd = 0
        for gr in grids:
            dirs.append(gr.directions)
            local.append(np.arange(len(gr.directions)))
            items.append(gr.items.astype(np.int64) + nd)
            start.extend((gr.start[1:].astype(np.int64) + start[-1]).tolist())
            nd += len(gr.directions)
        bank = _Bank()
        d = np.concatenate(dirs)
        bank.d = [self._f(d[:, k]) for k in range(3)]
        bank.local = self._u(np.concatenate(local))
        bank.start, bank.items = self._u(start), self._u(np.concatenate(items))
        return bank

    # -- geometry ------------------------------------------------------------------------------------

    def project(self, v):
        """Azimuthal-equidistant projection of (unnormalised) directions: ``(px, py, theta)``."""
        dr = self.dr
        n = dr.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
        x, y, z = v[0] / n, v[1] / n, v[2] / n
        r = dr.sqrt(x * x + y * y)
        theta = dr.atan2(r, z)
        s = self._sel(r > 0, theta / self._sel(r > 0, r, 1.0), 0.0)
        return x * s, y * s, theta

    def _cell(self, px, py, set_index, active):
        """Grid cell of a plane point; 0 for inactive lanes (a NaN direction), so that every index derived
        from it is in bounds and the lookups need no mask (unmasked gathers are several times faster)."""
        dr = self.dr
        side = 2 * EXTENT / GRID
        ix = dr.clip(dr.floor((px + EXTENT) / side), 0, GRID - 1)
        iy = dr.clip(dr.floor((py + EXTENT) / side), 0, GRID - 1)
        if self.jit:
            ok = active & dr.isfinite(px) & dr.isfinite(py)
            return self._sel(ok, self.UInt(ix) + GRID * self.UInt(iy) + GRID * GRID * set_index, 0)
        if not (active and np.isfinite(px) and np.isfinite(py)):
            return 0
        return int(ix) + GRID * int(iy) + GRID * GRID * int(set_index)

    def locate(self, bank, px, py, set_index, active):
        """Barycentric indices (3, local to the set) and weights of a plane point in a set of a bank.

        Returns ``(i0, i1, i2), (w0, w1, w2), found`` (found: inside a triangle).
        """
        dr, g = self.dr, self._gather
        zero_u = self.UInt(0) if self.jit else 0
        one, zero = self.Float(1.0) if self.jit else 1.0, self.Float(0.0) if self.jit else 0.0
        idx = [zero_u, zero_u, zero_u]
        w = [one, zero, zero]
        found = self.mi.Bool(False) if self.jit else False
        cell = self._cell(px, py, set_index, active)
        if bank.has_tri:
            start, end = g(bank.tri_start, cell), g(bank.tri_start, cell + 1)

            def cond(i, found, t, b0, b1):
                return active & ~found & (i < end) if self.jit else (active and not found and i < end)

            def body(i, found, t, b0, b1):
                tri = g(bank.tri_items, i)
                T = [g(a, tri) for a in bank.tf]
                dx, dy = px - T[4], py - T[5]
                c0 = T[0] * dx + T[1] * dy
                c1 = T[2] * dx + T[3] * dy
                ok = (
                    (c0 >= -TOL) & (c1 >= -TOL) & (1 - c0 - c1 >= -TOL)
                    if self.jit
                    else (c0 >= -TOL and c1 >= -TOL and 1 - c0 - c1 >= -TOL)
                )
                return (
                    i + 1,
                    found | ok if self.jit else (found or ok),
                    self._sel(ok, tri, t),
                    self._sel(ok, c0, b0),
                    self._sel(ok, c1, b1),
                )

            _, found, tri, b0, b1 = dr.while_loop((start, found, zero_u, zero, zero), cond, body)
            b = [dr.maximum(b0, 0.0), dr.maximum(b1, 0.0), dr.maximum(1.0 - b0 - b1, 0.0)]
            total = b[0] + b[1] + b[2]
            total = self._sel(total > 0, total, 1.0)
            for k in range(3):
                idx[k] = self._sel(found, g(bank.tv[k], tri), idx[k])
                w[k] = self._sel(found, b[k] / total, w[k])
        if bank.has_edge:
            miss = active & ~found if self.jit else (active and not found)
            start, end = g(bank.e_start, cell), g(bank.e_start, cell + 1)
            big = 1e30

            def econd(i, best, e, te):
                return miss & (i < end) if self.jit else (miss and i < end)

            def ebody(i, best, e, te):
                k = g(bank.e_items, i)
                ax, ay = px - g(bank.ea[0], k), py - g(bank.ea[1], k)
                bx, by = g(bank.eab[0], k), g(bank.eab[1], k)
                tt = dr.clip((ax * bx + ay * by) / g(bank.elen2, k), 0.0, 1.0)
                gx, gy = ax - tt * bx, ay - tt * by
                d2 = gx * gx + gy * gy
                better = d2 < best
                return i + 1, self._sel(better, d2, best), self._sel(better, k, e), self._sel(better, tt, te)

            _, best, e, te = dr.while_loop((start, self.Float(big) if self.jit else big, zero_u, zero), econd, ebody)
            use = miss & (best < big) if self.jit else (miss and best < big)
            idx[0] = self._sel(use, g(bank.ev[0], e), idx[0])
            idx[1] = self._sel(use, g(bank.ev[1], e), idx[1])
            idx[2] = self._sel(use, zero_u, idx[2])
            w[0], w[1], w[2] = self._sel(use, 1.0 - te, w[0]), self._sel(use, te, w[1]), self._sel(use, 0.0, w[2])
        return idx, w, found

    def nearest(self, bank, v, px, py, set_index, active):
        """Local index of the direction of a set nearest to ``v`` (largest dot), and that dot."""
        dr, g = self.dr, self._gather
        cell = self._cell(px, py, set_index, active)
        start, end = g(bank.start, cell), g(bank.start, cell + 1)
        zero_u = self.UInt(0) if self.jit else 0

        def cond(i, best, k):
            return active & (i < end) if self.jit else (active and i < end)

        def body(i, best, k):
            j = g(bank.items, i)
            dot = v[0] * g(bank.d[0], j) + v[1] * g(bank.d[1], j) + v[2] * g(bank.d[2], j)
            better = dot > best
            return i + 1, self._sel(better, dot, best), self._sel(better, j, k)

        _, best, k = dr.while_loop((start, self.Float(-1e30) if self.jit else -1e30, zero_u), cond, body)
        return g(bank.local, k), best

    def _unit(self, v):
        dr = self.dr
        n = dr.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
        return [v[0] / n, v[1] / n, v[2] / n]

    # -- direction weights: a list of (row, weight) slots ------------------------------------------

    def slot_keys(self, light, view, active):
        """Direction weights for interpolate / nearest: the rows' places in the (view, light) row table
        (``view * lmax + light``) and their weights, lists of equal length. Places, not rows: the stochastic
        draw looks up one row, not all of them."""
        g = self._gather
        lx, ly, _ = self.project(light)
        vx, vy, _ = self.project(view)
        if self.t.method == "nearest":
            lu, vu = self._unit(light), self._unit(view)
            j, _ = self.nearest(self.vn, vu, vx, vy, 0, active)
            if self.n_sets == 1:
                k, _ = self.nearest(self.ln, lu, lx, ly, 0, active)
            else:
                # Light sets that differ per view: the nearest pair is the best view's best light, over all views.
                k, j = self._nearest_pair_scan(lu, vu, lx, ly, active)
            one = self.Float(1.0) if self.jit else 1.0
            return [j * self.lmax + k], [one]
        vi, vw, _ = self.locate(self.vb, vx, vy, 0, active)
        keys, weights = [], []
        shared = None
        if self.n_sets == 1:
            shared = self.locate(self.lb, lx, ly, 0, active)
        for a in range(3):
            use = active & (vw[a] > 0) if self.jit else (active and vw[a] > 0)
            if shared is None:
                li, lw, _ = self.locate(self.lb, lx, ly, g(self.view_set, vi[a]), use)
            else:
                li, lw, _ = shared
            for b in range(3):
                keys.append(vi[a] * self.lmax + li[b])
                weights.append(self._sel(use, vw[a] * lw[b], 0.0))
        return keys, weights

    def _nearest_pair_scan(self, lu, vu, lx, ly, active):
        dr, g = self.dr, self._gather
        n_views = len(self.t.view_dirs)
        zero_u = self.UInt(0) if self.jit else 0

        def cond(j, best, bj, bk):
            return active & (j < n_views) if self.jit else (active and j < n_views)

        def body(j, best, bj, bk):
            s = g(self.view_set, j)
            dv = vu[0] * g(self.vn.d[0], j) + vu[1] * g(self.vn.d[1], j) + vu[2] * g(self.vn.d[2], j)
            k, dl = self.nearest(self.ln, lu, lx, ly, s, active)
            better = dv + dl > best
            return j + 1, self._sel(better, dv + dl, best), self._sel(better, j, bj), self._sel(better, k, bk)

        _, _, j, k = dr.while_loop((zero_u, self.Float(-1e30) if self.jit else -1e30, zero_u, zero_u), cond, body)
        return k, j

    # -- texel taps ------------------------------------------------------------------------------------

    def taps(self, uv, *, level=None):
        """Texel indices (into the concatenated mip levels) and weights under ``uv``."""
        dr = self.dr
        tu, tv = uv[0] * self.scale, uv[1] * self.scale
        tu, tv = tu - dr.floor(tu), tv - dr.floor(tv)
        if self.filter == "nearest":
            h, w = self.t.level_shapes[0]
            x = dr.minimum(dr.floor(tu * w), w - 1)
            y = dr.minimum(dr.floor(tv * h), h - 1)
            one = self.Float(1.0) if self.jit else 1.0
            return [self._int(x + w * y)], [one]
        if self.filter == "bilinear" or level is None:
            return self._bilinear(tu, tv, 0, 1.0)
        lev = dr.clip(level, 0.0, self.levels - 1.0)
        l0 = dr.floor(lev)
        frac = lev - l0
        texels, weights = [], []
        for which, share in ((0, 1.0 - frac), (1, frac)):
            lv = dr.minimum(l0 + which, self.levels - 1.0)
            t, w = self._bilinear_dynamic(tu, tv, lv, share)
            texels += t
            weights += w
        return texels, weights

    def _int(self, x):
        return self.UInt(x) if self.jit else int(x)

    def _bilinear(self, tu, tv, level, share):
        """Bilinear taps at one mip level for every query."""
        h, w = self.t.level_shapes[level]
        return self._bilinear_taps(tu, tv, h, w, int(self.level_offset[level]), share)

    def _bilinear_dynamic(self, tu, tv, lv, share):
        """Bilinear taps at a per-query mip level ``lv`` (a Float holding an integer)."""
        g = self._gather
        if not hasattr(self, "_lv_tables"):  # the levels' shapes and offsets as arrays, once per kernel
            shapes = np.array(self.t.level_shapes[: self.levels], dtype=np.float32)
            self._lv_tables = (self._f(shapes[:, 0]), self._f(shapes[:, 1]), self._f(self.level_offset[: self.levels]))
        H, W, O = self._lv_tables
        li = self._int(lv)
        return self._bilinear_taps(tu, tv, g(H, li), g(W, li), g(O, li), share)

    def _bilinear_taps(self, tu, tv, h, w, off, share):
        """The four wrapped texels around (tu, tv) on an h x w level starting at ``off``, and their weights.

        ``h``, ``w``, ``off`` are numbers (one level for all queries) or Floats (a level per query).
        """
        dr = self.dr
        fu, fv = tu * w - 0.5, tv * h - 0.5
        x0, y0 = dr.floor(fu), dr.floor(fv)
        a, b = fu - x0, fv - y0
        x0 = self._sel(x0 < 0, x0 + w, x0)
        y0 = self._sel(y0 < 0, y0 + h, y0)
        x1 = self._sel(x0 + 1 >= w, x0 + 1 - w, x0 + 1)
        y1 = self._sel(y0 + 1 >= h, y0 + 1 - h, y0 + 1)
        texels = [self._int(x + w * y + off) for y in (y0, y1) for x in (x0, x1)]
        weights = [share * (1 - a) * (1 - b), share * a * (1 - b), share * (1 - a) * b, share * a * b]
        return texels, weights

    # -- values ---------------------------------------------------------------------------------------

    def channel_values(self, rows, weights, texels, tw, active):
        """Per channel index ``sum_s w_s sum_t b_t <A[row_s], X[texel_t]>`` (model) or ``B`` entries (BTF)."""
        g = self._gather
        out = {}
        if self.jit:
            # Unmasked gathers are several times faster than masked ones; inactive lanes read texel 0 (their
            # rows are 0 already: masked lookups), so every index stays in bounds.
            texels = [self._sel(active, tx, 0) for tx in texels]
        if not self.t.is_model:
            N = self.t.n_rows
            for i, P in self.planes.items():
                acc = 0.0
                for tx, b in zip(texels, tw):
                    for r, w in zip(rows, weights):
                        acc = acc + (b * w) * g(P, tx * N + r)
                out[i] = acc
            return out
        if not self.jit:
            for i, A in self.angular.items():
                u = sum(float(w) * A[int(r)].astype(np.float64) for r, w in zip(rows, weights))
                X = self.planes[i]
                x = sum(float(b) * X[int(tx)].astype(np.float64) for tx, b in zip(texels, tw))
                out[i] = float(np.dot(u, x)) if active else 0.0
            return out
        Arr4 = self.Array4f
        w4 = [Arr4(w) for w in weights]
        b4 = [Arr4(b) for b in tw]
        # One loop per packet count: channels of equal rank share it (their rows' indices and the loop
        # counter), a channel of lower rank runs its own, shorter one.
        widths = {}  # packets per row -> the channels with that many
        for i in self.angular:
            widths.setdefault(self.t.r4[i] // 4, []).append(i)
        for q4, chans in widths.items():
            out.update(self._packet_loop(q4, chans, rows, w4, texels, b4, active))
        return out

    def _packet_loop(self, q4, chans, rows, w4, texels, b4, active):
        """``sum_k <u[k], x[k]>`` over the q4 packets of the channels ``chans`` (one symbolic loop)."""
        dr, Arr4 = self.dr, self.Array4f
        # Loop invariants: the rows' and texels' first packet.
        row0 = [r * q4 for r in rows]
        tex0 = [tx * q4 for tx in texels]
        # Packets per iteration: 2 was not measurably faster on the shared test machine and compiles slower.
        step = self.UNROLL if q4 % self.UNROLL == 0 else 1

        def cond(k, *acc):
            return active & (k < q4)

        def body(k, *acc):
            acc = list(acc)
            for c, i in enumerate(chans):
                for j in range(step):
                    u = Arr4(0)
                    for r0, w in zip(row0, w4):
                        u = dr.fma(w, dr.gather(Arr4, self.angular[i], r0 + k + j), u)
                    x = Arr4(0)
                    for t0, b in zip(tex0, b4):
                        x = dr.fma(b, dr.gather(Arr4, self.planes[i], t0 + k + j), x)
                    acc[c] = dr.fma(u, x, acc[c])
            return (k + step, *acc)

        init = (self.UInt(0), *[Arr4(0) for _ in chans])
        res = dr.while_loop(init, cond, body)
        return {i: dr.sum(a) for i, a in zip(chans, res[1:])}

    def cosine(self, keys, weights, active):
        """The light cosine (or its log) of the rows at places ``keys`` of the row table (:meth:`slot_keys`),
        interpolated with the same weights."""
        acc = 0.0
        for k, w in zip(keys, weights):
            acc = acc + w * self._gather(self.cos_keys, k, active)
        return acc

    def smooth_values(self, light, view, texels, tw, active, *, u=None):
        """Channel values, cosine and view weight of the smooth method: per view slot, the RBF rows of a
        smooth light set (weights: the Gaussian kernel and affine tail of the query light) or its
        barycentric rows. With ``u`` (stochastic), one view slot drawn by it (:meth:`pick`), at weight 1;
        the third value is then the slots' weight sum, else 1."""
        dr, g = self.dr, self._gather
        vx, vy, _ = self.project(view)
        lx, ly, _ = self.project(light)
        lu = self._unit(light)
        vi, vw, _ = self.locate(self.vb, vx, vy, 0, active)
        w_view = 1.0
        if u is not None:
            view_row, w_view = self.pick(vi, vw, u)
            vi, vw = [view_row], [self._sel(w_view > 0, 1.0, 0.0)]
        chans = list(self.planes)
        acc = {i: 0.0 for i in chans}
        cos = 0.0
        for a in range(len(vi)):
            use = active & (vw[a] > 0) if self.jit else (active and vw[a] > 0)
            s = g(self.view_set, vi[a], use)
            cnt = g(self.sm_cnt, s, use)
            smooth = use & (cnt > 0) if self.jit else (use and cnt > 0)
            bary = use & ~smooth if self.jit else (use and not smooth)
            # Barycentric light sets (too few lights, or leave-one-out preferred the blend).
            li, lw, _ = self.locate(self.lb, lx, ly, s, bary)
            keys = [vi[a] * self.lmax + li[b] for b in range(3)]
            rows = [g(self.row_table, k, bary) for k in keys]
            ws = [self._sel(bary, vw[a] * lw[b], 0.0) for b in range(3)]
            vals = self.channel_values(rows, ws, texels, tw, bary)
            for i in chans:
                acc[i] = acc[i] + self._sel(bary, vals[i], 0.0)
            cos = cos + self._sel(bary, self.cosine(keys, ws, bary), 0.0)
            # Smooth light sets: d kernel rows, then the tail's rows (x^a y^b z^c, angular.TAILS).
            base, off, inv = g(self.sm_row, vi[a], smooth), g(self.sm_off, s, smooth), g(self.sm_inv, s, smooth)
            total = cnt + g(self.sm_nterms, s, smooth)
            state = (
                self.UInt(0) if self.jit else 0,
                *[self.Float(0.0) if self.jit else 0.0 for _ in chans],
                self.Float(0.0) if self.jit else 0.0,
            )

            def cond(m, *st, smooth=smooth, total=total):
                return smooth & (m < total) if self.jit else (smooth and m < total)

            def body(m, *st, base=base, off=off, inv=inv, cnt=cnt, wa=vw[a], smooth=smooth):
                kern = m < cnt
                d = off + self._sel(kern, m, 0)
                dot = lu[0] * g(self.sm_dirs[0], d) + lu[1] * g(self.sm_dirs[1], d) + lu[2] * g(self.sm_dirs[2], d)
                k_val = dr.exp(-dr.maximum(2.0 - 2.0 * dot, 0.0) * inv)
                t = self._sel(kern, cnt, m) - cnt  # the tail term (0 on kernel rows: no unsigned wrap)
                tail = 1.0
                for k in range(3):
                    e = g(self.sm_pow[k], t)
                    tail = tail * self._sel(e == 0, 1.0, self._sel(e == 1, lu[k], lu[k] * lu[k]))
                w = wa * self._sel(kern, k_val, tail)
                row = base + m
                vals = self.channel_values([row], [w], texels, tw, smooth)
                out = [st[c] + vals[i] for c, i in enumerate(chans)]
                return (m + 1, *out, st[-1] + w * g(self.cos_rows, row))

            res = dr.while_loop(state, cond, body)
            for c, i in enumerate(chans):
                acc[i] = acc[i] + self._sel(smooth, res[1 + c], 0.0)
            cos = cos + self._sel(smooth, res[-1], 0.0)
        return acc, cos, w_view

    def decode(self, values):
        """Linear RGB (r, g, b) of per-channel-index values, the colour model of the tables."""
        dr = self.dr
        x = [0.0 if i is None else values[i] for i in self.t.channel_index]
        model = self.t.color_model
        if model == "rgb":
            return x
        if model == "ubo2014":
            ye = dr.exp(x[0])
            x = [ye - self.t.eps, x[1] * ye, x[2] * ye]
        M = self.t.decode_matrix
        return [float(M[k, 0]) * x[0] + float(M[k, 1]) * x[1] + float(M[k, 2]) * x[2] for k in range(3)]

    def eval(self, light, view, uv, cos_out, active, *, level=None, xi=None):
        """``f(light, view) * cos_out`` as linear RGB ``[r, g, b]`` (Floats of the variant).

        Parameters
        ----------
        light, view : Vector3f
            Directions in the sample frame (z > 0 where ``active``).
        uv : Point2f
        cos_out : Float
            Cosine of Mitsuba's ``wo``.
        level : Float, optional
            Mip level (the ``mipmap`` filter); None: level 0.
        xi : (Float, Float), optional
            With ``stochastic``: the numbers in [0, 1) that draw the direction row (or view slot) and
            the texel; default :meth:`query_random` of the query.
        """
        dr = self.dr
        texels, tw = self.taps(uv, level=level)
        weight = 1.0  # stochastic: the drawn row's and texel's weight sum (the estimate's factor)
        if self.stochastic:
            xi = self.query_random(light, view, uv) if xi is None else xi
            texel, weight = self.pick(texels, tw, xi[1])
            texels, tw = [texel], [1.0]
        if self.smooth:
            values, c, w_view = self.smooth_values(
                light, view, texels, tw, active, u=xi[0] if self.stochastic else None
            )
            weight = weight * w_view
        else:
            keys, weights = self.slot_keys(light, view, active)
            c = None
            if self.stochastic:
                # The cosine to divide out: of every row (a scalar each) where the channels are linear, so that
                # the estimate's expectation is the deterministic value; of the drawn row alone for log
                # luminance, so that each drawn value is a whole ABRDF value (exact for a Lambertian).
                if self.t.cosine_included and not self.t.log_cosine:
                    c = self.cosine(keys, weights, active)
                key, w_row = self.pick(keys, weights, xi[0])
                keys, weights, weight = [key], [1.0], weight * w_row
            rows = [self._gather(self.row_table, k) for k in keys]
            if self.t.cosine_included and c is None:
                c = self.cosine(keys, weights, active)
            values = self.channel_values(rows, weights, texels, tw, active)
        rgb = self.decode(values)
        if not self.t.cosine_included:
            factor = cos_out
        else:
            c = dr.exp(c) if self.t.log_cosine else dr.maximum(c, 1e-6)
            factor = cos_out / c
        factor = factor * weight
        return [self._sel(active, v * factor, 0.0) for v in rgb]
