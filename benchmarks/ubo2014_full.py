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
4. **Error on every column** (``--reference``, default the logY channel):
   the channel fitted again under the same cap to convergence (randomized,
   q = ``--reference-iters`` 8, p = ``--reference-oversample`` 256: an upper
   bound on the optimum, its history showing the last iteration's change),
   then both bases' errors on all columns in one streaming pass; their ratio
   is the fit's error over the optimum's to within the reference's own
   (converged) excess. ``--checks-only`` reruns 3 and 4 on a kept store.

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
from linbtf.scale.outofcore import svd
job = json.loads(sys.argv[1])
out_dir = job["out_dir"]
# Every pass and every channel is written as it ends (progress.log, progress.jsonl): a killed run still tells.
logging.basicConfig(filename=f"{out_dir}/{job['prefix']}progress.log", level=logging.INFO,
                    format="%(asctime)s %(message)s")
t0 = time.perf_counter()
out = {"channels": {}}
from linbtf.io.store import BtfStore
joint = None
if job["method"] == "one-pass":  # every channel from one read of each block
    joint = fit_store(job["path"], job["rank"], channels=job["channels"], color_model=None, memory=job["memory"],
                      method="one-pass", progress=False, backend=job["backend"])
for ch in job["channels"] or BtfStore(job["path"]).channels:
    if joint is not None:
        U, i = joint[ch].U, joint.infos[ch]
    elif job["power_iters"] == "auto":  # the fit a user runs
        model = fit_store(job["path"], job["rank"], channels=[ch], color_model=None, memory=job["memory"],
                          method=job["method"], progress=False, backend=job["backend"])
        U, i = model[ch].U, model.infos[ch]
    else:  # the converged reference
        res = svd(job["path"], job["rank"], method="randomized", channel=ch, memory=job["memory"],
                  power_iters=job["power_iters"], oversample=job["oversample"], factors="US", progress=False,
                  backend=job["backend"])
        U, i = res.U, res.info
    np.save(f"{out_dir}/{job['prefix']}U-{ch.replace('/', '_')}.npy", U)
    out["channels"][ch] = dict(method=i.method, passes=i.passes, power_iters=i.power_iters,
                               block_columns=i.block_columns, bytes_read=i.bytes_read,
                               pass_seconds=i.pass_seconds, read_seconds=i.read_seconds,
                               read_throughput=i.read_throughput, gemm_seconds=i.gemm_seconds,
                               gemm_flops=i.gemm_flops, error=i.error_estimate, history=list(i.history),
                               seconds=i.seconds, reason=i.reason, wall_so_far=time.perf_counter() - t0,
                               read_shared_by=getattr(i, "read_shared_by", 1))
    with open(f"{out_dir}/{job['prefix']}progress.jsonl", "a") as fh:
        fh.write(json.dumps({ch: out["channels"][ch]}) + "\n")
out["seconds"] = time.perf_counter() - t0
out["peak_rss"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
print("RESULT", json.dumps(out))
"""


def capped_fit(store: Path, out_dir: Path, cap_bytes: int, *, rank: int, backend: str, channels=None,
               power_iters="auto", oversample=None, prefix: str = "", method: str = "auto") -> dict:
    """One fit (or the converged reference) in a child process under the memory cap, page cache dropped."""
    from scale import Cap, drop_cache

    budget = int(cap_bytes * 0.8)  # the fit plans within 80 % of the cap: the interpreter and libraries need the rest
    job = dict(path=str(store), rank=rank, memory=budget, out_dir=str(out_dir), backend=backend,
               channels=channels, power_iters=power_iters, oversample=oversample, prefix=prefix, method=method)
    cap = Cap(f"full-{prefix}{os.getpid()}", cap_bytes)
    try:
        drop_cache(store)
        for f in ("progress.log", "progress.jsonl"):
            (out_dir / f"{prefix}{f}").unlink(missing_ok=True)
        print(f"{prefix or 'fit'}: started {time.strftime('%H:%M:%S')}; per pass in "
              f"{out_dir / (prefix + 'progress.log')}", flush=True)
        proc = subprocess.run([sys.executable, "-c", CHILD, json.dumps(job)], capture_output=True, text=True,
                              preexec_fn=cap.preexec, env=dict(os.environ, MALLOC_ARENA_MAX="2"))
        peak = cap.peak()
    finally:
        cap.close()
    fit = next((json.loads(x[7:]) for x in proc.stdout.splitlines() if x.startswith("RESULT ")), None)
    if fit is None:
        sys.exit(f"{prefix or 'fit'} failed (exit {proc.returncode}): {proc.stderr.strip().splitlines()[-3:]}")
    fit["cap_kind"], fit["cap_peak"] = cap.kind, peak
    return fit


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


def whole_error(store_path: Path, out_dir: Path, channels, rank: int, reference: dict) -> dict:
    """Both bases' error on every column, in one streaming pass: the fit against the converged reference.

    ``||C - U U^T C||^2 = ||C||^2 - ||U^T C||^2`` (U orthonormal) with the
    products in float32 and every sum in float64; the fitted and the reference
    basis are applied together, ``[U_fit, U_ref]^T C``, block by block.
    """
    from linbtf.io.store import BtfStore

    st = BtfStore(store_path)
    out = {}
    for ch in channels:
        name = ch.replace('/', '_')
        Uf, Ur = np.load(out_dir / f"U-{name}.npy"), np.load(out_dir / f"ref-U-{name}.npy")
        W = np.ascontiguousarray(np.hstack([Uf, Ur]).T)  # (2k, n)
        orth = [float(np.abs(U.T.astype(np.float64) @ U - np.eye(U.shape[1])).max()) for U in (Uf, Ur)]
        norm2, cap_f, cap_r = 0.0, 0.0, 0.0
        t0 = time.perf_counter()
        width = 8 * st.block_columns  # 4,096 columns: 373 MB of float32 a read
        for a in range(0, st.m, width):
            C = st.columns(ch, a, min(a + width, st.m))
            X = (W @ C).astype(np.float64)
            norm2 += float(np.sum(np.square(C, dtype=np.float64)))
            cap_f += float(np.sum(X[:rank] ** 2))
            cap_r += float(np.sum(X[rank:] ** 2))
        fit_e = float(np.sqrt(max(norm2 - cap_f, 0.0) / norm2))
        ref_e = float(np.sqrt(max(norm2 - cap_r, 0.0) / norm2))
        hist = reference["channels"][ch]["history"]
        out[ch] = {"fitted_error": fit_e, "reference_error": ref_e, "ratio": fit_e / ref_e,
                   "orthonormality": orth, "reference_history": hist,
                   # Against the estimate of the same kind two passes before (a Z with a Z): the
                   # estimates after a Y and after a Z differ by the float32 rounding of the products.
                   "reference_last_change": abs(hist[-1] - hist[-3]) / hist[-1] if len(hist) > 2 else None,
                   "seconds": time.perf_counter() - t0}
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
    p.add_argument("--method", choices=["auto", "one-pass", "randomized"], default="auto",
                   help="method of the fit (default auto, the fit a user runs; one-pass: every channel from one "
                        "read of each block)")
    p.add_argument("--backend", default="numpy", help="array backend of the fit's block products (default numpy)")
    p.add_argument("--render-only", action="store_true", help="render the store (kept) and stop")
    p.add_argument("--reference", nargs="*", default=["logY"],
                   help="channels fitted again to convergence, and both bases' errors measured on every column "
                        "(default logY; none: skip)")
    p.add_argument("--reference-iters", type=int, default=8, help="power iterations of the reference (default 8)")
    p.add_argument("--reference-oversample", type=int, default=256,
                   help="oversampling of the reference (default 256)")
    p.add_argument("--checks-only", action="store_true",
                   help="rerun the error checks on a kept store and the bases of an earlier run in --dir")
    args = p.parse_args()

    from _machine import describe
    from scale import disk_rate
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
    result = {"machine": machine, "size": args.size, "rank": args.rank, "cap": args.cap, "method": args.method,
              "load_before": os.getloadavg()}
    print("machine:", machine, "load:", os.getloadavg(), flush=True)

    result["render"] = render(store, args.size, args.kind, args.seed)
    print(f"render: {result['render']}", flush=True)
    if args.render_only:
        return

    cap_bytes = parse_bytes(args.cap)
    if args.checks_only:
        result = json.loads((args.dir / "result.json").read_text())
        fit = result["fit"]
    else:
        fit = capped_fit(store, args.dir, cap_bytes, rank=args.rank, backend=args.backend, method=args.method)
        result["fit"] = fit
        (args.dir / "result.json").write_text(json.dumps(result, indent=1))  # kept should the check be cut short
        print(f"fit: {json.dumps(fit)}", flush=True)
        disk = disk_rate(store, min(need, 8 << 30))
        result["disk"] = disk
        first = next(iter(fit["channels"].values()))
        l = args.rank + max(20, args.rank // 5)
        result["sgemm_gflops"] = sgemm_rate(n, first["block_columns"], l)
    result["error"] = check_error(store, args.dir, args.check, args.sample, args.rank)
    (args.dir / "result.json").write_text(json.dumps(result, indent=1))
    if args.reference:
        # The converged reference on every column, under the same cap: an upper bound on the optimum
        # that the history shows converged (its last iteration changes the error by far less than 1 %).
        ref = capped_fit(store, args.dir, cap_bytes, rank=args.rank, backend=args.backend, channels=args.reference,
                         power_iters=args.reference_iters, oversample=args.reference_oversample, prefix="ref-")
        result["reference"] = ref
        result["whole_error"] = whole_error(store, args.dir, args.reference, args.rank, ref)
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
    if r.get("whole_error"):
        print("\nEvery column: the fitted basis against a converged reference (randomized, "
              f"q = {next(iter(r['reference']['channels'].values()))['power_iters']}), both errors "
              "||C - U U^T C|| / ||C|| in one streaming pass.\n")
        print("| channel | fitted error | reference error | ratio | reference: last iteration's change | "
              "reference fit (s) |\n|---|---|---|---|---|---|")
        for ch, e in r["whole_error"].items():
            rc = r["reference"]["channels"][ch]
            print(f"| {ch} | {e['fitted_error']:.6g} | {e['reference_error']:.6g} | {e['ratio']:.4f} | "
                  f"{e['reference_last_change']:.1e} | {rc['seconds']:.0f} |")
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
