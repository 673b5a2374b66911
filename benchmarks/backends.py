"""Array backends (issue 16): pass orientations, and linbtf against torch and scikit-learn in one run.

    .venv/bin/pip install -e '.[bench]'
    nice .venv/bin/python benchmarks/backends.py --cache /tmp/linbtf-bench [--products-only]

(a) **Products.** For each pass shape, ``A @ X`` and every way of computing
    ``A^T @ Y`` in numpy (OpenBLAS) and torch (MKL), interleaved, the best of
    ``--repeat``: which orientation each BLAS runs fast.
(b) **Truncated SVD.** On the matrices of ``benchmarks/svd.py`` (built and
    cached by it, with their reference spectra) at k = 128 and 512, each in a
    fresh subprocess (its own peak memory): linbtf ``method="auto"`` with
    ``backend`` numpy, torch and auto; ``torch.svd_lowrank`` with linbtf's
    sketch width and power iterations (the same passes, tuned to equal
    error); scikit-learn's ``randomized_svd`` defaults. Then the same
    without torch: a subprocess in which ``import torch`` fails, linbtf auto
    (which then can only be numpy), against the same scikit-learn row
    (scikit-learn does not use torch). For linbtf, the
    wall time is split into the passes, the orthonormalisations
    (Householder QR, Gram orthonormalisers, ``Z C``) and the small SVD.

Results: Markdown on stdout, JSON in ``--json``. The machine is shared:
the load average is printed before each table; compare ratios within a
table only.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))


def load() -> str:
    return " ".join(f"{x:.1f}" for x in os.getloadavg())


# -- (a) products -------------------------------------------------------------------------------

def product_table(cases_nml, repeat: int, *, one_thread: bool = False) -> list[dict]:
    """GFLOP/s of A @ X and each A^T @ Y variant per backend, for C-ordered A of each shape.

    ``one_thread``: every library on one thread, timed in CPU seconds of this
    process (``time.process_time``): the kernels' own speed, nearly blind to
    other jobs on a shared machine (not to their use of the caches), but
    blind also to how a kernel scales over the cores.
    """
    import contextlib

    from threadpoolctl import threadpool_limits

    clock = time.process_time if one_thread else time.perf_counter
    limit = threadpool_limits(1) if one_thread else contextlib.nullcontext()
    if one_thread and "torch" in __import__("linbtf.linalg.backends", fromlist=["available"]).available():
        import torch

        torch.set_num_threads(1)
    from linbtf.linalg.backends import available, get_backend
    from linbtf.linalg.backends._base import pass_flops

    rows = []
    gen = np.random.default_rng(0)
    for (n, m, l_values) in cases_nml:
        A = gen.standard_normal((n, m), dtype=np.float32)
        for l in l_values:
            X = gen.standard_normal((m, l), dtype=np.float32)
            Y = gen.standard_normal((n, l), dtype=np.float32)
            flops = pass_flops(n, m, l)
            cases = {}
            for name in [b for b in available() if b != "torch-cuda"]:
                be = get_backend(name)
                Ab, Xb, Yb = be.put(A), be.to_backend(X), be.to_backend(Y)
                cases[f"{name} A @ X"] = (lambda be=be, Ab=Ab, Xb=Xb: be.nn(Ab, Xb))
                for v in be.TN_VARIANTS:
                    if one_thread and v == "split":
                        continue  # the split is the parallelism itself: no one-thread meaning
                    cases[f"{name} A^T @ Y {v}"] = (lambda be=be, Ab=Ab, Yb=Yb, v=v: be.tn_variant(Ab, Yb, v))
            best = {c: np.inf for c in cases}
            with limit:
                for _ in range(repeat):
                    for c, fn in cases.items():
                        t0 = clock()
                        fn()
                        best[c] = min(best[c], clock() - t0)
            row = {"n": n, "m": m, "l": l, "load": load(), "one_thread": one_thread,
                   "gflops": {c: flops / t / 1e9 for c, t in best.items()}}
            rows.append(row)
            how = "one thread, GFLOP per CPU second" if one_thread else "all threads, wall time"
            print(f"\nA {n} x {m} float32 (C-ordered), l = {l}; {how}; load {row['load']}\n")
            print("| product | GFLOP/s |\n|---|---|")
            for c, r in row["gflops"].items():
                print(f"| {c} | {r:.0f} |")
            sys.stdout.flush()
        del A
    return rows


# -- (b) one SVD in a subprocess ----------------------------------------------------------------

def _timers():
    """Wrap the dense kernels the algorithms call, to split linbtf's time outside the passes."""
    from linbtf.linalg import algorithms, passes
    from linbtf.linalg.backends import providers as bpasses

    spent = {"orthonormalize": 0.0, "small_svd": 0.0}

    def wrap(mod, name, key):
        fn = getattr(mod, name)

        def timed(*a, **kw):
            t0 = time.perf_counter()
            try:
                return fn(*a, **kw)
            finally:
                spent[key] += time.perf_counter() - t0

        setattr(mod, name, timed)

    wrap(algorithms, "orthonormalize", "orthonormalize")
    wrap(algorithms, "gram_orthonormalizer", "orthonormalize")
    wrap(algorithms, "small_svd", "small_svd")
    for cls in (passes.ArrayPasses, bpasses.TorchPasses):
        for meth in ("apply", "qr", "gram"):
            if meth in cls.__dict__:
                wrap(cls, meth, "orthonormalize")
    return spent


