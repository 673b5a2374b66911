"""Scale benchmark: an out-of-core fit under a memory cap, 1 vs 2 dask workers, and dask's svd_compressed.

    .venv/bin/python benchmarks/scale.py [--dir /tmp/linbtf-scale] [--gib 8] [--cap 2G] [--rank 64]

(a) A store of ``--gib`` GiB (one channel, ubo2003 sampling: 6,561 angle pairs)
    is fitted by :func:`linbtf.scale.svd` in a child process under a memory
    cap (a cgroup memory limit where this process may create one, else
    RLIMIT_AS) of ``--cap``, at least 4x smaller than the store; the achieved
    read throughput (bytes of B per second over the passes) is compared with
    the disk's sequential read rate measured in the same run on the same
    files, page cache dropped before each.
(d) ``--page-cached GIB``: on a store of GIB GiB that the page cache holds
    (read once before), the out-of-core fit against the in-memory engine on
    the same matrix (same rank, sketch, power iterations and seed), their
    passes' GEMM rates against the machine's SGEMM rate at the pass shape,
    and the element-wise agreement of their factors. Each fit runs
    ``--page-cached-repeat`` times (default 3), alternating, and the fastest
    of each is compared; SGEMM is sampled before and after the fits and the
    best sample is the reference. ``--only-page-cached`` runs this part alone.
(b) The same fit on a LocalCluster of 1 and of 2 workers
    (:func:`linbtf.scale.distributed.svd`) against the single-process path,
    (c) and dask's own ``dask.array.linalg.svd_compressed`` on the same store
    with the same rank, sketch width and power iterations, as the peer;
    (b) and (c) run under a cap of ``--cluster-cap`` (smaller than the store,
    so that the page cache cannot hold it and every pass reads the disk).

The cold-store case of the one-pass method (one-pass, randomized and Krylov
against one read of a store read at a set rate) is benchmarks/onepass.py.

The data: a rank-200 matrix with a decaying spectrum plus a noise floor,
written block by block (never whole in memory). Results go to
benchmarks/results/scale.json; BENCHMARKS.md quotes them.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _machine import describe

HERE = Path(__file__).parent
CGROUP_V1 = Path("/sys/fs/cgroup/memory")
CGROUP_V2 = Path("/sys/fs/cgroup")


def make_store(path: Path, gib: float, seed: int = 0) -> Path:
    import linbtf
    from linbtf.io import store

    sampling = linbtf.sampling.ubo2003()
    n = sampling.n
    w = 640
    h = max(1, int(round(gib * 2**30 / (4 * n * w))))
    if store.is_store(path):
        st = store.BtfStore(path)
        if st.shape == (h, w) and st.layout == store.STORE_LAYOUT:
            return path
        print(f"rewriting {path}: layout {st.layout}, shape {st.shape}", file=sys.stderr)
    rng = np.random.default_rng(seed)
    r = 200
    U0 = np.linalg.qr(rng.standard_normal((n, r)))[0].astype(np.float32)
    s = (100.0 * 0.97 ** np.arange(r)).astype(np.float32)
    print(f"writing a {4 * n * h * w / 2**30:.1f} GiB store ({n} x {h * w}) to {path}", file=sys.stderr)
    with store.create_btf_store(path, sampling, (h, w), channels=("logY",), color_model="custom",
                                name="scale-bench") as wr:
        step = wr.block_columns
        for a in range(0, h * w, step):
            b = min(a + step, h * w)
            g = np.random.default_rng([seed, a])
            block = (U0 * s) @ g.standard_normal((r, b - a), dtype=np.float32)
            block += 0.05 * g.standard_normal((n, b - a), dtype=np.float32)
            wr.write_columns(a, block)
    return path


def store_files(path: Path) -> list[Path]:
    return sorted(p for p in (path / "data").rglob("*") if p.is_file())


def drop_cache(path: Path) -> str:
    """Evict the store's pages from the page cache: drop_caches where allowed, else fadvise per file."""
    try:
        os.sync()
        with open("/proc/sys/vm/drop_caches", "w") as fh:
            fh.write("1\n")
        return "drop_caches"
    except OSError:
        for f in store_files(path):
            fd = os.open(f, os.O_RDONLY)
            try:
                os.posix_fadvise(fd, 0, 0, os.POSIX_FADV_DONTNEED)
            finally:
                os.close(fd)
        return "fadvise"


