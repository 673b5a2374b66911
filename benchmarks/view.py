"""Frame time of the browser viewer and its data size per texel.

A 256 x 256 model at rank 64 on the ubo2014 sampling: a 32 x 32 synthetic leather fitted at
rank 64 (log Y and chroma), its texel weights tiled 8 x 8 (the frame time depends on the sizes
only; the tiling keeps the picture a real material). Each precision's folder is opened in
headless Chromium (software WebGL2 unless --gpu) and ``linbtfViewer.frameTime(n)`` renders n
frames of each mode, each waited for (a one-pixel read-back), and reports the median. The sphere
is timed with the interpolate and the smooth method in the same page (their ratio is the cost of
the smooth model per pixel); the first smooth sphere frame, which also builds the RBF coefficients
of the basis (renderer.js prepareSmooth), is timed on its own.
The CPU evaluation of the same texture (``linbtf.render.texture``) is timed as the peer, and
the page's texture is compared with it (PSNR, 8-bit sRGB) at five measured pairs.

Run: ``.venv/bin/python benchmarks/view.py [--frames 10] [--gpu]``; prints Markdown tables.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _machine import describe

import linbtf
from linbtf.color import srgb_encode
from linbtf.model import ChannelModel, LinearModel
from linbtf.render import texture
from linbtf.sampling import cartesian_to_spherical
from linbtf.view import write_viewer
from linbtf.view.browser import launch, open_viewer
from linbtf.view.packing import preset_rows


def tiled_model(size: int, tiles: int, rank: int) -> LinearModel:
    btf = linbtf.synth.material("leather", size, sampling="ubo2014", rng=1)
    small = linbtf.fit(btf, rank)
    chans = {}
    for ch, cm in small.channels.items():
        V = cm.V.reshape(size, size, rank)
        V = np.tile(V, (tiles, tiles, 1)).reshape(-1, rank) / tiles  # stays orthonormal
        chans[ch] = ChannelModel(cm.U, cm.S * tiles, V)
    return LinearModel(
        chans, small.sampling, (size * tiles, size * tiles), color_model=small.color_model, name="leather-tiled"
    )


def angles(v):
    t, p = cartesian_to_spherical(v)
    return [float(np.degrees(t)), float(np.degrees(p))]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--frames", type=int, default=10)
    p.add_argument("--gpu", action="store_true", help="hardware WebGL (ANGLE on Vulkan) instead of SwiftShader")
    p.add_argument(
        "--precision",
        action="append",
        choices=("u16", "u8", "f16"),
        help="coefficient precisions measured (repeatable; default all three)",
    )
    p.add_argument(
        "--smooth-frames",
        type=int,
        default=None,
        help="frames of the smooth sphere (default --frames; each is tens of times an interpolated one)",
    )
    args = p.parse_args()
    print("machine:", describe())
    t0 = time.perf_counter()
    model = tiled_model(32, 8, 64)
    print(f"model: {model} (built in {time.perf_counter() - t0:.1f} s)")
    s = model.sampling
    rows = preset_rows(s, 6)[1:]
    light, view = s.light[rows[1]], s.view[rows[1]]
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        texture(model, light, view)
        times.append(time.perf_counter() - t0)
    cpu_ms = 1000 * min(times)
    print()
    print(
        "| coefficients | bytes / texel (coefficients) | bytes / texel (with the basis) | folder MB | "
        "page load to first frame (s) | texture 256x256 (ms) | texture, method smooth (ms) | tiled patch 512x512 (ms) | "
        "sphere 320x320 (ms) | sphere, method smooth (ms) | smooth / interpolate sphere | first smooth sphere frame (s) | "
        "min PSNR at 5 measured pairs (dB) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    with launch(gpu=args.gpu) as browser, tempfile.TemporaryDirectory() as tmp:
        for precision in args.precision or ("u16", "u8", "f16"):
            folder = Path(tmp) / precision
            _, packed = write_viewer(model, folder, precision=precision)
            mb = sum(f.stat().st_size for f in folder.rglob("*") if f.is_file()) / 1e6
            sizes = packed.bytes_per_texel()
            t0 = time.perf_counter()
            with open_viewer(browser, folder, hash="#mode=texture&exposure=3") as page:
                load = time.perf_counter() - t0
                ms = {}
                for mode in ("texture", "patch", "sphere"):
                    page.set(mode=mode, light=angles(light), view=angles(view))
                    ms[mode] = page.evaluate("(n) => window.linbtfViewer.frameTime(n)", args.frames)
                # The smooth model: every light of the blended views is a term (its weights computed in JS each frame).
                page.set(mode="texture", method="smooth")
                ms["smooth"] = page.evaluate("(n) => window.linbtfViewer.frameTime(n)", args.frames)
                # The smooth sphere: the GPU evaluates every light's RBF term per pixel (renderer.js SHAPE_PASS).
                t0 = time.perf_counter()
                page.set(mode="sphere", method="smooth")
                first_smooth = time.perf_counter() - t0
                ms["sphere smooth"] = page.evaluate(
                    "(n) => window.linbtfViewer.frameTime(n)", args.smooth_frames or args.frames
                )
                page.set(mode="texture", method="interpolate")
                worst = np.inf
                for r in rows:
                    page.set(light=angles(s.light[r]), view=angles(s.view[r]))
                    got = page.pixels()[..., :3].astype(np.float64)
                    want = 255.0 * srgb_encode(3.0 * texture(model, s.light[r], s.view[r]))
                    worst = min(worst, 10 * np.log10(255.0**2 / np.mean((got - want) ** 2)))
            print(
                f"| {precision} | {sizes['coefficients']:.0f} | {sizes['with_basis']:.1f} | {mb:.1f} | {load:.2f} | "
                f"{ms['texture']:.1f} | {ms['smooth']:.1f} | {ms['patch']:.1f} | {ms['sphere']:.1f} | "
                f"{ms['sphere smooth']:.1f} | {ms['sphere smooth'] / ms['sphere']:.1f}x | {first_smooth:.1f} | {worst:.1f} |",
                flush=True,
            )
    print()
    print(f"CPU peer, linbtf.render.texture of the same 256 x 256 texture (numpy, float64): {cpu_ms:.1f} ms")


if __name__ == "__main__":
    main()
