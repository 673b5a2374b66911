"""The out-of-core operations on a ``dask.distributed`` cluster.

The matrix is a ``dask.array`` over the native Zarr store
(:meth:`linbtf.io.store.BtfStore.dask`), one chunk per column block (whole
shards); every pass is a dask.array product whose per-chunk partial results
(n x l, l x l or n x n) dask sums in a tree on the workers. The blocks, the
per-block sketch (:func:`linbtf.scale.outofcore._omega`) and the small dense
steps are those of :mod:`linbtf.scale.outofcore`, so both paths give the same
numbers to float32 rounding (only the order of the sums differs). The scratch
matrix Z = B^T Q stays in the workers' memory, persisted chunk by chunk.

Clusters: :func:`cluster` connects to ``scheduler`` (an address) or starts a
``LocalCluster`` of ``workers`` processes, one thread each, and limits every
worker's BLAS to its share of the cores so that workers and BLAS threads do
not oversubscribe the machine.
"""

from __future__ import annotations

import contextlib
import os
import time

import numpy as np
import scipy.linalg

from ..errors import LinbtfError, ShapeError
from ..linalg.svd import MAX_POWER_ITERS, _rank_k_error, _svd_small
from .outofcore import _final_factors, _omega, _power_step, _prepare, plan, top_eigh
from .source import memory_budget

__all__ = ["cluster", "svd", "gram_matrix", "tree_sum"]


def _dask():
    try:
        import dask
        import dask.array as da
        import distributed
    except ImportError as exc:
        raise ImportError("the distributed paths need dask and distributed: "
                          "pip install 'linbtf[dask]'") from exc
    return dask, da, distributed


