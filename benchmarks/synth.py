"""Render time of synthetic materials (issue: a 64 x 64 material on ubo2014 in under a minute).

Run: ``.venv/bin/python benchmarks/synth.py [--size 64] [--repeat 3]``. Prints a
Markdown table (best of ``--repeat`` runs per kind) for BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import linbtf
from _machine import describe


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--size", type=int, default=64)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--samplings", nargs="+", default=["dome1", "dome2"])
    args = p.parse_args()
    print("machine:", describe())
    print()
    print("| sampling | pairs | kind | texels | best render time (s) | values / s |")
    print("|---|---|---|---|---|---|")
    for name in args.samplings:
        s = linbtf.sampling.preset(name)
        for kind in sorted(linbtf.synth.KINDS):
            times = []
            for r in range(args.repeat):
                t0 = time.perf_counter()
                btf = linbtf.synth.material(kind, args.size, sampling=s, rng=r)
                times.append(time.perf_counter() - t0)
            best = min(times)
            print(f"| {name} | {s.n} | {kind} | {args.size}x{args.size} | {best:.2f} | "
                  f"{btf.data.size / best:.3g} |", flush=True)


if __name__ == "__main__":
    main()
