"""How much the column-sample error check of ``ubo2014_full.py`` overstates the ratio to the optimum.

    PYTHONPATH=src .venv/bin/python benchmarks/sample_check_bias.py [--cache /tmp/linbtf-bench]

``ubo2014_full.py`` cannot afford the optimum of a 22,801 x 160,000 matrix; it compares the fitted
basis on 16,384 sampled columns with a converged SVD of that sample, which fits the sample better
than any basis of the whole matrix can: the ratio is an upper bound. This script runs the same
check, with the same ratio of sampled columns to rank (16,384 / 512 = 32: 4,096 columns at rank
128), on the cached 22,801 x 16,384 benchmark matrix of ``svd.py``, whose optimum is known, so the
check's overstatement can be read off beside the true ratio.
"""
import argparse
from pathlib import Path

import numpy as np

from linbtf.linalg import frobenius_norm2, truncated_svd


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--cache", type=Path, default=Path("/tmp/linbtf-bench"))
    p.add_argument("--rank", type=int, default=128)
    p.add_argument("--columns", type=int, default=4096)
    args = p.parse_args()
    B = np.load(args.cache / "ubo2014-logY.npy")   # made by benchmarks/svd.py
    d = np.load(args.cache / "ubo2014-logY.spectrum.npz")
    s, norm2, k = d["s"], float(d["norm2"]), args.rank
    opt = np.sqrt(max(norm2 - np.sum(s[:k] ** 2), 0) / norm2)
    fit = truncated_svd(B, k, rng=0)
    print(f"whole matrix: fitted / optimum {fit.info.error_estimate / opt:.4f} (q = {fit.info.power_iters})")
    U = fit.U.astype(np.float64)
    for seed in (7, 8):   # 7: the sample seed of ubo2014_full.py
        cols = np.sort(np.random.default_rng(seed).choice(B.shape[1], args.columns, replace=False))
        C = np.ascontiguousarray(B[:, cols])
        n2 = frobenius_norm2(C)
        fitted = np.sqrt(max(n2 - np.sum((U.T @ C.astype(np.float64)) ** 2), 0) / n2)
        ref = truncated_svd(C, k, method="randomized", power_iters=8, oversample=256)
        best = np.sqrt(max(n2 - np.sum(np.asarray(ref.S, np.float64) ** 2), 0) / n2)
        print(f"sample of {args.columns} columns (seed {seed}): fitted / sample's converged SVD {fitted / best:.4f}")


if __name__ == "__main__":
    main()
