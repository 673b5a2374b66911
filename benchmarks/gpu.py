"""The GPU check of issue 16, one short script: SGEMM, the benchmark matrices, a full UBO2014 material.

    .venv/bin/pip install -e '.[bench]'   # with a CUDA build of torch==2.13.0 on the GPU machine
    .venv/bin/python benchmarks/gpu.py [--full-size 400] [--skip-full]

On the CUDA device torch sees (``--device``, default ``cuda``):

1. the device's SGEMM rate at the pass shapes (float32; TF32 off, as linbtf
   runs it);
2. on the matrices of ``benchmarks/svd.py`` (log Y of the synthetic leather,
   ubo2014 22,801 x 16,384 and ubo2003 6,561 x 65,536), rendered here with
   every core, at k = 128 and 512: linbtf ``truncated_svd(...,
   backend="torch-cuda")`` against ``torch.svd_lowrank`` with linbtf's sketch
   width and power iterations and against ``torch.linalg.svd`` (the exact
   SVD, whose singular values also give the optimum), all on the same GPU,
   each timed from host memory to host memory;
3. a full UBO2014 material (``--full-size`` x ``--full-size`` texels, 3
   channels, 14.6 GB float32 per channel at 400) rendered into host memory
   and fitted at rank 512 channel by channel with
   ``backend="torch-cuda"`` (target: under a minute in all).

4. with ``--render`` (or ``--render-only``), the Mitsuba table of
   ``benchmarks/render.py`` in ``cuda_ad_rgb``: the linbtf BSDF's Dr.Jit
   kernel (raw BTF, rank 32 and 128, nearest) and the kNN baseline against
   ``roughconductor``, all on the same GPU in one run.

Results: Markdown on stdout, JSON in --json. ``--device cpu`` runs the same
script with torch on the CPU, for checking the script itself on small sizes
(``--sizes 16 32 --full-size 32``).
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


def cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def render_logyuv(kind: str, size: int, sampling: str, seed: int, channels=(0,)) -> list[np.ndarray]:
    """The material's channels of the UBO2014 colour model (log Y, U/Y, V/Y) in host memory, every core."""
    import linbtf
    from linbtf.color import rgb_to_logyuv
    from linbtf.synth import make_surface, render_blocks

    s = linbtf.sampling.preset(sampling)
    surface = make_surface(kind, (size, size), np.random.default_rng(seed))
    out = [np.empty((s.n, size * size), np.float32) for _ in channels]
    for a, block in render_blocks(surface, s, 2048, workers=cores()):
        c = rgb_to_logyuv(block, axis=0)
        for o, ch in zip(out, channels):
            o[:, a:a + block.shape[2]] = c[ch]
    return out


def sgemm(torch, device, n: int, m: int, l: int, repeat: int = 5) -> float:
    A = torch.randn(n, m, device=device)
    X = torch.randn(m, l, device=device)
    best = np.inf
    for _ in range(repeat):
        sync(torch, device)
        t0 = time.perf_counter()
        A @ X
        sync(torch, device)
        best = min(best, time.perf_counter() - t0)
    del A, X
    return 2.0 * n * m * l / best / 1e9


def sync(torch, device):
    if str(device).startswith("cuda"):
        torch.cuda.synchronize()


def error(B: np.ndarray, S, norm2: float, k: int) -> float:
    """Relative error of a rank-k model whose singular values are S (exact when U, V are orthonormal)."""
    return float(np.sqrt(max(norm2 - float(np.sum(np.asarray(S[:k], np.float64) ** 2)), 0.0) / norm2))


def run_matrix(torch, device, backend: str, B: np.ndarray, ks) -> list[dict]:
    from linbtf.linalg import frobenius_norm2, relative_error, truncated_svd
    from linbtf.linalg.kernels import default_oversample

    rows = []
    norm2 = frobenius_norm2(B)
    t0 = time.perf_counter()
    Bt = torch.from_numpy(B).to(device)
    s_exact = torch.linalg.svdvals(Bt).cpu().numpy()
    sync(torch, device)
    exact_s = time.perf_counter() - t0
    del Bt
    for k in ks:
        p = default_oversample(k)
        row = {"shape": B.shape, "k": k, "optimum": error(B, s_exact, norm2, k),
               "sgemm_gflops": sgemm(torch, device, min(B.shape), max(B.shape), k + p), "methods": {}}
        t0 = time.perf_counter()
        res = truncated_svd(B, k, method="randomized", backend=backend)
        row["methods"]["linbtf randomized, backend=" + backend] = {
            "seconds": time.perf_counter() - t0, "error": relative_error(B, res.U, res.S, res.V),
            "passes": res.info.passes, "power_iters": res.info.power_iters, "gemm_gflops": res.info.gemm_gflops}
        q = res.info.power_iters
        t0 = time.perf_counter()
        Bt = torch.from_numpy(B).to(device)
        torch.manual_seed(0)
        U, S, V = torch.svd_lowrank(Bt, q=k + p, niter=q)
        U, S, V = U[:, :k].cpu().numpy(), S[:k].cpu().numpy(), V[:, :k].cpu().numpy()
        row["methods"][f"torch.svd_lowrank q=k+{p} niter={q}"] = {
            "seconds": time.perf_counter() - t0, "error": relative_error(B, U, S, V)}
        del Bt
        t0 = time.perf_counter()
        Bt = torch.from_numpy(B).to(device)
        U, S, Vh = torch.linalg.svd(Bt, full_matrices=False)
        U, S, V = U[:, :k].cpu().numpy(), S[:k].cpu().numpy(), Vh[:k].T.cpu().numpy()
        row["methods"]["torch.linalg.svd (exact)"] = {"seconds": time.perf_counter() - t0,
                                                      "error": relative_error(B, U, S, V)}
        del Bt, U, S, V, Vh
        row["svdvals_seconds"] = exact_s
        rows.append(row)
        print_row(row)
    return rows


