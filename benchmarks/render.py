"""Time per sample of the Mitsuba plugin against Mitsuba's roughconductor, the raw BTF and a kNN baseline.

Run: ``.venv/bin/python benchmarks/render.py [--resolution 256] [--spp 16] [--repeat 1] [--texels 64]``.
Prints a Markdown table for BENCHMARKS.md. ``--sampler-variance`` instead compares the
plugin's two samplers (cosine-weighted, mean-ABRDF lobes) by their pixel variance.

The scene (the issue's): the built-in sphere (:mod:`linbtf.render.scenes`),
256 x 256, 16 spp, a directional light, paths of length 2, ``llvm_ad_rgb``.
Time per sample = render wall time / (width * height * spp), the best of
``--repeat`` rounds that render every case once each (``--only NAME`` keeps the
rows whose name contains NAME, with the two reference rows); every row
renders the same scene, only the sphere's BSDF differs:

- a 64 x 64 ``linbtf.synth`` leather on the ubo2003 sampling (6,561 pairs):
  the raw BTF through the plugin (nine rows interpolated, a gather each), its
  rank-128 fit and that fit truncated to rank 32 (bilinear texels; one row
  with the nearest texel; one with the chroma channels at rank 4), the raw BTF with ``method=nearest`` (the grid
  lookup);
- the raw BTF and the three models again with ``stochastic=True`` (one direction row and one
  texel tap per evaluation, drawn by their weights);
- the kNN baseline (:func:`register_knn`): how the public Mitsuba 3 BTF
  plugin interpolates images, in Dr.Jit;
- ``roughconductor``: Mitsuba's built-in GGX conductor, compiled by Dr.Jit.

PSNR: each render against the raw BTF rendered by the plugin at
``--reference-spp`` (the pixel footprint averaged out; no other noise with a
directional light and direct lighting only).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _machine import describe

import linbtf


def tiled_model(base, reps: int):
    """``base`` with its texel coefficients tiled reps x reps (same sampling, rank and factors U, S)."""
    h, w = base.shape
    chans = {}
    for name, cm in base.channels.items():
        V = cm.V.reshape(h, w, -1)
        V = np.tile(V, (reps, reps, 1)).reshape(h * reps * w * reps, -1)
        chans[name] = linbtf.model.ChannelModel(cm.U, cm.S, V)
    return linbtf.model.LinearModel(chans, base.sampling, (h * reps, w * reps), color_model=base.color_model,
                                    name=f"{base.name}-tiled{reps}", meta=dict(base.meta))


def sampler_variance(seeds: int = 4, spp: int = 8, res: int = 64) -> None:
    """Pixel variance across seeds of a glossy material in a unit constant environment, per sampler."""
    from linbtf.render import mitsuba as lm
    from linbtf.render import scenes

    mi = lm.import_mitsuba(variant="llvm_ad_rgb")
    model = linbtf.fit(linbtf.synth.material("specular", 16, sampling="ubo2014", rng=1), 16)
    print(f"specular-s1 16x16, rank 16, ubo2014; sphere in a constant environment of radiance 1, {res} x {res}, "
          f"{spp} spp, paths up to 2, {seeds} seeds")
    print()
    print("| sampler | mean radiance | mean pixel variance | render time (s, all seeds) |")
    print("|---|---|---|---|")
    for sampler in lm.SAMPLERS[::-1]:
        t, imgs = time.perf_counter(), []
        for seed in range(seeds):
            d = scenes.scene_dict(mi, lm.bsdf_dict(model, sampler=sampler, scale=2.0), scene="sphere", light=None,
                                  ambient=1.0, resolution=(res, res), spp=spp, max_depth=2, seed=seed)
            imgs.append(np.asarray(mi.render(mi.load_dict(d), spp=spp, seed=seed)))
        imgs = np.array(imgs)
        print(f"| {sampler} | {imgs.mean():.5f} | {imgs.var(axis=0).mean():.3g} | {time.perf_counter() - t:.1f} |")


class _KnnTables:
    """The kNN baseline's data: 8-bit sRGB-encoded images of a raw BTF's rows and its directions."""

    def __init__(self, btf):
        from linbtf.color import srgb_encode
        from linbtf.render.directions import pair_interpolator

        rgb = btf.to_color_model("rgb").data  # (3, n, m) linear
        # Exposure: the 8-bit images hold [0, 1]; one global scale (the 99.9th percentile) as a capture would.
        self.exposure = float(np.quantile(rgb, 0.999)) or 1.0
        code = np.round(srgb_encode(rgb / self.exposure) * 255).astype(np.uint8)
        self.images = code.transpose(1, 2, 0).reshape(-1)  # row-major: (n, m, 3)
        pairs = pair_interpolator(btf.sampling)
        if len(pairs.lights) != 1:
            raise SystemExit("the kNN baseline is written for a tensor sampling (one light set)")
        self.views = pairs.views.directions
        self.lights = pairs.lights[0].directions
        self.row_table = pairs._row_table
        self.shape = btf.shape
        self.m = btf.shape[0] * btf.shape[1]


def register_knn(mi, dr):
    """Register the ``knn_btf`` BSDF: the public Mitsuba 3 BTF plugin's method, written from its description.

    The ``k = 4`` nearest measured (light, view) pairs by the chord distance
    ``d^2 = |l - L|^2 + |v - V|^2``, weights ``1 / d^p`` (``p = 4``, a pair at
    distance 0 takes all the weight), on 8-bit sRGB-encoded images decoded per
    lookup, the texel ``floor(u (W - 1))``, ``floor(v (H - 1))`` of
    ``frac((u, v) * scale)``. On a tensor sampling the 4 nearest pairs are among
    the 4 nearest views times the 4 nearest lights (a pair with a view outside
    the 4 nearest is beaten by that light with each of them), found by one
    scan over the views and one over the lights with a running top 4.
    """
    tables: dict[str, _KnnTables] = {}

    def top4(dirs, q):
        """Indices and squared chords of the 4 nearest of dirs (a (d, 3) NumPy array) to q, sorted."""
        X, Y, Z = (mi.Float(np.ascontiguousarray(dirs[:, k], dtype=np.float32)) for k in range(3))
        n = len(dirs)
        big = mi.Float(1e30)
        state = (mi.UInt32(0), *[big] * 4, *[mi.UInt32(0)] * 4)

        def body(i, d0, d1, d2, d3, i0, i1, i2, i3):
            dx, dy, dz = q.x - dr.gather(mi.Float, X, i), q.y - dr.gather(mi.Float, Y, i), q.z - dr.gather(mi.Float, Z, i)
            d = dx * dx + dy * dy + dz * dz
            # Insertion into a sorted list of 4.
            c0, c1, c2, c3 = d < d0, d < d1, d < d2, d < d3
            n3, j3 = dr.select(c2, d2, dr.select(c3, d, d3)), dr.select(c2, i2, dr.select(c3, i, i3))
            n2, j2 = dr.select(c1, d1, dr.select(c2, d, d2)), dr.select(c1, i1, dr.select(c2, i, i2))
            n1, j1 = dr.select(c0, d0, dr.select(c1, d, d1)), dr.select(c0, i0, dr.select(c1, i, i1))
            n0, j0 = dr.select(c0, d, d0), dr.select(c0, i, i0)
            return i + 1, n0, n1, n2, n3, j0, j1, j2, j3

        res = dr.while_loop(state, lambda i, *a: i < n, body)
        return res[5:9], res[1:5]

    class KnnBTF(mi.BSDF):
        def __init__(self, props):
            mi.BSDF.__init__(self, props)
            t = tables[props["key"]]
            self.t, self.scale = t, float(props["scale"])
            self.images = mi.UInt32(t.images.astype(np.uint32))
            self.rows = mi.UInt32(t.row_table.ravel().astype(np.uint32))
            self.nl = t.row_table.shape[1]
            self.m_flags = mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide
            self.m_components = [self.m_flags]

        def eval(self, ctx, si, wo, active=True):
            ok = active & (mi.Frame3f.cos_theta(si.wi) > 0) & (mi.Frame3f.cos_theta(wo) > 0)
            vi, vd = top4(self.t.views, si.wi)
            li, ld = top4(self.t.lights, wo)
            # The 16 candidate pairs, and the 4 nearest of them (running top 4 again, unrolled).
            best = [(mi.Float(1e30), mi.UInt32(0)) for _ in range(4)]
            for a in range(4):
                for b in range(4):
                    d = vd[a] + ld[b]
                    row = dr.gather(mi.UInt32, self.rows, vi[a] * self.nl + li[b], ok)
                    for s in range(4):
                        c = d < best[s][0]
                        nd, nr = dr.select(c, d, best[s][0]), dr.select(c, row, best[s][1])
                        d, row = dr.select(c, best[s][0], d), dr.select(c, best[s][1], row)
                        best[s] = (nd, nr)
            h, w = self.t.shape
            tu, tv = si.uv.x * self.scale, si.uv.y * self.scale
            tu, tv = tu - dr.floor(tu), tv - dr.floor(tv)
            texel = mi.UInt32(dr.floor(tu * (w - 1))) + w * mi.UInt32(dr.floor(tv * (h - 1)))
            exact = best[0][0] <= 1e-12
            rgb = [mi.Float(0.0)] * 3
            total = mi.Float(0.0)
            for s, (d, row) in enumerate(best):
                wgt = dr.select(exact, 1.0 if s == 0 else 0.0, dr.rcp(dr.maximum(d * d, 1e-24)))  # 1/d^4
                total += wgt
                for c in range(3):
                    code = mi.Float(dr.gather(mi.UInt32, self.images, (row * self.t.m + texel) * 3 + c, ok)) / 255.0
                    lin = dr.select(code <= 0.04045, code / 12.92, dr.power((code + 0.055) / 1.055, 2.4))
                    rgb[c] = rgb[c] + wgt * lin
            # The images include the light's cosine (measured data, B = f cos_l) and the light is wo in
            # radiance transport, so B itself is Mitsuba's f cos_o.
            f = self.t.exposure / total
            return dr.select(ok, mi.Color3f(rgb[0] * f, rgb[1] * f, rgb[2] * f), 0.0)

        def pdf(self, ctx, si, wo, active=True):
            ok = active & (mi.Frame3f.cos_theta(si.wi) > 0) & (mi.Frame3f.cos_theta(wo) > 0)
            return dr.select(ok, mi.warp.square_to_cosine_hemisphere_pdf(wo), 0.0)

        def eval_pdf(self, ctx, si, wo, active=True):
            return self.eval(ctx, si, wo, active), self.pdf(ctx, si, wo, active)

        def sample(self, ctx, si, sample1, sample2, active=True):
            bs = dr.zeros(mi.BSDFSample3f)
            wo = mi.warp.square_to_cosine_hemisphere(sample2)
            pdf = mi.warp.square_to_cosine_hemisphere_pdf(wo)
            ok = active & (mi.Frame3f.cos_theta(si.wi) > 0) & (pdf > 0)
            bs.wo, bs.pdf, bs.eta = wo, dr.select(ok, pdf, 0.0), 1.0
            bs.sampled_type = mi.UInt32(+mi.BSDFFlags.DiffuseReflection)
            bs.sampled_component = 0
            return bs, dr.select(ok, self.eval(ctx, si, wo, ok) / dr.select(ok, pdf, 1.0), 0.0)

        def traverse(self, callback):
            pass

        def to_string(self):
            return "KnnBTF[k=4, p=4, 8-bit sRGB]"

    mi.register_bsdf("knn_btf", lambda props: KnnBTF(props))

    def knn_dict(btf, scale):
        key = f"knn{len(tables)}"
        tables[key] = _KnnTables(btf)
        return {"type": "knn_btf", "key": key, "scale": float(scale)}

    return knn_dict


def _model_mib(model) -> float:
    """Size of a model's factors (U, S, V of every channel) in MiB."""
    return sum(cm.U.nbytes + cm.S.nbytes + cm.V.nbytes for cm in model.channels.values()) / 2**20


