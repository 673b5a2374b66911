"""Rendering in texel blocks (issue 16): whole-view shading against cache-sized blocks, one run.

    nice .venv/bin/python benchmarks/synth_blocks.py [--size 64] [--kind leather] [--repeat 2]

``render`` shades each view over all texels at once (temporaries of rows x
texels: 151 x 4,096 floats at 64 x 64, 151 x 160,000 at 400 x 400);
``render_blocks`` shades the same values :data:`~linbtf.synth.shading.SHADE_TEXELS`
texels at a time, on 1 thread and on every core. Reported: wall time and
CPU seconds of this process (CPU time is what a loaded, shared machine
does not distort much), best of ``--repeat``, and the largest difference
from ``render``.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--size", type=int, default=64)
    p.add_argument("--kind", default="leather")
    p.add_argument("--sampling", default="ubo2014")
    p.add_argument("--repeat", type=int, default=2)
    args = p.parse_args()

    import linbtf
    from linbtf.synth import make_surface, render, render_blocks

    s = linbtf.sampling.preset(args.sampling)
    surface = make_surface(args.kind, (args.size, args.size), np.random.default_rng(2026))
    cores = len(os.sched_getaffinity(0))
    cases = {"render (whole views)": lambda: render(surface, s),
             "render_blocks, 1 thread": lambda: np.concatenate(
                 [b for _, b in render_blocks(surface, s, 4096, workers=1)], axis=2),
             f"render_blocks, {cores} threads": lambda: np.concatenate(
                 [b for _, b in render_blocks(surface, s, 4096, workers=cores)], axis=2)}
    best = {c: (np.inf, np.inf) for c in cases}
    ref = None
    diff = {}
    for _ in range(args.repeat):
        for c, fn in cases.items():
            w0, c0 = time.perf_counter(), time.process_time()
            out = fn()
            w, cpu = time.perf_counter() - w0, time.process_time() - c0
            best[c] = (min(best[c][0], w), min(best[c][1], cpu))
            ref = out if ref is None else ref
            diff[c] = float(np.max(np.abs(out - ref)) / np.max(np.abs(ref)))
    print(f"{args.kind} {args.size} x {args.size} on {args.sampling} ({s.n} pairs); load "
          f"{' '.join(f'{x:.1f}' for x in os.getloadavg())}\n")
    print("| render | wall (s) | CPU (s) | max relative difference |\n|---|---|---|---|")
    for c, (w, cpu) in best.items():
        print(f"| {c} | {w:.1f} | {cpu:.1f} | {diff[c]:.1e} |")


if __name__ == "__main__":
    main()