def print_row(row):
    print(f"\n#### {row['shape'][0]:,} x {row['shape'][1]:,}, k = {row['k']}: optimum {row['optimum']:.5g}, "
          f"SGEMM {row['sgemm_gflops']:.0f} GFLOP/s\n")
    print("| method | time (s) | time / linbtf | error / optimum |\n|---|---|---|---|")
    ref = next(iter(row["methods"].values()))["seconds"]
    for label, r in row["methods"].items():
        print(f"| {label} | {r['seconds']:.2f} | {r['seconds'] / ref:.2f} | {r['error'] / row['optimum']:.4f} |")
    sys.stdout.flush()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default="cuda")
    p.add_argument("--ranks", nargs="+", type=int, default=[128, 512])
    p.add_argument("--sizes", nargs=2, type=int, default=[128, 256], metavar=("UBO2014", "UBO2003"),
                   help="texels per side of the two benchmark matrices (default 128 256, as benchmarks/svd.py)")
    p.add_argument("--full-size", type=int, default=400)
    p.add_argument("--full-rank", type=int, default=512)
    p.add_argument("--skip-full", action="store_true")
    p.add_argument("--json", type=Path, default=HERE / "results" / "gpu.json")
    p.add_argument("--render", action="store_true", help="also time the Mitsuba plugin in cuda_ad_rgb")
    p.add_argument("--render-only", action="store_true", help="only the Mitsuba table (no torch needed)")
    p.add_argument("--render-args", default="", help="extra arguments of benchmarks/render.py, e.g. '--spp 64'")
    args = p.parse_args()
    if args.render_only:
        print(render_table(args.render_args))
        return

    import torch

    from _machine import describe

    backend = "torch-cuda" if args.device.startswith("cuda") else "torch"
    if backend == "torch-cuda" and not torch.cuda.is_available():
        sys.exit(f"gpu.py: torch {torch.__version__} sees no CUDA device (use --device cpu to check the script)")
    out = {"machine": describe(), "torch": torch.__version__, "device": args.device,
           "gpu": torch.cuda.get_device_name() if backend == "torch-cuda" else "cpu", "matrices": []}
    print("machine:", out["machine"], "device:", out["gpu"], flush=True)
    for sampling, size in (("ubo2014", args.sizes[0]), ("ubo2003", args.sizes[1])):
        t0 = time.perf_counter()
        (B,) = render_logyuv("leather", size, sampling, 2026)
        print(f"\n### {sampling} {size} x {size} rendered in {time.perf_counter() - t0:.0f} s", flush=True)
        out["matrices"].append({"sampling": sampling, "size": size,
                                "rows": run_matrix(torch, args.device, backend, B, args.ranks)})
        del B
    if not args.skip_full:
        from linbtf.linalg import truncated_svd

        t0 = time.perf_counter()
        chans = render_logyuv("leather", args.full_size, "ubo2014", 2026, channels=(0, 1, 2))
        render_s = time.perf_counter() - t0
        fits = {}
        t_fit = time.perf_counter()
        for name, B in zip(("logY", "U/Y", "V/Y"), chans):
            t0 = time.perf_counter()
            res = truncated_svd(B, args.full_rank, method="randomized", backend=backend)
            fits[name] = {"seconds": time.perf_counter() - t0, "passes": res.info.passes,
                          "error_estimate": res.info.error_estimate, "gemm_gflops": res.info.gemm_gflops}
            del res
        out["full"] = {"size": args.full_size, "rank": args.full_rank, "render_seconds": render_s,
                       "fit_seconds": time.perf_counter() - t_fit, "channels": fits}
        print(f"\n### Full UBO2014 {args.full_size} x {args.full_size}, rank {args.full_rank}, from host memory\n")
        print(f"render (CPU, {cores()} cores) {render_s:.0f} s; fit {out['full']['fit_seconds']:.1f} s\n")
        print("| channel | time (s) | passes | GEMM GFLOP/s | error estimate |\n|---|---|---|---|---|")
        for name, f in fits.items():
            print(f"| {name} | {f['seconds']:.1f} | {f['passes']} | {f['gemm_gflops']:.0f} | {f['error_estimate']:.5g} |")
    if args.render:
        out["render"] = render_table(args.render_args)
        print("\n### Mitsuba 3, cuda_ad_rgb\n\n" + out["render"])
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(out, indent=1, default=float))


def render_table(extra: str = "") -> str:
    """benchmarks/render.py's table in cuda_ad_rgb (a fresh process: one Mitsuba variant per process)."""
    import shlex
    import subprocess

    cmd = [sys.executable, str(HERE / "render.py"), "--variant", "cuda_ad_rgb", *shlex.split(extra)]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode:
        return f"render.py failed ({res.returncode}): {res.stderr.strip().splitlines()[-1:]}"
    return res.stdout


if __name__ == "__main__":
    main()