def disk_rate(path: Path, limit_bytes: int) -> dict:
    """Sequential read rate of the store's shard files, cold, 16 MiB reads."""
    how = drop_cache(path)
    buf = bytearray(16 * 2**20)
    total = 0
    t0 = time.perf_counter()
    for f in store_files(path):
        with open(f, "rb", buffering=0) as fh:
            while (got := fh.readinto(buf)) > 0:
                total += got
        if total >= limit_bytes:
            break
    dt = time.perf_counter() - t0
    return {"bytes": total, "seconds": dt, "rate": total / dt, "cache": how}


class Cap:
    """A memory cap for child processes: a cgroup (v1 or v2) when we may create one, else RLIMIT_AS."""

    def __init__(self, name: str, limit: int):
        self.limit, self.kind, self.dir = limit, "rlimit_as", None
        for root, fname in ((CGROUP_V1, "memory.limit_in_bytes"), (CGROUP_V2, "memory.max")):
            try:
                d = root / f"linbtf-bench-{name}"
                d.mkdir(exist_ok=True)
                (d / fname).write_text(str(limit))
                self.dir, self.kind, self.fname = d, "cgroup-v1" if root == CGROUP_V1 else "cgroup-v2", fname
                break
            except OSError:
                continue

    def preexec(self):
        if self.dir is not None:
            (self.dir / "cgroup.procs").write_text(str(os.getpid()))
        else:
            resource.setrlimit(resource.RLIMIT_AS, (self.limit, self.limit))

    def peak(self) -> int | None:
        if self.dir is None:
            return None
        for f in ("memory.max_usage_in_bytes", "memory.peak"):
            if (self.dir / f).exists():
                return int((self.dir / f).read_text())
        return None

    def close(self):
        if self.dir is not None:
            try:
                self.dir.rmdir()
            except OSError:
                pass


CHILD = r"""
import json, resource, sys, time
import numpy as np
mode, path, rank, memory, workers, q, l = sys.argv[1:8]
rank, workers, q, l = int(rank), int(workers), int(q), int(l)
out = {"mode": mode, "workers": workers}
t0 = time.perf_counter()
if mode == "local":
    from linbtf.scale import svd
    U, S, V = res = svd(path, rank, "randomized", memory=memory, power_iters=q, oversample=l - rank,
                        progress=False)
    info = res.info
elif mode == "linbtf-dask":
    from linbtf.scale.distributed import cluster, svd
    with cluster(workers=workers) as client:
        t0 = time.perf_counter()
        U, S, V = res = svd(client, path, rank, "randomized", memory=memory, power_iters=q, oversample=l - rank)
        info = res.info
elif mode == "dask-svd-compressed":
    import dask.array as da
    from linbtf.io.store import BtfStore
    from linbtf.scale.distributed import cluster
    from linbtf.scale.outofcore import plan_blocks
    st = BtfStore(path)
    with cluster(workers=workers) as client:
        t0 = time.perf_counter()
        width = plan_blocks(st.n, st.m, rank, memory=int(float(memory)), method="randomized", oversample=l - rank,
                            align=st.block_columns).block_columns
        B = st.dask(0).rechunk((st.n, width))
        u, s, v = da.linalg.svd_compressed(B, rank, n_oversamples=l - rank, n_power_iter=q, seed=0, compute=False)
        U, S, Vt = client.compute([u, s, v], sync=True)
        norm2 = float(client.compute(da.einsum("ij,ij->", B, B, dtype=np.float64), sync=True))
    out["seconds"] = time.perf_counter() - t0
    out["error"] = float(np.sqrt(max(0.0, 1 - np.sum(np.asarray(S, np.float64) ** 2) / norm2)))
    out["S"] = np.asarray(S, np.float64).tolist()
    out["peak_rss"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    print(json.dumps(out))
    sys.exit(0)
out["seconds"] = time.perf_counter() - t0
out.update(method=info.method, passes=info.passes, power_iters=info.power_iters, block_columns=info.block_columns,
           bytes_read=info.bytes_read, pass_seconds=info.pass_seconds, read_seconds=info.read_seconds,
           read_throughput=info.read_throughput, planned_bytes=info.planned_bytes, memory_budget=info.memory_budget,
           error=info.error_estimate, S=np.asarray(S, np.float64).tolist(),
           peak_rss=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024)
print(json.dumps(out))
"""