def _limit_blas(threads: int) -> int:
    """Run on each worker: cap its BLAS thread pools (threadpoolctl), return the cap."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=threads)
    return threads


@contextlib.contextmanager
def cluster(scheduler: str | None = None, workers: int | None = None, *, memory_limit: str | int | None = None,
            blas_threads: int | None = None):
    """A ``distributed.Client``: on ``scheduler`` (an address), or on a LocalCluster of ``workers`` processes.

    Parameters
    ----------
    scheduler : str, optional
        Address of a running scheduler, e.g. ``tcp://10.0.0.1:8786``.
    workers : int, optional
        Start a local cluster of this many single-threaded worker processes
        (default: the machine's cores) and close it on exit.
    memory_limit : optional
        Per-worker memory limit of a local cluster (dask's syntax).
    blas_threads : int, optional
        BLAS threads per worker (default: cores // workers, at least 1).
    """
    _, _, distributed = _dask()
    if scheduler is not None and workers is not None:
        raise LinbtfError("give either a scheduler address or a number of local workers, not both")
    if scheduler is not None:
        client = distributed.Client(scheduler)
        local = None
    else:
        workers = workers or os.cpu_count() or 1
        if workers < 1:
            raise LinbtfError(f"workers must be at least 1, got {workers}")
        local = distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                         memory_limit=memory_limit or "auto", dashboard_address=":0")
        client = distributed.Client(local)
    try:
        n_workers = len(client.scheduler_info()["workers"]) or 1
        threads = blas_threads or max(1, (os.cpu_count() or 1) // n_workers)
        client.run(_limit_blas, threads)
        yield client
    finally:
        client.close()
        if local is not None:
            local.close()


def tree_sum(client, futures, split_every: int = 4):
    """The sum of a list of futures (arrays), reduced on the workers in a tree of fan-in ``split_every``."""
    nodes = list(futures)
    if not nodes:
        raise LinbtfError("nothing to sum")
    while len(nodes) > 1:
        nodes = [client.submit(_sum, *nodes[i:i + split_every], pure=False) if len(nodes[i:i + split_every]) > 1
                 else nodes[i] for i in range(0, len(nodes), split_every)]
    return nodes[0]


def _sum(*parts):
    out = np.array(parts[0], dtype=np.float64, copy=True)
    for p in parts[1:]:
        out += p
    return out


def _finite(block):
    if not np.isfinite(block.sum(dtype=np.float64)):
        raise ShapeError("a block of the store holds NaN or Inf")
    return block


def _sketch_matrix(da, blocks, seed: int, l: int):
    """Omega (m x l) as a dask array with the chunks of B's columns, each drawn as the out-of-core path does."""
    from dask import delayed

    return da.concatenate([da.from_delayed(delayed(_omega)(seed, a, b, l), shape=(b - a, l), dtype=np.float32)
                           for a, b in blocks])


def svd(client, store, k: int, method: str = "auto", *, channel=None, memory=None, oversample: int | None = None,
        power_iters: int | str = "auto", rng: int = 0, factors: str = "USV", return_info: bool = False):
    """Rank-k truncated SVD of one channel of a store, computed on a dask cluster.

    Parameters and results as :func:`linbtf.scale.outofcore.svd` (no
    checkpoints: a cluster recomputes lost pieces itself); ``client`` is a
    ``distributed.Client`` (see :func:`cluster`); ``memory`` is the budget
    *per worker* that sizes the blocks (default: half the memory available
    here).
    """
    from ..io.store import BtfStore

    _, da, _ = _dask()
    t0 = time.perf_counter()
    st = store if isinstance(store, BtfStore) else BtfStore(store)
    if channel is None:
        channel = "logY" if "logY" in st.channels else 0
    c = st.channel_index(channel)
    n, m = st.n, st.m
    k, l, info = _prepare(n, m, k, method, memory, oversample, power_iters, factors, st.block_columns)
    method, width = info.method, info.block_columns
    blocks = [(a, min(a + width, m)) for a in range(0, m, width)]
    B = st.dask(c).rechunk((n, width)).map_blocks(_finite, dtype=np.float32)

    def run(*exprs):
        """Compute expressions that read B once between them: one pass."""
        ts = time.perf_counter()
        out = client.compute(list(exprs), sync=True)
        info.passes += 1
        info.bytes_read += 4 * n * m
        info.pass_seconds.append(time.perf_counter() - ts)
        return out

    norm2_expr = da.einsum("ij,ij->", B, B, dtype=np.float64)
    if method == "gram":
        B64 = B.astype(np.float64)
        G, norm2 = run(B64 @ B64.T, norm2_expr)
        norm2 = float(norm2)
        U, w = top_eigh(G, k)
        info.error_estimate = _rank_k_error(np.sqrt(w), k, norm2)
        U32 = U.astype(np.float32)
        if factors == "US":
            out = (U32, np.sqrt(w), None)
        else:
            (X,) = run(da.from_array(U32.T, chunks=U32.T.shape) @ B)
            Ux, S, Vt = _svd_small(X)
            out = (U32 @ Ux, S, Vt)
    else:
        auto = power_iters == "auto"
        q_max = MAX_POWER_ITERS if auto else int(power_iters)
        Y, norm2 = run(B @ _sketch_matrix(da, blocks, int(rng), l), norm2_expr)
        norm2 = float(norm2)
        Q = scipy.linalg.qr(Y, mode="economic", check_finite=False)[0].astype(np.float32)
        it = 0
        while True:
            Qd = da.from_array(Q, chunks=Q.shape)                 # one chunk, shipped once per worker
            Z = client.persist((Qd.T @ B).T)                      # (m, l), stays on the workers
            Z64 = Z.astype(np.float64)
            (G,) = run(Z64.T @ Z64)
            C32, M, done = _power_step(G, k, norm2, info, it >= q_max, auto)
            if done:
                break
            (Y,) = run((B @ (Z @ C32)).astype(np.float64))
            Q = scipy.linalg.qr(Y, mode="economic", check_finite=False)[0].astype(np.float32)
            it += 1
        info.power_iters = it
        P64 = (Z @ C32).astype(np.float64)
        G2 = client.compute(P64.T @ P64, sync=True)               # no pass over B: Z is in memory
        U, S, T = _final_factors(G2, M, Q, k)
        if factors == "US":
            out = (U, S, None)
        else:
            V = client.compute((Z @ C32) @ T, sync=True)
            out = (U, S, np.ascontiguousarray(V.T))
    info.rank = k
    info.norm2 = norm2
    info.seconds = time.perf_counter() - t0
    U, S, Vt = out
    out = (np.ascontiguousarray(U, dtype=np.float32), np.asarray(S, dtype=np.float32),
           None if Vt is None else np.ascontiguousarray(Vt, dtype=np.float32))
    return (*out, info) if return_info else out


def gram_matrix(client, store, *, channel=None, memory=None) -> tuple[np.ndarray, float]:
    """``B B^T`` (float64) and ``||B||^2`` of one channel of a store, summed over its blocks on the cluster."""
    from ..io.store import BtfStore

    _, da, _ = _dask()
    st = store if isinstance(store, BtfStore) else BtfStore(store)
    c = st.channel_index("logY" if channel is None and "logY" in st.channels else (channel or 0))
    _, width, _, _ = plan(st.n, st.m, 1, memory=memory_budget(memory), method="gram", factors="US",
                          align=st.block_columns)
    B64 = st.dask(c).rechunk((st.n, width)).map_blocks(_finite, dtype=np.float32).astype(np.float64)
    G, norm2 = client.compute([B64 @ B64.T, da.einsum("ij,ij->", B64, B64)], sync=True)
    return G, float(norm2)