def run_one(kind: str, path: str, k: int, opts: dict) -> dict:
    """Inside the subprocess: load, time one factorisation, peak memory and error."""
    if opts.pop("no_torch", False):
        sys.modules["torch"] = None  # what an environment without torch looks like to import
    from svd import _rss_peak_bytes

    from linbtf.linalg import relative_error, truncated_svd

    if kind == "sklearn":
        from sklearn.utils.extmath import randomized_svd
    if kind == "torch.svd_lowrank" or (kind == "linbtf" and opts["backend"] != "numpy" and "torch" not in sys.modules):
        import torch  # before the memory baseline: the import's ~250 MB is not the method's working memory

        torch.set_num_threads(len(os.sched_getaffinity(0)))
    spent = _timers() if kind == "linbtf" else {}
    base = _rss_peak_bytes()
    B = np.load(path)
    out = {}
    t0 = time.perf_counter()
    if kind == "linbtf":
        res = truncated_svd(B, k, method="auto", backend=opts["backend"])
        U, S, V = res
        i = res.info
        out = {"method": i.method, "passes": i.passes, "power_iters": i.power_iters, "reason": i.reason,
               "gemm_seconds": i.gemm_seconds, "gemm_gflops": i.gemm_gflops, **spent}
        Vt = V.T
    elif kind == "sklearn":
        U, S, Vt = randomized_svd(B, k, random_state=0)
    elif kind == "torch.svd_lowrank":
        t = torch.from_numpy(B)
        torch.manual_seed(0)
        Ut, St, Vtt = torch.svd_lowrank(t, q=opts["q"], niter=opts["niter"])
        U, S, Vt = Ut[:, :k].numpy(), St[:k].numpy(), Vtt[:, :k].numpy().T
    else:
        raise ValueError(kind)
    seconds = time.perf_counter() - t0
    peak = _rss_peak_bytes() - base - B.nbytes
    err = relative_error(B, np.asarray(U), np.asarray(S), np.asarray(Vt).T)
    return {"seconds": seconds, "peak_over_input": (peak + B.nbytes) / B.nbytes, "error": err, **out}


def in_subprocess(kind: str, path: Path, k: int, opts: dict, timeout: int) -> dict:
    import svd as svd_bench

    return svd_bench.run_result(f"import backends; print('RESULT', json.dumps(backends.run_one({kind!r}, "
                                f"{str(path)!r}, {k}, {opts!r})))", timeout)


