"""One pass over the data: error against the six-pass method, and time against one read of a slow store.

    PYTHONPATH=src .venv/bin/python benchmarks/onepass.py --cache /tmp/linbtf-bench --rates 200e6 20e6 --ranks 32 64 \
        --json benchmarks/results/onepass.json

The matrix: log Y of the synthetic leather on the UBO2003-like sampling,
64 x 64 texels (6,561 x 4,096 float32, 107 MB; ``benchmarks/svd.py``'s
``ubo2003-64``). Three parts, one run:

1. error at rank k of linbtf's ``one-pass`` (the incremental SVD), of the
   two-sketch single-pass method of Tropp, Yurtsever, Udell and Cevher (2017,
   Algorithm 7: Y = A Omega, W = Psi A, X = (Psi Q)^+ W; written here, for the
   comparison only) at several sketch sizes, and of the six-pass randomized
   method, against the Eckart-Young optimum (exact SVD);
2. out of core through a throttled reader at each of ``--rates`` (bytes per
   second, slept in the reader thread, so it overlaps the products as a slow
   disk would; a stand-in for a cold store, since dropping the page cache
   needs root): wall time and error of ``one-pass`` (the median of
   ``--repeat`` fits, and apart the first fit of its process, which learns
   the update's BLAS threads on its own steps) and ``randomized``
   against one plain read of the data through the same reader, and what
   ``auto`` measures and picks there; ``krylov`` keeps its long arrays in
   memory, so it has no out-of-core run: its passes (in memory, part 1)
   times one read bound what it would take;
3. ``bytes_read`` of each against the data's size.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))


def tropp_two_sketch(A: np.ndarray, k: int, l: int, s: int, seed: int = 0):
    """Tropp et al. (2017) Algorithm 7 with rank-k truncation, in float64 (the comparison's reference)."""
    rng = np.random.default_rng(seed)
    r, M = A.shape
    Y = A @ rng.standard_normal((M, l)).astype(np.float32)
    Psi = rng.standard_normal((s, r)).astype(np.float32)
    W = Psi @ A
    Q = np.linalg.qr(Y.astype(np.float64))[0]
    X = np.linalg.lstsq(Psi.astype(np.float64) @ Q, W.astype(np.float64), rcond=None)[0]
    Ux, S, Vt = np.linalg.svd(X, full_matrices=False)
    return Q @ Ux[:, :k], S[:k], Vt[:k].T


def throttled(B: np.ndarray, rate: float):
    """A ColumnSource reading B's columns at ``rate`` bytes per second (a sleep per block)."""
    from linbtf.scale.source import ColumnSource

    def reader(a, b):
        time.sleep(4.0 * B.shape[0] * (b - a) / rate)
        return B[:, a:b]

    return ColumnSource(reader, B.shape[0], B.shape[1], "throttled", align=256)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cache", type=Path, default=Path("/tmp/linbtf-bench"))
    p.add_argument("--ranks", nargs="+", type=int, default=[32, 64])
    p.add_argument("--rates", nargs="+", type=float, default=[200e6, 20e6], help="throttled read rates, bytes/s")
    p.add_argument("--memory", default="200M", help="out-of-core budget")
    p.add_argument("--repeat", type=int, default=3, help="one-pass fits after the first, out of core (median)")
    p.add_argument("--json", type=Path)
    args = p.parse_args()

    from svd import build_matrix

    from linbtf.linalg import truncated_svd
    from linbtf.linalg.incremental import ThreadChoice
    from linbtf.scale import outofcore

    B = np.load(build_matrix("ubo2003-64", args.cache))
    B64 = B.astype(np.float64)
    s_all = np.linalg.svd(B64, compute_uv=False)
    norm = float(np.sqrt(np.sum(s_all**2)))

    def err(U, S, V):
        return float(np.linalg.norm(B64 - (U * S) @ V.T) / norm)

    rows = []
    for k in args.ranks:
        opt = float(np.sqrt(np.sum(s_all[k:] ** 2)) / norm)
        row = {"k": k, "optimum": opt}
        t0 = time.perf_counter()
        six = truncated_svd(B, k, method="randomized")
        row["randomized"] = {"error": err(*six), "passes": six.info.passes, "seconds": time.perf_counter() - t0}
        t0 = time.perf_counter()
        kry = truncated_svd(B, k, method="krylov")
        row["krylov"] = {"error": err(*kry), "passes": kry.info.passes, "seconds": time.perf_counter() - t0}
        t0 = time.perf_counter()
        one = truncated_svd(B, k, method="one-pass")
        row["one-pass"] = {
            "error": err(*one),
            "estimate": one.info.error_estimate,
            "passes": one.info.passes,
            "seconds": time.perf_counter() - t0,
        }
        row["tropp"] = {
            f"l={a}k s={b}k": err(*tropp_two_sketch(B, k, min(B.shape[0], a * k), min(B.shape[0], b * k)))
            for a, b in ((2, 4), (3, 6), (4, 12), (6, 12))
        }
        for rate in args.rates:
            cold = row.setdefault("cold", {})[f"{rate / 1e6:g} MB/s"] = {}
            src = throttled(B, rate)
            t0 = time.perf_counter()
            for a in range(0, B.shape[1], 256):
                src.read(a, min(B.shape[1], a + 256))
            cold["one_read_seconds"] = time.perf_counter() - t0
            method, auto = outofcore.measured_choice(throttled(B, rate), k, memory=args.memory)
            cold["auto"] = {"chose": method, "predicted": auto.get("predicted"), "read_rate": auto.get("read_rate")}
            for method in ("one-pass", "randomized"):
                times = []
                # one-pass: first with the update's thread choice forgotten (a fit that is the first of its
                # process learns it on its own steps), then --repeat fits that start from what it learned
                runs = 1 + args.repeat if method == "one-pass" else 1
                for run in range(runs):
                    if method == "one-pass" and run == 0:
                        ThreadChoice._shared.clear()
                    t0 = time.perf_counter()
                    res = outofcore.svd(throttled(B, rate), k, method=method, memory=args.memory, progress=False)
                    times.append(time.perf_counter() - t0)
                cold[method] = {
                    "seconds": float(np.median(times[1:] if runs > 1 else times)),
                    "all_seconds": times,
                    "error": err(*res),
                    "bytes_read_over_data": res.info.bytes_read / B.nbytes,
                    "passes": res.info.passes,
                    "block_columns": res.info.block_columns,
                }
        rows.append(row)
        print(json.dumps(row, indent=1), flush=True)
    print("\n| k | optimum | randomized (6 passes) | krylov (passes) | one-pass | one-pass estimate | Tropp 2-sketch best |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        best = min(r["tropp"].values())
        print(
            f"| {r['k']} | {r['optimum']:.5f} | {r['randomized']['error'] / r['optimum']:.4f}x | "
            f"{r['krylov']['error'] / r['optimum']:.4f}x ({r['krylov']['passes']}) | "
            f"{r['one-pass']['error'] / r['optimum']:.4f}x | {r['one-pass']['estimate'] / r['one-pass']['error']:.4f}"
            f" of true | {best / r['optimum']:.4f}x |"
        )
    print(
        "\n| k | read rate | one read | one-pass: median time (x one read), error / six-pass in memory, bytes |"
        " one-pass, the first fit of its process |"
        " randomized: time (x one read), passes, bytes | krylov (in memory only): at least passes x one read |"
        " auto picks (predicted one-pass, randomized) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        for rate, c in r["cold"].items():
            one, six, t1 = c["one-pass"], c["randomized"], c["one_read_seconds"]
            pr = c["auto"]["predicted"] or {}
            print(
                f"| {r['k']} | {rate} | {t1:.2f} s | {one['seconds']:.2f} s ({one['seconds'] / t1:.2f}x), "
                f"{one['error'] / r['randomized']['error']:.4f}, {one['bytes_read_over_data']:.2f}x | "
                f"{one['all_seconds'][0]:.2f} s ({one['all_seconds'][0] / t1:.2f}x) | "
                f"{six['seconds']:.1f} s ({six['seconds'] / t1:.2f}x), {six['passes']}, "
                f"{six['bytes_read_over_data']:.2f}x | >= {r['krylov']['passes'] * t1:.1f} s "
                f"({r['krylov']['passes']}x) | {c['auto']['chose']} "
                f"({pr.get('one-pass', float('nan')):.1f} s, {pr.get('randomized', float('nan')):.1f} s) |"
            )
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
