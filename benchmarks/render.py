"""Time per sample of the Mitsuba plugin (issue 19) against Mitsuba's roughconductor and a BTF lookup.

Run: ``.venv/bin/python benchmarks/render.py [--resolution 512] [--spp 1] [--repeat 2] [--sampler cosine]``.
Prints a Markdown table for BENCHMARKS.md. ``--sampler-variance`` instead compares the
plugin's two samplers (cosine-weighted, mean-ABRDF lobes) by their pixel variance.

The scene: the built-in sphere (:mod:`linbtf.render.scenes`), ``llvm_ad_rgb``,
a directional light and a constant environment, paths of length up to 4.
Time per sample = render wall time / (width * height * spp); every row
renders the same scene, only the sphere's BSDF differs:

- ``linbtf model 256x256 k=64``: a rank-64 model on the ubo2014 sampling
  (22,801 pairs) with 256 x 256 texels. It is a real fit of a 32 x 32
  ``linbtf.synth`` fabric at rank 64 whose coefficient rows V are tiled 8 x 8
  (the evaluation's cost depends on n, k and the texel count, not on the
  values; a 256 x 256 fit needs the 17.9 GB BTF in memory);
- ``linbtf model 64x64 k=64``: the same, tiled 2 x 2;
- ``decompressed BTF 64x64 lookup``: that 64 x 64 model's reconstruction
  U S V^T as a raw BTF (1.1 GB float32; the 256 x 256 one would be 17.9 GB,
  beyond this machine), evaluated through the same plugin by interpolating
  its matrix entries: the same nine rows, a gather instead of a k-dot;
- ``roughconductor``: Mitsuba's built-in GGX conductor, compiled by Dr.Jit.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import linbtf
from _machine import describe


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


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--sampler-variance", action="store_true", help="compare the samplers' variance instead")
    p.add_argument("--resolution", type=int, default=512)
    p.add_argument("--spp", type=int, default=1)
    p.add_argument("--repeat", type=int, default=2)
    p.add_argument("--rank", type=int, default=64)
    p.add_argument("--sampler", default="cosine", help="the plugin's sampler (the published table: cosine)")
    args = p.parse_args()
    if args.sampler_variance:
        print("machine:", describe())
        sampler_variance()
        return
    from linbtf.render import mitsuba as lm
    from linbtf.render import scenes

    mi = lm.import_mitsuba(variant="llvm_ad_rgb")
    print("machine:", describe())
    print(f"mitsuba {mi.MI_VERSION}, variant {mi.variant()}, DRJIT_LIBLLVM_PATH={lm.llvm_library()}")
    t0 = time.perf_counter()
    btf = linbtf.synth.material("fabric", 32, sampling="ubo2014", rng=0)
    base = linbtf.fit(btf, args.rank)
    del btf
    print(f"base model: {base} ({time.perf_counter() - t0:.0f} s to render and fit)")
    m256, m64 = tiled_model(base, 8), tiled_model(base, 2)
    raw64 = m64.reconstruct()
    print(f"decompressed 64x64 BTF: {raw64.nbytes / 2**30:.2f} GiB")
    cases = [
        (f"linbtf model 256x256 k={args.rank}", lm.bsdf_dict(m256, scale=4.0, sampler=args.sampler)),
        (f"linbtf model 64x64 k={args.rank}", lm.bsdf_dict(m64, scale=4.0, sampler=args.sampler)),
        ("decompressed BTF 64x64 lookup", lm.bsdf_dict(raw64, scale=4.0, sampler=args.sampler)),
        ("roughconductor (Mitsuba, GGX alpha 0.3)", {"type": "roughconductor", "distribution": "ggx",
                                                     "alpha": 0.3}),
    ]
    res = args.resolution
    samples = res * res * args.spp
    rows = []
    for name, bsdf in cases:
        d = scenes.scene_dict(mi, bsdf, scene="sphere", light=(45.0, 30.0), ambient=0.2, resolution=(res, res),
                              spp=args.spp, max_depth=4)
        scene = mi.load_dict(d)
        times = []
        for r in range(args.repeat + 1):  # the first run also compiles Dr.Jit's kernels: not counted
            t = time.perf_counter()
            img = mi.render(scene, spp=args.spp, seed=r)
            np.asarray(img)  # wait for the result
            if r:
                times.append(time.perf_counter() - t)
        best = min(times)
        rows.append((name, best, best / samples))
        print(f"  {name}: best {best:.2f} s of {args.repeat}", file=sys.stderr, flush=True)
    ref = rows[-1][2]
    print()
    print(f"{res} x {res}, {args.spp} spp ({samples} samples), best of {args.repeat} (after one warm-up)")
    print()
    print("| BSDF | render (s) | time per sample (us) | vs roughconductor |")
    print("|---|---|---|---|")
    for name, best, per in rows:
        print(f"| {name} | {best:.2f} | {per * 1e6:.2f} | {per / ref:.0f}x |")


if __name__ == "__main__":
    main()