def load() -> float:
    """The 1-minute load average: every timing below is printed beside it."""
    return round(os.getloadavg()[0], 2)


def page_cached(folder: Path, gib: float, rank: int, oversample: int, q: int, budget: int,
                repeat: int = 3) -> dict:
    """(d): out of core against in memory on a page-cached store, in this process, one after the other."""
    from linbtf.io.store import BtfStore
    from linbtf.linalg import truncated_svd
    from linbtf.scale import outofcore

    path = make_store(folder / f"cached-{gib:g}.zarr", gib, seed=1)
    st = BtfStore(path)
    n, m, l = st.n, st.m, rank + oversample
    t0 = time.perf_counter()
    for f in store_files(path):                      # into the page cache
        with open(f, "rb") as fh:
            while fh.read(16 << 20):
                pass
    warm = time.perf_counter() - t0
    # The reader alone: every shard as the passes read it (a mapped view), touched once.
    ts, load0 = time.perf_counter(), load()
    for a in range(0, m, st.block_columns):
        float(np.sum(st.columns(0, a, min(m, a + st.block_columns)), dtype=np.float64))
    reader = {"rate": 4 * n * m / (time.perf_counter() - ts), "load": [load0, load()], "layout": st.layout}
    B = np.empty((n, m), dtype=np.float32)
    for a in range(0, m, st.block_columns):
        B[:, a:a + st.block_columns] = st.columns(0, a, min(m, a + st.block_columns))
    X = np.random.default_rng(0).standard_normal((m, l), dtype=np.float32)

    def sgemm_samples(count=3):
        # The machine's SGEMM at the pass shape; this shared VM's rate drifts by up to 1.5x between
        # minutes, so it is sampled before the fits and again after them and the best sample is the
        # reference: the pass rates are quoted against the machine at its fastest, never flattered.
        rates = []
        for _ in range(count):
            ts = time.perf_counter()
            B @ X
            rates.append(2.0 * n * m * l / (time.perf_counter() - ts))
        return rates

    load0 = load()
    before = sgemm_samples()
    out = {"store": str(path), "n": n, "m": m, "bytes": 4 * n * m, "warm_seconds": warm,
           "reader": reader, "rank": rank, "sketch": l, "power_iters": q,
           "budget": budget, "block_columns_store": st.block_columns}
    opts = dict(power_iters=q, oversample=oversample, rng=0)
    # Each fit is 2-3 s on the quiet machine, where this VM's rate drifts by up to 1.5x within a
    # minute: both fits run ``repeat`` times, alternating, and the fastest of each is compared.
    mems, oocs = [], []
    for _ in range(repeat):
        ts, load0 = time.perf_counter(), load()
        mem = truncated_svd(B, rank, method="randomized", **opts)
        mems.append({"seconds": time.perf_counter() - ts, "passes": mem.info.passes,
                     "gemm_gflops": mem.info.gemm_gflops, "gemm_seconds": mem.info.gemm_seconds,
                     "load": [load0, load()]})
        ts, load0 = time.perf_counter(), load()
        ooc = outofcore.svd(path, rank, method="randomized", memory=budget, progress=False, **opts)
        i = ooc.info
        oocs.append({"seconds": time.perf_counter() - ts, "passes": i.passes, "gemm_gflops": i.gemm_gflops,
                     "gemm_seconds": i.gemm_seconds, "step_seconds": i.step_seconds,
                     "read_seconds": i.read_seconds,
                     "block_columns": i.block_columns, "planned_bytes": i.planned_bytes,
                     "pass_seconds": i.pass_seconds, "load": [load0, load()]})
    out["in_memory"] = min(mems, key=lambda r: r["seconds"])
    out["out_of_core"] = min(oocs, key=lambda r: r["seconds"])
    out["in_memory_seconds_all"] = [r["seconds"] for r in mems]
    out["out_of_core_seconds_all"] = [r["seconds"] for r in oocs]
    after = sgemm_samples()
    del B, X
    out["sgemm_samples"] = {"before": before, "after": after}
    out["sgemm"] = max(before + after)
    out["sgemm_load"] = [load0, load()]
    out["ratio"] = out["out_of_core"]["seconds"] / out["in_memory"]["seconds"]
    out["ooc_gemm_vs_sgemm"] = out["out_of_core"]["gemm_gflops"] * 1e9 / out["sgemm"]
    out["in_memory_gemm_vs_sgemm"] = out["in_memory"]["gemm_gflops"] * 1e9 / out["sgemm"]
    out["max_abs_diff"] = {"U": float(np.abs(ooc.U - mem.U).max()), "V": float(np.abs(ooc.V - mem.V).max()),
                           "S_rel": float(np.abs(ooc.S / mem.S - 1).max())}
    im, oc = out["in_memory"], out["out_of_core"]
    print(f"(d) page-cached {4 * n * m / 2**30:.2f} GiB, {n} x {m}, store layout {st.layout}, rank {rank}, "
          f"sketch {l}, q = {q}:\n"
          f"    reader (mapped shards, touched): {reader['rate'] / 2**20:.0f} MiB/s (load {reader['load']})\n"
          f"    SGEMM at the pass shape: best {out['sgemm'] / 1e9:.1f} GFLOP/s of "
          f"{', '.join(f'{r / 1e9:.0f}' for r in before + after)} (3 before the fits, 3 after; "
          f"load {out['sgemm_load']})\n"
          f"    in memory:   {im['seconds']:.1f} s, products {im['gemm_gflops']:.1f} GFLOP/s "
          f"= {out['in_memory_gemm_vs_sgemm']:.0%} of SGEMM (load {im['load']})\n"
          f"    out of core: {oc['seconds']:.1f} s, products {oc['gemm_gflops']:.1f} GFLOP/s "
          f"= {out['ooc_gemm_vs_sgemm']:.0%} of SGEMM ({oc['gemm_seconds']:.1f} s of "
          f"{oc['step_seconds']:.1f} s of block steps), waiting for blocks {oc['read_seconds']:.1f} s, "
          f"blocks of {oc['block_columns']} columns (load {oc['load']})\n"
          f"    out of core / in memory: x{out['ratio']:.2f} (target <= 1.3), fastest of {repeat} each (in memory "
          f"{', '.join(f'{t:.2f}' for t in out['in_memory_seconds_all'])} s, out of core "
          f"{', '.join(f'{t:.2f}' for t in out['out_of_core_seconds_all'])} s); "
          f"max |dU| {out['max_abs_diff']['U']:.1e}, |dV| {out['max_abs_diff']['V']:.1e}", file=sys.stderr)
    return out


