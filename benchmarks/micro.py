"""Micro-benchmarks behind three figures of BENCHMARKS.md and the CHANGELOG, kept so they can be rerun.

    PYTHONPATH=src .venv/bin/python benchmarks/micro.py [--cache /tmp/linbtf-bench] [eigh] [update] [gathers]
        [--busy N]

``eigh``
    LAPACK's dsyevr by index against dsyevd (all pairs), on one thread (how
    :func:`linbtf.linalg.kernels.top_eigh` runs sides up to ``ONE_THREAD_SIDE``),
    graded and Gaussian spectra, n = 320 to 2,048, k / n = 0.02 to 0.43: the
    ratio behind ``top_eigh``'s switch at k = n / 8.
``update``
    The one-pass update (:class:`linbtf.linalg.incremental.IncrementalSvd`) of
    the cached 6,561 x 4,096 benchmark matrix (``benchmarks/onepass.py``'s,
    built by ``benchmarks/svd.py``) at k = 16 to 128: MB/s of data it keeps up
    with, its row parts (each on one BLAS thread) run in turn, at once on the
    cores, and as the update chooses
    (:class:`linbtf.linalg.incremental.ThreadChoice`); ``--busy N`` runs it
    beside N processes that spin on a core each (a shared machine).
``gathers``
    Dr.Jit packet gathers (``llvm_ad_rgb``'s backend) of 9 rows x 128 float32
    coefficients a query, 4 to 32 floats a gather, on random and on sorted
    (coherent) rows of a 6,561-row table: what a model's evaluation in the
    Mitsuba kernel reads (``linbtf.render.kernel``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np


def _best(fn, repeat: int = 3) -> float:
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def eigh() -> None:
    import scipy.linalg
    from threadpoolctl import threadpool_limits

    rng = np.random.default_rng(0)
    print("n, spectrum, dsyevd ms, dsyevr-by-index / dsyevd at k/n = 0.02 0.05 0.1 0.25 0.43 (one thread)")
    with threadpool_limits(1):
        for n in (320, 448, 1024, 2048):
            for spectrum in ("graded", "gaussian"):
                X = rng.standard_normal((n + 800, n))
                if spectrum == "graded":
                    X *= np.logspace(0, -3, n)
                N = X.T @ X
                te = _best(lambda N=N: scipy.linalg.eigh(N, lower=False, check_finite=False, driver="evd"))
                ratios = []
                for frac in (0.02, 0.05, 0.1, 0.25, 0.43):
                    k = max(1, int(n * frac))
                    top = (n - k, n - 1)
                    tr = _best(lambda N=N, top=top: scipy.linalg.eigh(N, lower=False, check_finite=False, driver="evr",
                                                                      subset_by_index=top))
                    ratios.append(f"{tr / te:.2f}")
                print(f"{n}, {spectrum}, {te * 1e3:.1f}, {' '.join(ratios)}", flush=True)


def update(cache: Path, busy: int = 0) -> None:
    import multiprocessing

    from linbtf.linalg.incremental import IncrementalSvd, ThreadChoice
    from linbtf.linalg.kernels import one_pass_width

    A = np.load(cache / "ubo2003-64-logY.npy")
    n, m = A.shape
    spinners = [multiprocessing.Process(target=_spin, daemon=True) for _ in range(busy)]
    for proc in spinners:
        proc.start()
    print(f"one-pass update of {n} x {m} beside {busy} busy processes: MB/s of data over 3,072 columns after 768")
    print("k, l, parts in turn, parts at once, chosen")
    try:
        for k in (16, 32, 64, 128):
            l = one_pass_width(k, min(n, m))
            rates = []
            for choice in (lambda: ThreadChoice.fixed(True), lambda: ThreadChoice.fixed(False), ThreadChoice):
                best = float("inf")
                for _ in range(2):
                    s = IncrementalSvd(n, l)
                    s.threads = choice()
                    s.step(0, 768, np.ascontiguousarray(A[:, :768]))
                    blocks = [np.ascontiguousarray(A[:, 768 * j : 768 * (j + 1)]) for j in range(1, 5)]
                    t0 = time.perf_counter()
                    for j, blk in enumerate(blocks, start=1):
                        s.step(768 * j, 768 * (j + 1), blk)
                    best = min(best, time.perf_counter() - t0)
                rates.append(f"{4 * 768 * n * 4 / best / 1e6:.0f}")
            print(f"{k}, {l}, {', '.join(rates)}", flush=True)
    finally:
        for proc in spinners:
            proc.terminate()


def _spin() -> None:
    while True:
        pass


def gathers() -> None:
    from linbtf.render import mitsuba as lm

    lm.import_mitsuba(variant="llvm_ad_rgb")  # sets DRJIT_LIBLLVM_PATH where Debian's LLVM 19 is
    import drjit as dr
    from drjit.llvm import Array4f, ArrayXf, Float, UInt32

    N, rows, r = 1 << 20, 6561, 128
    T = Float(np.random.default_rng(0).random(rows * r).astype(np.float32))
    idx = np.random.default_rng(1).integers(0, rows, N).astype(np.uint32)
    print("9 rows x 128 float32 coefficients a query, 2^20 queries: ns a query")
    for P in (4, 8, 16, 32):
        q = r // P
        for order, ix in (("random", idx), ("coherent", np.sort(idx))):
            base = [(UInt32(ix) + 37 * s) % rows for s in range(9)]

            def body(k, acc, base=base, P=P, q=q):
                for b in base:
                    g = dr.gather(Array4f, T, b * q + k) if P == 4 else dr.gather(ArrayXf, T, b * q + k, shape=(P, N))
                    for j in range(P):
                        acc = acc + g[j]
                return k + 1, acc

            def run(body=body, q=q):
                out = dr.while_loop((UInt32(0), Float(0)), lambda k, acc: k < q, body)[1]
                dr.eval(out)
                dr.sync_thread()

            run()  # compiles
            print(f"packets of {P}, {order}: {_best(run) / N * 1e9:.1f}", flush=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("parts", nargs="*", help="eigh, update, gathers (default: all three)")
    p.add_argument("--cache", type=Path, default=Path("/tmp/linbtf-bench"))
    p.add_argument("--busy", type=int, default=0, help="update: processes spinning beside it")
    args = p.parse_args()
    unknown = set(args.parts) - {"eigh", "update", "gathers"}
    if unknown:
        p.error(f"unknown parts {sorted(unknown)}: choose from eigh, update, gathers")
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from _machine import describe

    print("machine:", describe())
    for part in args.parts or ["eigh", "update", "gathers"]:
        {"eigh": eigh, "update": lambda: update(args.cache, args.busy), "gathers": gathers}[part]()


if __name__ == "__main__":
    main()