def svd_tables(names, ranks, cache: Path, timeout: int) -> list[dict]:
    import svd as svd_bench

    from linbtf.linalg.kernels import default_oversample

    runs = []
    for name in names:
        path = svd_bench.build_matrix(name, cache)
        shape = np.load(path, mmap_mode="r").shape
        s, norm2 = svd_bench.reference_spectrum(path, max(ranks))
        for k in ranks:
            opt = float(np.sqrt(max(norm2 - np.sum(s[:k] ** 2), 0) / norm2))
            p = default_oversample(k)
            rate = svd_bench.sgemm_rate(min(shape), max(shape), k + p)
            row = {"matrix": name, "shape": shape, "k": k, "optimum": opt, "sgemm_gflops": rate,
                   "load_before": load(), "methods": {}}
            M = row["methods"]
            M["linbtf auto, backend=auto"] = in_subprocess("linbtf", path, k, {"backend": "auto"}, timeout)
            M["linbtf auto, backend=numpy"] = in_subprocess("linbtf", path, k, {"backend": "numpy"}, timeout)
            M["linbtf auto, backend=torch"] = in_subprocess("linbtf", path, k, {"backend": "torch"}, timeout)
            for qt in svd_bench.torch_iterations(M["linbtf auto, backend=auto"]):  # tuned in print_svd
                M[f"torch.svd_lowrank q=k+{p} niter={qt}"] = in_subprocess(
                    "torch.svd_lowrank", path, k, {"q": k + p, "niter": qt}, timeout)
            M["sklearn defaults"] = in_subprocess("sklearn", path, k, {}, timeout)
            M["without torch: linbtf auto, backend=auto"] = in_subprocess(
                "linbtf", path, k, {"backend": "auto", "no_torch": True}, timeout)
            row["load_after"] = load()
            print_svd(row)
            runs.append(row)
    return runs


def print_svd(row: dict) -> None:
    M = row["methods"]
    ref = M["linbtf auto, backend=auto"]
    print(f"\n### {row['matrix']} {row['shape'][0]:,} x {row['shape'][1]:,}, k = {row['k']}\n")
    print(f"Optimum error {row['optimum']:.5g}; SGEMM {row['sgemm_gflops']:.0f} GFLOP/s; load "
          f"{row['load_before']} before, {row['load_after']} after.\n")
    print("| method | time (s) | time / linbtf auto | error / optimum | peak memory / input |")
    print("|---|---|---|---|---|")
    for label, r in M.items():
        if "seconds" not in r:
            print(f"| {label} | {r.get('failed') or 'timeout %s s' % r.get('timeout')} | | | |")
            continue
        ratio = r["seconds"] / ref["seconds"] if "seconds" in ref else float("nan")
        print(f"| {label} | {r['seconds']:.1f} | {ratio:.2f} | {r['error'] / row['optimum']:.4f} | "
              f"{r['peak_over_input']:.2f} |")
    import svd as svd_bench

    svd_bench.print_tuned(M, ref, row["optimum"], "linbtf auto (backend=auto)")
    print()
    for label, r in M.items():
        if "gemm_seconds" in r:
            other = r["seconds"] - r["gemm_seconds"] - r["orthonormalize"] - r["small_svd"]
            print(f"- {label}: {r['method']}, {r['passes']} passes (q = {r['power_iters']}) at "
                  f"{r['gemm_gflops']:.0f} GFLOP/s ({r['gemm_gflops'] / row['sgemm_gflops']:.0%} of SGEMM); "
                  f"time: passes {r['gemm_seconds']:.1f} s, orthonormalisation {r['orthonormalize']:.1f} s, "
                  f"small SVD {r['small_svd']:.1f} s, rest {other:.1f} s. {r['reason']}")
    sys.stdout.flush()


# -- (c) projection, sparse reconstruction, demultiplexing ----------------------------------------