def run_child(args: list[str], cap: Cap, path: Path) -> dict:
    drop_cache(path)
    env = dict(os.environ, MALLOC_ARENA_MAX="2")
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", CHILD, *map(str, args)], capture_output=True, text=True,
                          preexec_fn=cap.preexec, env=env)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        return {"mode": args[0], "failed": proc.returncode, "stderr": proc.stderr[-2000:], "wall": wall}
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    out["wall"] = wall
    out["cap_peak"] = cap.peak()
    return out


def main():
    from linbtf.scale.source import parse_bytes

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dir", default="/tmp/linbtf-scale")
    p.add_argument("--gib", type=float, default=8.0, help="store size (GiB)")
    p.add_argument("--cap", default="1.9G", help="memory cap of the out-of-core fit (a); the store is >= 4x")
    p.add_argument("--cluster-cap", default="6G", help="memory cap of the cluster runs (b, c)")
    p.add_argument("--peer-cap", default="16G", help="cap for dask's svd_compressed where the cluster cap kills it")
    p.add_argument("--rank", type=int, default=64)
    p.add_argument("--oversample", type=int, default=20)
    p.add_argument("--power-iters", type=int, default=2)
    p.add_argument("--skip-cluster", action="store_true")
    p.add_argument("--page-cached", type=float, default=1.0, help="(d): GiB of the page-cached store (0: skip)")
    p.add_argument("--page-cached-budget", default="1G", help="(d): memory budget of the out-of-core fit")
    p.add_argument("--only-page-cached", action="store_true", help="run (d) alone")
    p.add_argument("--page-cached-repeat", type=int, default=3, help="(d): runs of each fit, the fastest compared")
    p.add_argument("--out", default=str(HERE / "results" / "scale.json"))
    args = p.parse_args()
    folder = Path(args.dir)
    folder.mkdir(parents=True, exist_ok=True)
    if args.only_page_cached:
        print(f"command: {' '.join([sys.executable, *sys.argv])}", file=sys.stderr)
        res = {"machine": describe(), "command": sys.argv, "page_cached": page_cached(folder, args.page_cached, args.rank,
                                                                 args.oversample, args.power_iters,
                                                                 parse_bytes(args.page_cached_budget),
                                                                 repeat=args.page_cached_repeat)}
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(res, indent=1))
        print(f"wrote {args.out}", file=sys.stderr)
        return
    path = make_store(folder / "bench.zarr", args.gib)
    from linbtf.io.store import BtfStore

    st = BtfStore(path)
    cap = parse_bytes(args.cap)
    if st.nbytes < 4 * cap:
        print(f"warning: the store ({st.nbytes / 2**30:.1f} GiB) is less than 4x the cap", file=sys.stderr)
    l = args.rank + args.oversample
    res = {"machine": describe(), "command": sys.argv, "store": {"path": str(path), "n": st.n, "m": st.m, "bytes": st.nbytes,
                                            "block_columns": st.block_columns},
           "rank": args.rank, "sketch": l, "power_iters": args.power_iters}
    res["disk"] = disk_rate(path, min(st.nbytes, 4 * 2**30))
    print(f"disk sequential read: {res['disk']['rate'] / 2**20:.0f} MiB/s", file=sys.stderr)
    # (a) under the cap; the budget leaves room for the interpreter and libraries (~0.4 GiB).
    c = Cap("a", cap)
    budget = cap - 512 * 2**20
    res["cap"] = {"bytes": cap, "kind": c.kind, "budget": budget}
    a = run_child(["local", path, args.rank, budget, 0, args.power_iters, l], c, path)
    c.close()
    res["out_of_core"] = a
    if "failed" not in a:
        a["throughput_vs_disk"] = a["read_throughput"] / res["disk"]["rate"]
        print(f"(a) {a['seconds']:.1f} s, {a['passes']} passes, {a['read_throughput'] / 2**20:.0f} MiB/s = "
              f"{a['throughput_vs_disk']:.0%} of the disk; peak RSS {a['peak_rss'] / 2**30:.2f} GiB",
              file=sys.stderr)
    else:
        print(f"(a) failed: {a['stderr']}", file=sys.stderr)
    if not args.skip_cluster:
        cc = Cap("b", parse_bytes(args.cluster_cap))
        per_worker = parse_bytes(args.cluster_cap) // 4
        runs = {"single": run_child(["local", path, args.rank, per_worker, 0, args.power_iters, l], cc, path)}
        for w in (1, 2):
            runs[f"linbtf-dask-{w}"] = run_child(["linbtf-dask", path, args.rank, per_worker, w, args.power_iters, l],
                                                 cc, path)
        runs["dask-svd-compressed-2"] = run_child(["dask-svd-compressed", path, args.rank, per_worker, 2,
                                                   args.power_iters, l], cc, path)
        cc.close()
        # dask's svd_compressed keeps intermediate chunks in worker memory: where it dies under the
        # cluster cap, run it again under a cap the page cache could not starve it with.
        if "failed" in runs["dask-svd-compressed-2"]:
            big = Cap("c", parse_bytes(args.peer_cap))
            runs[f"dask-svd-compressed-2-cap-{args.peer_cap}"] = run_child(
                ["dask-svd-compressed", path, args.rank, per_worker, 2, args.power_iters, l], big, path)
            big.close()
        base = runs["single"].get("seconds")
        for name, r in runs.items():
            if "seconds" in r and base:
                r["time_vs_single"] = r["seconds"] / base
            print(f"{name:>24}: {r.get('seconds', float('nan')):.1f} s, error {r.get('error', float('nan')):.5f}"
                  + (f" FAILED {r.get('stderr', '')[-300:]}" if "failed" in r else ""), file=sys.stderr)
        res["cluster"] = {"cap": cc.limit, "cap_kind": cc.kind, "memory_per_worker": per_worker, "runs": runs}
    if args.page_cached:
        res["page_cached"] = page_cached(folder, args.page_cached, args.rank, args.oversample, args.power_iters,
                                         parse_bytes(args.page_cached_budget), repeat=args.page_cached_repeat)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(res, indent=1))
    print(f"wrote {args.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
