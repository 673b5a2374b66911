"""Truncated SVD of BTF matrices: linbtf's backends against the peers (issue 3).

One command, everything in one run so that ratios compare like with like:

    .venv/bin/pip install -e '.[bench]'
    .venv/bin/python benchmarks/svd.py --cache /tmp/linbtf-bench

Matrices (log Y of a synthetic leather, float32, cached as .npy in --cache):
``ubo2003`` 6,561 x 65,536 (256 x 256 texels, 1.7 GB) and ``ubo2014``
22,801 x 16,384 (128 x 128 texels, 1.5 GB). Ranks 128 and 512.

Every method runs in a fresh subprocess (so its peak memory is its own):
wall time, peak resident memory relative to the input matrix, and the
relative error against the Eckart-Young optimum, which comes from the exact
float64 Gram spectrum of the same matrix. The machine's SGEMM rate at the
pass shape is measured in the same run. Results: a Markdown table on stdout
and a JSON file (--json).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

MATRICES = {"ubo2003": ("ubo2003", 256), "ubo2014": ("ubo2014", 128),
            # smaller ones, for a loaded machine: same material and sampling, fewer texels
            "ubo2003-64": ("ubo2003", 64), "ubo2014-48": ("ubo2014", 48)}
RANKS = (128, 512)
#: Short sides up to this get an exact reference spectrum (float64 Gram eigensolver).
EXACT_LIMIT = 8192


# -- data ---------------------------------------------------------------------------------------

def build_matrix(name: str, cache: Path) -> Path:
    """Render the synthetic leather once and store its log Y matrix as .npy."""
    path = cache / f"{name}-logY.npy"
    if path.exists():
        return path
    import linbtf
    from linbtf.color import rgb_to_logyuv

    sampling, size = MATRICES[name]
    t0 = time.perf_counter()
    btf = linbtf.synth.material("leather", size, sampling=sampling, rng=2026, progress=True)
    B = np.empty((btf.n, btf.m), dtype=np.float32)
    step = 4096
    for j in range(0, btf.m, step):  # log Y a block at a time: the float64 transform of all of it would not fit
        B[:, j : j + step] = rgb_to_logyuv(btf.data[:, :, j : j + step], axis=0)[0]
    del btf
    cache.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".part.npy")
    np.save(tmp, B)
    os.replace(tmp, path)
    print(f"built {path} {B.shape} in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    return path


def reference_spectrum(path: Path, kmax: int) -> tuple[np.ndarray, float]:
    """Leading singular values (exact, float64 Gram of the short side) and ||B||^2.

    Where the short side exceeds --exact-limit, the eigensolver of that Gram
    matrix would take longer than the whole benchmark; the reference is then
    a converged randomized SVD (q = 8 power iterations, p = 256), whose
    error is an upper bound on the optimum (so ratios against it can only
    flatter the peers, never linbtf).
    """
    out = path.with_suffix(".spectrum.npz")
    if out.exists():
        d = np.load(out)
        return d["s"], float(d["norm2"])
    shape = np.load(path, mmap_mode="r").shape
    if min(shape) > EXACT_LIMIT:
        from linbtf.linalg import frobenius_norm2, truncated_svd

        B = np.load(path)
        t0 = time.perf_counter()
        s = truncated_svd(B, kmax, method="randomized", power_iters=8, oversample=256, rng=123).S
        norm2 = frobenius_norm2(B)
        np.savez(out, s=s.astype(np.float64), norm2=norm2, exact=False)
        print(f"reference (randomized, q=8) of {path.name} in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
        return s.astype(np.float64), norm2
    from linbtf.linalg import ArrayPasses, SvdInfo, top_eigh

    B = np.load(path)
    t0 = time.perf_counter()
    G, norm2 = ArrayPasses(B, SvdInfo("gram")).gram_matrix()   # float64 Gram of the short side
    del B
    w, _ = top_eigh(G, kmax, overwrite=True)
    s = np.sqrt(w)
    np.savez(out, s=s, norm2=norm2)
    print(f"reference spectrum of {path.name} in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    return s, norm2


# -- one method in a subprocess -----------------------------------------------------------------

def _rss_peak_bytes() -> int:
    """This process' resident high-water mark (VmHWM).

    Not ``ru_maxrss``: that survives exec and would report the parent's peak
    (which rendered the matrix) instead of this process' own.
    """
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def _run_method(method: str, path: str, k: int, opts: dict) -> dict:
    """Runs inside the subprocess: load, time one factorisation, measure memory and error."""
    import linbtf  # noqa: F401  (imports before the memory baseline)
    from linbtf.linalg import relative_error, truncated_svd

    peers = {}
    if method.startswith("sklearn"):
        from sklearn.utils.extmath import randomized_svd

        peers["sklearn"] = randomized_svd
    if method.startswith("fbpca"):
        import fbpca

        peers["fbpca"] = fbpca.pca
    if method.startswith("torch"):
        import torch

        torch.set_num_threads(os.cpu_count())
    if method.startswith("dask"):
        import dask
        import dask.array as da

        dask.config.set(scheduler="threads")
    if method == "svds":
        from scipy.sparse.linalg import svds
    base = _rss_peak_bytes()
    B = np.load(path)
    info = {}
    t0 = time.perf_counter()
    if method.startswith("linbtf"):
        U, S, V = res = truncated_svd(B, k, method=opts.get("method", "auto"), rng=0)
        Vt = V.T
        inf = res.info
        info = {"method": inf.method, "passes": inf.passes, "power_iters": inf.power_iters,
                "gemm_gflops": inf.gemm_gflops, "gemm_seconds": inf.gemm_seconds, "reason": inf.reason}
    elif method.startswith("sklearn"):
        U, S, Vt = peers["sklearn"](B, k, random_state=0, **opts)
    elif method.startswith("fbpca"):
        U, S, Vt = peers["fbpca"](B, k, raw=True, **opts)
    elif method.startswith("torch"):
        t = torch.from_numpy(B)
        torch.manual_seed(0)
        Ut, St, Vtt = torch.svd_lowrank(t, q=opts["q"], niter=opts["niter"])
        U, S, Vt = Ut[:, :k].numpy(), St[:k].numpy(), Vtt[:, :k].numpy().T
    elif method.startswith("dask"):
        a = da.from_array(B, chunks=(B.shape[0], max(1, B.shape[1] // 8)) if B.shape[0] <= B.shape[1]
                          else (max(1, B.shape[0] // 8), B.shape[1]))
        u, s, v = da.linalg.svd_compressed(a, k, seed=0, **opts)
        U, S, Vt = dask.compute(u, s, v)
    elif method == "svds":
        U, S, Vt = svds(B, k=k, random_state=0)
        order = np.argsort(S)[::-1]
        U, S, Vt = U[:, order], S[order], Vt[order]
    elif method == "numpy-full":
        U, S, Vt = np.linalg.svd(B, full_matrices=False)
        U, S, Vt = U[:, :k], S[:k], Vt[:k]
    else:
        raise ValueError(method)
    seconds = time.perf_counter() - t0
    peak = _rss_peak_bytes() - base
    err = relative_error(B, np.asarray(U), np.asarray(S), np.asarray(Vt).T)
    return {"seconds": seconds, "peak_over_input": peak / B.nbytes, "error": err, **info}


def run_in_subprocess(method, path, k, opts, timeout) -> dict:
    return run_result(f"import svd; print('RESULT', json.dumps(svd._run_method({method!r}, {str(path)!r}, "
                      f"{k}, {opts!r})))", timeout)


def run_result(code: str, timeout: int) -> dict:
    """Run ``code`` in a fresh Python (benchmarks/ importable); the JSON after its ``RESULT`` line.

    A fresh process per measurement keeps peak-memory figures and BLAS state independent.
    """
    code = f"import sys, json; sys.path.insert(0, {str(HERE)!r}); " + code
    try:
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"timeout": timeout}
    for line in proc.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    return {"failed": proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else f"exit {proc.returncode}"}


def sgemm_rate(n: int, m: int, l: int, repeat: int = 3) -> float:
    """Best GFLOP/s of an (n x m) @ (m x l) float32 product: the pass of a randomized SVD."""
    rng = np.random.default_rng(0)
    A = rng.standard_normal((n, m), dtype=np.float32)
    X = rng.standard_normal((m, l), dtype=np.float32)
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        A @ X
        best = min(best, time.perf_counter() - t0)
    return 2.0 * n * m * l / best / 1e9


# -- driver --------------------------------------------------------------------------------------

def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--cache", type=Path, default=Path("/tmp/linbtf-bench"))
    p.add_argument("--matrices", nargs="+", default=["ubo2003", "ubo2014"])
    p.add_argument("--ranks", nargs="+", type=int, default=list(RANKS))
    p.add_argument("--timeout", type=int, default=420, help="seconds per method run")
    p.add_argument("--json", type=Path, default=HERE / "results" / "svd.json")
    p.add_argument("--methods", nargs="+", help="run only the methods whose label starts with one of these "
                   "(default all; 'linbtf auto' always runs)")
    args = p.parse_args()

    from _machine import describe

    machine = describe()
    print("machine:", machine, flush=True)
    results = {"machine": machine, "runs": []}
    from linbtf.linalg.kernels import default_oversample as _default_oversample

    for name in args.matrices:
        path = build_matrix(name, args.cache)
        shape = np.load(path, mmap_mode="r").shape
        s, norm2 = reference_spectrum(path, max(args.ranks))
        for k in args.ranks:
            opt = float(np.sqrt(max(norm2 - np.sum(s[:k] ** 2), 0) / norm2))
            p_ = _default_oversample(k)
            rate = sgemm_rate(min(shape), max(shape), k + p_)
            print(f"\n{name} {shape} k={k}: optimum error {opt:.6g}, SGEMM {rate:.0f} GFLOP/s "
                  f"at ({min(shape)} x {max(shape)}) @ ({max(shape)} x {k + p_})", flush=True)
            row = {"matrix": name, "shape": shape, "k": k, "optimum": opt, "sgemm_gflops": rate, "methods": {}}
            auto = run_in_subprocess("linbtf-auto", path, k, {}, args.timeout)
            row["methods"]["linbtf auto"] = auto
            # The peers run whole power iterations: where linbtf stopped after a half one (an odd
            # number of passes), they run the next whole number (at least linbtf's passes), and torch
            # also the one below, so that it can be tuned to equal error either way.
            q_auto = auto.get("power_iters", 2)
            # The peers' power iterations count passes of width k + p: the same passes as linbtf's where
            # it ran the randomized method; against the Krylov method (whose blocks are narrower) q = 2,
            # their usual choice, and torch from 1 to 4 iterations to find its equal error.
            q = math.ceil(q_auto) if auto.get("method") == "randomized" else 2
            torch_q = torch_iterations(auto)
            plan = [
                ("linbtf randomized", "linbtf-randomized", {"method": "randomized"}),
                ("linbtf gram", "linbtf-gram", {"method": "gram"}),
                ("sklearn defaults", "sklearn", {}),
                (f"sklearn q={q} p={p_}", "sklearn", {"n_iter": q, "n_oversamples": p_}),
                ("fbpca defaults", "fbpca", {}),
                (f"fbpca n_iter={q} l=k+{p_}", "fbpca", {"n_iter": q, "l": k + p_}),
                *[(f"torch.svd_lowrank q=k+{p_} niter={qt}", "torch", {"q": k + p_, "niter": qt})
                  for qt in torch_q],
                (f"dask svd_compressed n_power_iter={q}", "dask",
                 {"n_power_iter": q, "n_oversamples": p_, "compute": False}),
            ]
            # ARPACK and the full SVD cost minutes: run them once, at the smaller rank (the full SVD's
            # time does not depend on k; its error at k = 512 is the optimum by construction).
            if k == 128:
                plan.append(("scipy svds (ARPACK)", "svds", {}))
                if name == "ubo2003":
                    plan.append(("numpy full SVD", "numpy-full", {"timeout": 180}))
            for label, method, opts in plan:
                if args.methods and not any(label.startswith(m) for m in args.methods):
                    continue
                limit = opts.pop("timeout", args.timeout)
                row["methods"][label] = run_in_subprocess(method, path, k, opts, limit)
            _print_table(row)
            results["runs"].append(row)
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps(results, indent=1))


def _print_table(row: dict) -> None:
    auto = row["methods"]["linbtf auto"]
    print("| method | time (s) | time / linbtf auto | error / optimum | peak memory / input |")
    print("|---|---|---|---|---|")
    for label, r in row["methods"].items():
        if "seconds" not in r:
            print(f"| {label} | {'timeout ' + str(r['timeout']) + ' s' if 'timeout' in r else r.get('failed')} "
                  f"| | | |")
            continue
        ratio = r["seconds"] / auto["seconds"] if "seconds" in auto else float("nan")
        print(f"| {label} | {r['seconds']:.1f} | {ratio:.2f} | {r['error'] / row['optimum']:.4f} | "
              f"{r['peak_over_input']:.2f} |")
    print_tuned(row["methods"], auto, row["optimum"], "linbtf auto")
    if "gemm_gflops" in auto:
        print(f"\nlinbtf auto: {auto['method']}, {auto['passes']} passes (q={auto['power_iters']}), "
              f"passes at {auto['gemm_gflops']:.0f} GFLOP/s = {auto['gemm_gflops'] / row['sgemm_gflops']:.0%} "
              f"of SGEMM; GEMM share of wall time {auto['gemm_seconds'] / auto['seconds']:.0%}", flush=True)


def torch_iterations(auto: dict) -> list:
    """torch.svd_lowrank's niter values to run beside a linbtf result, so that it can be tuned to its error.

    Whole iterations around linbtf's where it ran the randomized method (both neighbours of a half
    one); 1 to 4 against the Krylov method, whose passes are narrower and not comparable one for one.
    """
    q = auto.get("power_iters", 2)
    return sorted({math.floor(q), math.ceil(q)}) if auto.get("method") == "randomized" else [1, 2, 3, 4]


def print_tuned(methods: dict, auto: dict, optimum: float, name: str) -> None:
    """torch.svd_lowrank tuned to linbtf's error, and to the 1.01x target: its fastest run that meets each."""
    torch_runs = [(label, r) for label, r in methods.items() if label.startswith("torch.svd_lowrank") and "error" in r]
    if not torch_runs or "error" not in auto:
        return
    for what, bound in ((f"{name}'s error", auto["error"] * (1 + 1e-4)), ("1.01x the optimum", 1.01 * optimum)):
        ok = [(label, r) for label, r in torch_runs if r["error"] <= bound]
        if ok:
            label, best = min(ok, key=lambda lr: lr[1]["seconds"])
            print(f"\ntorch.svd_lowrank tuned to {what}: {best['seconds']:.1f} s ({label.split()[-1]}); "
                  f"{name} is {best['seconds'] / auto['seconds']:.2f}x faster", end="")
        else:
            print(f"\ntorch.svd_lowrank tuned to {what}: no run met it", end="")
    print()


if __name__ == "__main__":
    main()
