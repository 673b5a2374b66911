"""A full UBO2014 material (issue 16): rendered straight into a store, fitted out of core under a cap.

    nice .venv/bin/python benchmarks/ubo2014_full.py --dir /tmp/linbtf-full            # the full size
    nice .venv/bin/python benchmarks/ubo2014_full.py --dir /tmp/linbtf-full --size 128 # a scaled run

1. **Render**: a synthetic ``--kind`` material of ``--size`` x ``--size``
   texels on the ``ubo2014`` sampling (22,801 angle pairs), written block by
   block into a store in the colour model linbtf fits (log Y, U/Y, V/Y:
   :func:`linbtf.synth.material_to_store`), never whole in memory. At 400 x
   400 that is 3 x 14.6 GB: about 44 GB of disk.
2. **Fit**: every channel at rank ``--rank``, out of core, in a child
   process under a memory cap of ``--cap`` (a cgroup where this process may
   create one, else RLIMIT_AS; see benchmarks/scale.py), page cache dropped
   first. Reported: wall time per channel, passes, read throughput against
   the disk's sequential rate measured on the same files, and the GEMM rate
   of the passes against SGEMM at the block shape, measured in the same run.
3. **Error**: on a sample of ``--sample`` columns of each checked channel
   (all of them when the material has no more), the fitted basis' error
   ``||C - U U^T C|| / ||C||`` against a converged truncated SVD of the
   sample itself (q = 8 power iterations, p = 256). Where the sample is the
   whole matrix this is the ratio to the optimum; on a strict sample it is
   an upper bound on it (the sample's own optimum fits the sample better
   than any basis of the whole matrix can).

Results: a Markdown summary on stdout and JSON in ``--dir``/result.json;
the projection of each measured rate to the full size is printed for a
scaled run.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

FULL_SIZE = 400

CHILD = r"""
import json, logging, resource, sys, time
import numpy as np
from linbtf.scale.database import fit_store
path, rank, memory, out_dir, backend = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4], sys.argv[5]
# Every pass and every channel is written as it ends (progress.log, progress.jsonl): a killed run still tells.
logging.basicConfig(filename=f"{out_dir}/progress.log", level=logging.INFO, format="%(asctime)s %(message)s")
t0 = time.perf_counter()
out = {"channels": {}}
from linbtf.io.store import BtfStore
for ch in BtfStore(path).channels:
    model = fit_store(path, rank, channels=[ch], color_model=None, memory=memory, progress=False, backend=backend)
    i = model.infos[ch]
    np.save(f"{out_dir}/U-{ch.replace('/', '_')}.npy", model[ch].U)
    out["channels"][ch] = dict(method=i.method, passes=i.passes, power_iters=i.power_iters,
                               block_columns=i.block_columns, bytes_read=i.bytes_read,
                               pass_seconds=i.pass_seconds, read_seconds=i.read_seconds,
                               read_throughput=i.read_throughput, gemm_seconds=i.gemm_seconds,
                               gemm_flops=i.gemm_flops, error=i.error_estimate, seconds=i.seconds,
                               reason=i.reason, wall_so_far=time.perf_counter() - t0)
    with open(f"{out_dir}/progress.jsonl", "a") as fh:
        fh.write(json.dumps({ch: out["channels"][ch]}) + "\n")
