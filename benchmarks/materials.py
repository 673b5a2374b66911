"""How hard the synthetic materials are (issue 17): chroma spread and the log Y rank for 1 % error.

Run: ``.venv/bin/python benchmarks/materials.py [--sampling ubo2003] [--size 16] [--per-kind 3] [--seed 0]``.
Prints a Markdown table, per kind over the materials of a database
(``linbtf.synth.database``): corr(U/Y, V/Y) over all angle pairs and texels
(issue 17 measured -1.000000 for wood, leather and specular before), the
ratio of the (U/Y, V/Y) covariance's eigenvalues (0 for chroma on one line),
the rank of log Y's truncated SVD for 1 % relative error and the rank-128
error (exact SVDs).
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
from linbtf.linalg import rank_for_error


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--sampling", default="ubo2003")
    p.add_argument("--size", type=int, default=16)
    p.add_argument("--per-kind", type=int, default=3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--kinds", nargs="+", default=sorted(linbtf.synth.KINDS))
    args = p.parse_args()
    print("machine:", describe())
    print()
    print("| kind | materials | corr(U/Y, V/Y) per material | chroma eigenvalue ratio (min) | "
          "log Y rank for 1 % | rank-128 error | seconds |")
    print("|---|---|---|---|---|---|---|")
    for kind in args.kinds:
        t0 = time.perf_counter()
        corr, ratio, ranks, err128 = [], [], [], []
        for btf in linbtf.synth.iter_database(kinds=(kind,), per_kind=args.per_kind, size=args.size,
                                              sampling=args.sampling, rng=args.seed):
            c = btf.to_color_model("ubo2014").data.astype(np.float64)
            u, v = c[1].ravel(), c[2].ravel()
            corr.append(np.corrcoef(u, v)[0, 1])
            ev = np.linalg.eigvalsh(np.cov(u, v))
            ratio.append(ev[0] / ev[1])
            s = np.linalg.svd(c[0], compute_uv=False)
            norm2 = float(np.sum(s**2))
            ranks.append(rank_for_error(s, norm2, 0.01))
            err128.append(float(np.sqrt(np.sum(s[128:] ** 2) / norm2)))
        print(f"| {kind} | {args.per_kind} x {args.size}x{args.size} on {args.sampling} | "
              f"{', '.join(f'{r:+.3f}' for r in corr)} | {min(ratio):.3f} | "
              f"{', '.join(str(r) for r in ranks)} | {', '.join(f'{e:.4f}' for e in err128)} | "
              f"{time.perf_counter() - t0:.1f} |", flush=True)


if __name__ == "__main__":
    main()