def _psnr(img, ref):
    """PSNR (dB) of linear RGB images against a reference, peak = the reference's maximum."""
    mse = float(np.mean((np.asarray(img, np.float64) - ref) ** 2))
    return 10 * np.log10(float(ref.max()) ** 2 / mse) if mse > 0 else float("inf")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--sampler-variance", action="store_true", help="compare the samplers' variance instead")
    p.add_argument("--resolution", type=int, default=256, help="image width and height in pixels")
    p.add_argument("--spp", type=int, default=16, help="samples per pixel of the timed renders")
    p.add_argument("--reference-spp", type=int, default=256, help="samples per pixel of the PSNR reference")
    p.add_argument("--repeat", type=int, default=1, help="timed renders per case (after one warm-up)")
    p.add_argument("--texels", type=int, default=64, help="the synthetic leather's size")
    p.add_argument("--variant", default="llvm_ad_rgb", help="Mitsuba variant (llvm_ad_rgb, cuda_ad_rgb)")
    p.add_argument("--only", help="the rows whose name contains this (and the roughconductor and raw BTF rows)")
    args = p.parse_args()
    if args.sampler_variance:
        print("machine:", describe())
        sampler_variance()
        return
    from linbtf.render import mitsuba as lm
    from linbtf.render import scenes

    mi = lm.import_mitsuba(variant=args.variant)
    import drjit as dr

    knn_dict = register_knn(mi, dr)
    print("machine:", describe())
    print(f"mitsuba {mi.MI_VERSION}, drjit {dr.__version__}, variant {mi.variant()}, "
          f"DRJIT_LIBLLVM_PATH={lm.llvm_library()}")
    t0 = time.perf_counter()
    n = args.texels
    btf = linbtf.synth.material("leather", n, sampling="ubo2003", rng=0)
    m128, m32 = linbtf.fit(btf, 128), None
    m32 = m128.truncate(32)
    print(f"leather {n}x{n} on ubo2003 and its rank-128 fit: {time.perf_counter() - t0:.0f} s; raw BTF "
          f"{btf.nbytes / 2**20:.0f} MiB, rank 128 {_model_mib(m128):.1f} MiB, rank 32 {_model_mib(m32):.1f} MiB")
    scale = 3.0
    cases = [
        ("roughconductor (Mitsuba, GGX alpha 0.3)", {"type": "roughconductor", "distribution": "ggx", "alpha": 0.3}),
        ("linbtf raw BTF", lm.bsdf_dict(btf, scale=scale, sampler="cosine")),
        ("linbtf rank 32", lm.bsdf_dict(m32, scale=scale, sampler="cosine")),
        ("linbtf rank 128", lm.bsdf_dict(m128, scale=scale, sampler="cosine")),
        ("linbtf rank 32/4/4 (chroma at rank 4)", lm.bsdf_dict(m128.truncate([32, 4, 4]), scale=scale,
                                                               sampler="cosine")),
        ("linbtf rank 32, nearest texel", lm.bsdf_dict(m32, scale=scale, sampler="cosine", filter="nearest")),
        ("linbtf raw BTF, method=nearest", lm.bsdf_dict(btf, scale=scale, sampler="cosine", method="nearest")),
        ("kNN baseline (k=4, p=4, 8-bit sRGB)", knn_dict(btf, scale)),
        # Stochastic filtering: one direction row and one texel tap per query, drawn by their weights.
        ("linbtf raw BTF, stochastic", lm.bsdf_dict(btf, scale=scale, sampler="cosine", stochastic=True)),
        ("linbtf rank 32, stochastic", lm.bsdf_dict(m32, scale=scale, sampler="cosine", stochastic=True)),
        ("linbtf rank 128, stochastic", lm.bsdf_dict(m128, scale=scale, sampler="cosine", stochastic=True)),
        ("linbtf rank 32/4/4, stochastic", lm.bsdf_dict(m128.truncate([32, 4, 4]), scale=scale, sampler="cosine",
                                                        stochastic=True)),
    ]
    if args.only:
        cases = [c for c in cases if c[0].startswith(("roughconductor", "linbtf raw BTF")) or args.only in c[0]]
    res = args.resolution
    samples = res * res * args.spp

    def scene_of(bsdf, spp):
        # A directional light and paths of length 2: noise only from the pixel footprint, so that PSNR
        # against the high-spp reference measures the material's evaluation, not Monte Carlo noise.
        return mi.load_dict(scenes.scene_dict(mi, bsdf, scene="sphere", light=(45.0, 30.0), resolution=(res, res),
                                              spp=spp, max_depth=2))

    t = time.perf_counter()
    ref = np.asarray(mi.render(scene_of(cases[1][1], args.reference_spp), spp=args.reference_spp), np.float64)
    print(f"reference: raw BTF, {args.reference_spp} spp, {time.perf_counter() - t:.0f} s", file=sys.stderr)
    # Every case once per round, the rounds in turn: a drift of the machine's speed during the run
    # (this VM's varies by up to 2x over minutes) then reaches every row alike instead of a few.
    scenes_ = [scene_of(bsdf, args.spp) for _, bsdf in cases]
    first, times, imgs = [], [[] for _ in cases], [None] * len(cases)
    for c, scene in enumerate(scenes_):  # the first run also compiles Dr.Jit's kernels: not counted
        t = time.perf_counter()
        imgs[c] = np.asarray(mi.render(scene, spp=args.spp, seed=0))  # np.asarray waits for the result
        first.append(time.perf_counter() - t)
    for r in range(1, args.repeat + 1):
        for c, scene in enumerate(scenes_):
            t = time.perf_counter()
            imgs[c] = np.asarray(mi.render(scene, spp=args.spp, seed=r))
            times[c].append(time.perf_counter() - t)
    rows = []
    for c, (name, _) in enumerate(cases):
        best = min(times[c])
        rows.append((name, best, best / samples, first[c],
                     _psnr(imgs[c], ref) if "roughconductor" not in name else None))
        print(f"  {name}: best {best:.3f} s of {args.repeat}, first (with compile) {first[c]:.1f} s",
              file=sys.stderr, flush=True)
    rc, raw = rows[0][2], rows[1][2]
    print()
    print(f"{res} x {res} sphere, {args.spp} spp ({samples} samples), directional light, paths of length 2, "
          f"{mi.variant()}; best of {args.repeat} rounds (each case once a round) after one warm-up; PSNR against the raw BTF at "
          f"{args.reference_spp} spp")
    print()
    print("| BSDF | render (s) | time per sample (us) | vs roughconductor | vs raw BTF | first render (s) | PSNR (dB) |")
    print("|---|---|---|---|---|---|---|")
    for name, best, per, first, psnr in rows:
        ps = "" if psnr is None else f"{psnr:.1f}"
        print(f"| {name} | {best:.2f} | {per * 1e6:.2f} | {per / rc:.1f}x | {per / raw:.2f}x | {first:.1f} | {ps} |")


if __name__ == "__main__":
    main()