out["seconds"] = time.perf_counter() - t0
out["peak_rss"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
print("RESULT", json.dumps(out))
"""

def render(path: Path, size: int, kind: str, seed: int) -> dict:
    import linbtf
    from linbtf.io.store import BtfStore, is_store

    if is_store(path) and BtfStore(path).shape == (size, size):
        return {"seconds": None, "reused": True}
    if path.exists():
        shutil.rmtree(path)
    t0 = time.perf_counter()
    linbtf.synth.material_to_store(path, kind, size, sampling="ubo2014", rng=seed, color_model="ubo2014", progress=True)
    seconds = time.perf_counter() - t0
    st = BtfStore(path)
    return {"seconds": seconds, "bytes": st.nbytes, "rate": st.nbytes / seconds, "reused": False}


def check_error(store_path: Path, out_dir: Path, channels, sample: int, rank: int) -> dict:
    """The fitted basis' error on a column sample against a converged SVD of the sample."""
    from linbtf.io.store import BtfStore
    from linbtf.linalg import frobenius_norm2, truncated_svd

    st = BtfStore(store_path)
    gen = np.random.default_rng(7)
    cols = np.arange(st.m) if sample >= st.m else np.sort(gen.choice(st.m, sample, replace=False))
    out = {}
    for ch in channels:
        C = np.empty((st.n, cols.size), np.float32)
        # Contiguous runs of the sorted sample, read a block at a time.
        for a in range(0, cols.size, 2048):
            idx = cols[a:a + 2048]
            blk = st.columns(ch, int(idx[0]), int(idx[-1]) + 1)
            C[:, a:a + idx.size] = blk[:, idx - idx[0]]
        U = np.load(out_dir / f"U-{ch.replace('/', '_')}.npy")
        norm2 = frobenius_norm2(C)
        X = U.T.astype(np.float64) @ C.astype(np.float64)
        fitted = float(np.sqrt(max(norm2 - float(np.sum(X ** 2)), 0.0) / norm2))
        t0 = time.perf_counter()
        ref = truncated_svd(C, rank, method="randomized", power_iters=8, oversample=256)
        best = float(np.sqrt(max(norm2 - float(np.sum(np.asarray(ref.S, np.float64) ** 2)), 0.0) / norm2))
        out[ch] = {"columns": int(cols.size), "whole": bool(cols.size == st.m), "fitted_error": fitted,
                   "reference_error": best, "ratio": fitted / best, "reference_seconds": time.perf_counter() - t0}
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dir", type=Path, default=Path("/tmp/linbtf-full"))
    p.add_argument("--size", type=int, default=FULL_SIZE, help="texels per side (default 400)")
    p.add_argument("--kind", default="leather")
    p.add_argument("--seed", type=int, default=2026)
    p.add_argument("--rank", type=int, default=512)
    p.add_argument("--cap", default="12G", help="memory cap of the fit (default 12G)")
    p.add_argument("--sample", type=int, default=16384, help="columns of the error check (default 16,384)")
    p.add_argument("--check", nargs="*", default=["logY"], help="channels whose error is checked (default logY)")
    p.add_argument("--keep", action="store_true", help="keep the store afterwards")
    p.add_argument("--backend", default="numpy", help="array backend of the fit's block products (default numpy)")
    p.add_argument("--render-only", action="store_true", help="render the store (kept) and stop")
    args = p.parse_args()

    from _machine import describe
    from scale import Cap, disk_rate, drop_cache
    from svd import sgemm_rate

    from linbtf.scale.source import parse_bytes

    args.dir.mkdir(parents=True, exist_ok=True)
    store = args.dir / f"{args.kind}-{args.size}.zarr"
    n, m = 22801, args.size * args.size
    need = 3 * 4 * n * m
    free = shutil.disk_usage(args.dir).free
    if not store.exists() and need * 1.05 > free:
        sys.exit(f"ubo2014_full: the store needs {need / 1e9:.1f} GB and {args.dir} has {free / 1e9:.1f} GB free")
    machine = describe()
    result = {"machine": machine, "size": args.size, "rank": args.rank, "cap": args.cap,
              "load_before": os.getloadavg()}
    print("machine:", machine, "load:", os.getloadavg(), flush=True)

    result["render"] = render(store, args.size, args.kind, args.seed)
    print(f"render: {result['render']}", flush=True)
    if args.render_only:
        return

    cap_bytes = parse_bytes(args.cap)
    budget = int(cap_bytes * 0.8)  # the fit plans within 80 % of the cap: the interpreter and libraries need the rest
    cap = Cap(f"full-{os.getpid()}", cap_bytes)
    try:
        drop_cache(store)
        for f in ("progress.log", "progress.jsonl"):
            (args.dir / f).unlink(missing_ok=True)
        print(f"fit: started {time.strftime('%H:%M:%S')}; per pass in {args.dir / 'progress.log'}", flush=True)
        proc = subprocess.run([sys.executable, "-c", CHILD, str(store), str(args.rank), str(budget), str(args.dir),
                               args.backend],
                              capture_output=True, text=True, preexec_fn=cap.preexec,
                              env=dict(os.environ, MALLOC_ARENA_MAX="2"))
        peak = cap.peak()
    finally:
        cap.close()
    fit = next((json.loads(x[7:]) for x in proc.stdout.splitlines() if x.startswith("RESULT ")), None)
    if fit is None:
        sys.exit(f"fit failed (exit {proc.returncode}): {proc.stderr.strip().splitlines()[-3:]}")
    fit["cap_kind"], fit["cap_peak"] = cap.kind, peak
    result["fit"] = fit
    (args.dir / "result.json").write_text(json.dumps(result, indent=1))  # kept should the check be cut short
    print(f"fit: {json.dumps(fit)}", flush=True)
    disk = disk_rate(store, min(need, 8 << 30))
    result["disk"] = disk
    first = next(iter(fit["channels"].values()))
    l = args.rank + max(20, args.rank // 5)
    result["sgemm_gflops"] = sgemm_rate(n, first["block_columns"], l)
    result["error"] = check_error(store, args.dir, args.check, args.sample, args.rank)
    result["load_after"] = os.getloadavg()
    (args.dir / "result.json").write_text(json.dumps(result, indent=1))
    report(result, n, m)
    if not args.keep:
        shutil.rmtree(store)


def report(r: dict, n: int, m: int) -> None:
    fit, disk = r["fit"], r["disk"]
    rend = r["render"]
    print(f"\n### UBO2014 {r['size']} x {r['size']} texels ({n:,} x {m:,} per channel), rank {r['rank']}, "
          f"cap {r['cap']}\n")
    print(f"Load {r['load_before'][0]:.1f} before, {r['load_after'][0]:.1f} after. Render: "
          + ("reused" if rend.get("reused") else f"{rend['seconds']:.0f} s ({rend['rate'] / 1e6:.0f} MB/s of store)")
          + f". Fit: {fit['seconds']:.0f} s wall for all channels; peak {(fit['cap_peak'] or fit['peak_rss']) / 2**30:.1f}"
          f" GiB ({fit['cap_kind']}). Disk {disk['rate'] / 1e6:.0f} MB/s sequential, SGEMM at the block shape, (n x w) @ (w x l), "
          f"{r['sgemm_gflops']:.0f} GFLOP/s.\n")
    print("| channel | time (s) | passes | read MB/s | % of disk | GEMM GFLOP/s | % of SGEMM | error estimate |")
    print("|---|---|---|---|---|---|---|---|")
    for ch, c in fit["channels"].items():
        gf = c["gemm_flops"] / c["gemm_seconds"] / 1e9 if c.get("gemm_seconds") else float("nan")
        print(f"| {ch} | {c['seconds']:.0f} | {c['passes']} | {c['read_throughput'] / 1e6:.0f} | "
              f"{c['read_throughput'] / disk['rate']:.0%} | {gf:.0f} | {gf / r['sgemm_gflops']:.0%} | {c['error']:.5g} |")
    print("\n| channel | checked columns | fitted error | converged reference | ratio |\n|---|---|---|---|---|")
    for ch, e in r["error"].items():
        print(f"| {ch} | {e['columns']:,}{' (all)' if e['whole'] else ''} | {e['fitted_error']:.6g} | "
              f"{e['reference_error']:.6g} | {e['ratio']:.4f} |")
    if r["size"] != FULL_SIZE:
        scale = FULL_SIZE ** 2 / m
        total_passes = sum(c["passes"] for c in fit["channels"].values())
        bytes_full = 4.0 * n * FULL_SIZE ** 2
        gf = sum(c["gemm_flops"] for c in fit["channels"].values()) / max(
            sum(c["gemm_seconds"] for c in fit["channels"].values()), 1e-9)
        flops_full = sum(c["gemm_flops"] for c in fit["channels"].values()) * scale
        io_s = total_passes * bytes_full / disk["rate"]
        print(f"\nProjection to {FULL_SIZE} x {FULL_SIZE} ({scale:.1f}x the columns, the same passes): "
              f"render {rend['seconds'] * scale / 60 if rend.get('seconds') else float('nan'):.1f} min; "
              f"fit >= max(reading {total_passes} x {bytes_full / 1e9:.1f} GB at {disk['rate'] / 1e6:.0f} MB/s = "
              f"{io_s / 60:.1f} min, GEMM {flops_full / 1e12:.0f} TFLOP at {gf / 1e9:.0f} GFLOP/s = "
              f"{flops_full / gf / 60:.1f} min); measured here {fit['seconds'] * scale / 60:.1f} min scaled linearly.")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