def apply_table(cache: Path, k: int, repeat: int, columns: int | None = None) -> list[dict]:
    """Basis.project, sparse reconstruct and demultiplex at UBO2014 size on each backend, numpy first.

    The data: the cached ubo2014 benchmark matrix B (22,801 x 16,384 log Y,
    from ``benchmarks/svd.py``); a random orthonormal basis of ``k`` vectors
    (Gaussian, orthonormalised by ``gram_qr``); 4,096 measured rows for the
    sparse reconstruction (``pinv`` on the whole basis); for demultiplexing
    the 151 lights of a UBO2014 view multiplexed by a 151 x 151 pattern
    matrix, captured over 151 views x m / 16 texels. Each product in the
    same process, interleaved, the best of ``repeat``; results checked
    against numpy's.
    """
    import svd as svd_bench

    from linbtf.acquisition.multiplex import demux
    from linbtf.acquisition.sparse import solvers
    from linbtf.basis import Basis
    from linbtf.linalg.backends import available, get_backend
    from linbtf.linalg.backends.orth import gram_qr
    from linbtf.sampling import ubo2014

    path = svd_bench.build_matrix("ubo2014", cache)
    B = np.load(path)
    if columns:  # the per-column work is the same: fewer columns, the same rates
        B = np.ascontiguousarray(B[:, :columns])
    n, m = B.shape
    gen = np.random.default_rng(16)
    U = gram_qr(get_backend("numpy"), gen.standard_normal((n, k), dtype=np.float32))[0]
    basis = Basis(U, np.ones(k, np.float32), ubo2014())
    rows = np.sort(gen.choice(n, 4096, replace=False))
    measured = np.ascontiguousarray(B[rows])
    p = 151
    M = (gen.random((p, p)) < 0.5).astype(np.float64) + np.eye(p)
    C = gen.random((p, 151 * m // 16), dtype=np.float32)
    names = [b for b in available() if b != "torch-cuda"] + ["auto"]
    cases = {
        "Basis.project (U^T B)": (2.0 * n * m * k, lambda be: basis.project(B, backend=be)),
        "sparse reconstruct (U X, pinv)": (2.0 * n * m * k, lambda be: solvers.reconstruct(
            U, rows, measured, method="pinv", k=k, backend=be)),
        "demultiplex (W C)": (2.0 * p * p * C.shape[1], lambda be: demux.demultiplex(M, C, backend=be)),
    }
    out = []
    for label, (flops, fn) in cases.items():
        best, ref = {b: np.inf for b in names}, None
        for _ in range(repeat):
            for be in names:
                t0 = time.perf_counter()
                res = fn(be)
                best[be] = min(best[be], time.perf_counter() - t0)
                if ref is None:
                    ref = res
                else:
                    scale = float(np.abs(ref).max())
                    assert np.allclose(res, ref, rtol=1e-3, atol=1e-4 * scale), (label, be)
                del res
        row = {"case": label, "flops": flops, "load": load(), "seconds": best}
        out.append(row)
        print(f"\n{label}: {flops / 1e9:.0f} GFLOP; load {row['load']}\n")
        print("| backend | time (s) | GFLOP/s | time / numpy |\n|---|---|---|---|")
        for be, t in best.items():
            print(f"| {be} | {t:.2f} | {flops / t / 1e9:.0f} | {t / best['numpy']:.2f} |")
        sys.stdout.flush()
        ref = None
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--cache", type=Path, default=Path("/tmp/linbtf-bench"))
    p.add_argument("--matrices", nargs="+", default=["ubo2014", "ubo2003"])
    p.add_argument("--ranks", nargs="+", type=int, default=[128, 512])
    p.add_argument("--repeat", type=int, default=4, help="product timings: best of this many")
    p.add_argument("--timeout", type=int, default=600)
    p.add_argument("--products-only", action="store_true")
    p.add_argument("--one-thread", action="store_true",
                   help="products on one thread, in CPU time (robust to a loaded machine)")
    p.add_argument("--shapes", nargs="+", default=None, metavar="NxMxL",
                   help="product shapes, e.g. 22801x8192x153 (default: issue 16's and the benchmark matrices')")
    p.add_argument("--svd-only", action="store_true")
    p.add_argument("--apply-only", action="store_true",
                   help="only Basis.project, sparse reconstruction and demultiplexing at UBO2014 size")
    p.add_argument("--basis", type=int, default=2048, help="basis vectors of --apply-only (default 2,048)")
    p.add_argument("--columns", type=int, default=None, help="--apply-only: texel columns used (default all)")
    p.add_argument("--json", type=Path, default=HERE / "results" / "backends.json")
    args = p.parse_args()

    from _machine import describe

    machine = describe()
    print("machine:", machine, "load:", load(), flush=True)
    out = {"machine": machine}
    if args.apply_only:
        out["apply"] = apply_table(args.cache, args.basis, args.repeat, args.columns)
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=1))
        return
    if not args.svd_only:
        # Issue 16's 22,801 x 8,192 case and the C-ordered benchmark matrices (the tall ubo2014 one
        # is used as its transpose: its B X is this table's A^T Y), at the sketch widths of k = 128, 512.
        shapes = [(22801, 8192, [153]), (22801, 16384, [153, 614]), (6561, 65536, [153])]
        if args.shapes:
            shapes = [(int(a), int(b), [int(c)]) for a, b, c in (x.split("x") for x in args.shapes)]
        out["products"] = product_table(shapes, args.repeat, one_thread=args.one_thread)
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=1))
    if not args.products_only:
        out["svd"] = svd_tables(args.matrices, args.ranks, args.cache, args.timeout)
        args.json.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
