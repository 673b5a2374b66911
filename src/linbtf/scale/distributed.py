"""The engine on a ``dask.distributed`` cluster: the dask-array provider of the pass interface.

:class:`DaskPasses` implements :class:`linbtf.linalg.passes.Passes` over a
``dask.array`` (a store's channel, :meth:`linbtf.io.store.BtfStore.dask`,
one chunk per column block of whole shards, or any 2-D dask array): every
pass is a dask.array product whose per-chunk partial results (n x l, l x l or
n x n) dask sums in a tree on the workers, and the long-side arrays
(Z = B^T Q) stay in the workers' memory, persisted chunk by chunk. The
algorithms, the sketch (:func:`linbtf.linalg.kernels.sketch_rows`, drawn per
chunk on the same fixed grid) and the small dense steps are those of the
in-memory and out-of-core paths, run by :func:`linbtf.linalg.svd.run_method`,
so all three give the same factors to float32 rounding (only the order of
the sums differs). Nothing is computed until a pass needs it.

The one-pass method streams the chunks to the calling process in order
(:meth:`DaskPasses.stream`); over a store's channels
(:func:`channel_passes`, what :func:`linbtf.scale.channels.svd_channels`
uses with a client) each chunk holds every channel, read and converted on
its worker once, and feeds every channel's update
(:meth:`DaskPasses.stream_channels`): one read of the store for all of them.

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

from ..errors import ArgumentError, MissingDependencyError, NonFiniteError, ShapeError
from ..linalg.kernels import add_gram, sketch_rows
from ..linalg.svd import run_method
from ..rng import DEFAULT_SEED, seed_of
from .outofcore import float32_result, plan_blocks, prepare
from .source import memory_budget

__all__ = ["cluster", "svd", "gram_matrix", "tree_sum", "DaskPasses", "channel_passes"]


def _dask():
    try:
        import dask
        import dask.array as da
        import distributed
    except ImportError as exc:
        raise MissingDependencyError(
            "the distributed paths need dask and distributed: pip install 'linbtf[dask]'"
        ) from exc
    return dask, da, distributed


#: Environment variables distributed's nannies set in the parent process for the workers they spawn.
_THREAD_ENV = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")


def _limit_blas(threads: int) -> int:
    """Run on each worker: cap its BLAS thread pools (threadpoolctl), return the cap."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=threads)
    return threads


@contextlib.contextmanager
def cluster(
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    memory_limit: str | int | None = None,
    blas_threads: int | None = None,
):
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
        raise ArgumentError("give either a scheduler address or a number of local workers, not both")
    if scheduler is not None:
        client = distributed.Client(scheduler)
        local = None
    else:
        workers = workers or os.cpu_count() or 1
        if workers < 1:
            raise ArgumentError(f"workers must be at least 1, got {workers}")
        # distributed's nannies set OMP/MKL/OPENBLAS_NUM_THREADS=1 in this process' environment to pass
        # them to the workers they spawn, and leave them there: every process the caller starts later
        # (e.g. a ProcessPoolExecutor) would then run single-threaded BLAS. Restored on exit.
        saved_env = {k: os.environ.get(k) for k in _THREAD_ENV}
        local = distributed.LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            memory_limit=memory_limit or "auto",
            dashboard_address=":0",
        )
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
            for k, v in saved_env.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v


def tree_sum(client, futures, *, split_every: int = 4):
    """The sum of a list of futures (arrays), reduced on the workers in a tree of fan-in ``split_every``."""
    nodes = list(futures)
    if not nodes:
        raise ArgumentError("nothing to sum")
    while len(nodes) > 1:
        nodes = [
            client.submit(_sum, *nodes[i : i + split_every], pure=False)
            if len(nodes[i : i + split_every]) > 1
            else nodes[i]
            for i in range(0, len(nodes), split_every)
        ]
    return nodes[0]


def _sum(*parts):
    out = np.array(parts[0], dtype=np.float64, copy=True)
    for p in parts[1:]:
        out += p
    return out


def _finite(block):
    if not np.isfinite(block.sum(dtype=np.float64)):
        raise NonFiniteError("a block of the store holds NaN or Inf")
    return block


def _block_gram(block) -> np.ndarray:
    G = np.zeros((block.shape[0], block.shape[0]))
    add_gram(G, block)
    return G


class DaskPasses:
    """The dask-array provider: passes are dask products computed on ``client``'s cluster.

    Parameters
    ----------
    client : distributed.Client
    B : dask.array.Array, shape (n, m), or (C, n, m) with ``channels``, float32
        Chunked by columns (one chunk of rows, and of channels); a tall
        (n, m) B is presented as its (lazy) transpose.
    info : OutOfCoreInfo
        Accounting (passes, bytes read, pass times).
    transpose : bool
        Present a tall B as its transpose (default); the one-pass method
        streams B's own chunks of columns whatever the shape.
    channels : sequence of str, optional
        The names of a multi-channel B's C channels: the provider of
        :func:`linbtf.linalg.algorithms.one_pass_svds` (:meth:`stream_channels`;
        ``shape`` is one channel's).
    pass_bytes : int, optional
        Bytes one pass reads (default B's own float32 bytes): a channel of
        another colour model than the store's reads every stored channel.
    """

    def __init__(self, client, B, info, *, transpose: bool = True, channels=(), pass_bytes: int | None = None):
        _, self.da, _ = _dask()
        self.client = client
        self.channels = tuple(channels)
        if B.ndim != 2 + bool(self.channels) or (self.channels and B.shape[0] != len(self.channels)):
            raise ShapeError(f"internal error: a dask array of shape {B.shape} for channels {self.channels}")
        self.transposed = transpose and not self.channels and B.shape[0] > B.shape[1]
        self.A = B.T if self.transposed else B
        self.shape = tuple(int(s) for s in self.A.shape[-2:])
        self.dtype = np.dtype(np.float32)
        self.info = info
        self.pass_bytes = int(pass_bytes or 4 * np.prod(B.shape))

    def _compute(self, *exprs, data: bool = True):
        """Compute expressions together; with ``data``, they read A once between them: one pass."""
        t0 = time.perf_counter()
        out = self.client.compute(list(exprs), sync=True)
        if data:
            self.info.passes += 1
            self.info.bytes_read += self.pass_bytes
            self.info.pass_seconds.append(time.perf_counter() - t0)
        self.info.gemm_seconds += time.perf_counter() - t0
        return out

    def _short(self, X: np.ndarray):
        """A short-side (r, l) array chunked like A's rows, shipped once per worker."""
        return self.da.from_array(np.asarray(X, dtype=np.float32), chunks=(self.A.chunks[0], (X.shape[1],)))

    def _sketch(self, seed: int, l: int):
        from dask import delayed

        parts, a = [], 0
        for w in self.A.chunks[1]:
            parts.append(self.da.from_delayed(delayed(sketch_rows)(seed, a, a + w, l), shape=(w, l), dtype=np.float32))
            a += w
        return self.da.concatenate(parts)

    def sketch(self, l: int, seed: int):
        Y, norm2 = self._compute(
            self.A @ self._sketch(seed, l), self.da.einsum("ij,ij->", self.A, self.A, dtype=np.float64)
        )
        self.info.gemm_flops += 2.0 * self.shape[0] * self.shape[1] * l
        return np.asarray(Y, dtype=np.float32), float(norm2)

    def rmatmul(self, Q: np.ndarray):
        t0 = time.perf_counter()
        Z = self.client.persist((self._short(Q).T @ self.A).T)  # (M, l), stays on the workers
        Z64 = Z.astype(np.float64)
        (G,) = self._compute(Z64.T @ Z64)
        self.info.pass_seconds[-1] = time.perf_counter() - t0
        self.info.gemm_flops += 2.0 * self.shape[0] * self.shape[1] * Q.shape[1]
        return Z, G

    def matmul(self, Z) -> np.ndarray:
        (Y,) = self._compute(self.A @ Z)
        self.info.gemm_flops += 2.0 * self.shape[0] * self.shape[1] * Z.shape[1]
        return np.asarray(Y, dtype=np.float32)

    def gram_matrix(self):
        from dask import delayed

        if self.transposed:
            raise ArgumentError(
                f"method='gram' on a cluster needs a short, wide matrix (n <= m), got "
                f"{self.shape[1]} x {self.shape[0]}: use method='randomized' (or 'auto')"
            )
        t0 = time.perf_counter()
        parts = [delayed(_block_gram)(blk) for blk in self.A.to_delayed().ravel()]
        G = tree_sum(self.client, self.client.compute(parts)).result()
        self.info.passes += 1
        self.info.bytes_read += self.pass_bytes
        self.info.pass_seconds.append(time.perf_counter() - t0)
        self.info.gemm_seconds += time.perf_counter() - t0
        self.info.gemm_flops += 2.0 * self.shape[0] ** 2 * self.shape[1]
        return G, float(np.trace(G))

    def norm2(self) -> float:
        (n2,) = self._compute(self.da.einsum("ij,ij->", self.A, self.A, dtype=np.float64))
        return float(n2)

    def stream(self, step, l: int):
        """One pass, the chunks in order: each chunk computed on the cluster (the next one while this one
        steps), the step run here. The one-pass update is sequential by nature; a cluster runs many
        materials' one-pass fits side by side (:func:`linbtf.scale.database.train_basis`)."""
        if self.channels:
            raise ArgumentError("internal error: a multi-channel array streams through stream_channels")
        return self._stream([step], l)[0]

    def stream_channels(self, steps, l: int) -> list:
        """One pass over a multi-channel array (chunks (C, n, w)): per channel c a long array whose rows
        a:b are ``steps[c](a, b, B_j[c])``, every chunk computed (read and converted) once for all channels,
        as :meth:`linbtf.scale.blocks.BlockPasses.stream_channels`."""
        if len(steps) != len(self.channels):
            raise ArgumentError(f"internal error: {len(steps)} steps for an array of {len(self.channels)} channels")
        return self._stream(steps, l)

    def _stream(self, steps, l: int) -> list:
        from ..linalg.kernels import UPDATE_COLUMNS

        r, M = self.shape
        if self.transposed:
            raise ArgumentError(
                "internal error: the one-pass method streams the matrix' own chunks of columns "
                "(a DaskPasses with transpose=False)"
            )
        chunks = list(self.A.to_delayed().ravel())
        widths = self.A.chunks[-1]
        if any(w % UPDATE_COLUMNS for w in widths[:-1]):
            raise ArgumentError(
                f"method='one-pass' needs chunks of a multiple of {UPDATE_COLUMNS} columns, got {widths[:4]}..."
            )
        rows = [np.empty((M, l), dtype=np.float32) for _ in steps]
        t0 = time.perf_counter()
        fut = self.client.compute(chunks[0])
        a = 0
        for j, w in enumerate(widths):
            block = fut.result()
            if j + 1 < len(chunks):
                fut = self.client.compute(chunks[j + 1])  # computed on the cluster while this one steps
            for step, out, Bc in zip(steps, rows, block if self.channels else [block]):
                out[a : a + w] = step(a, a + w, Bc)
                # The step refuses a block of NaN or Inf (a store's chunk is refused on its worker already,
                # by _finite); its coefficients are checked as BlockPasses checks them, at the block.
                if not np.isfinite(out[a : a + w].sum(dtype=np.float64)):
                    raise NonFiniteError(f"columns {a}:{a + w} of the matrix hold NaN or Inf")
            del block
            a += w
        self.info.passes += 1
        self.info.bytes_read += self.pass_bytes  # each chunk once, every channel of it
        self.info.pass_seconds.append(time.perf_counter() - t0)
        self.info.gemm_seconds += time.perf_counter() - t0
        self.info.gemm_flops += 2.0 * r * M * l * len(steps)
        return [self.client.persist(self.da.from_array(Z, chunks=(widths, (l,)))) for Z in rows]

    def apply_rows(self, Z, parts):
        pieces = [Z[a:b] @ np.asarray(C, dtype=np.float32) for a, b, C in parts]
        return self.client.persist(self.da.concatenate(pieces).rechunk((Z.chunks[0], -1)))

    def gram(self, Z) -> np.ndarray:
        Z64 = Z.astype(np.float64)
        (G,) = self._compute(Z64.T @ Z64, data=False)
        return G

    def apply(self, Z, C):
        return self.client.persist(Z @ np.asarray(C, dtype=np.float32))

    def qr(self, Z):
        P, R = self.da.linalg.qr(Z.rechunk({1: -1}))
        P = self.client.persist(P)
        (R,) = self._compute(R, data=False)
        return P, np.asarray(R, dtype=np.float64)

    def to_array(self, Z) -> np.ndarray:
        (V,) = self._compute(Z, data=False)
        return np.ascontiguousarray(V, dtype=np.float32)


def _converted(block, have: str, want: str, c):
    """Channel ``c`` (a position, or a list of them: a (C', n, w) stack) of a (C, n, w) block in ``want``."""
    from ..color import convert

    return np.asarray(convert(block, have, want, axis=0)[c], dtype=np.float32)


def _store_array(store, channels=None, color_model: str | None = None, *, width: int | None = None, several=True):
    """A store's channels (in ``color_model``) as a dask array, NaN-checked per chunk.

    The dask twin of :func:`linbtf.scale.source.as_channels` (``several``: the
    (C', n, m) array of ``channels``, default every channel, one chunk of
    every channel per block) and :func:`~linbtf.scale.source.as_source`
    (the (n, m) array of ``channels[0]``, default ``logY`` where there is
    one). Returns ``(B, store, names, pass_bytes)``: the chosen channels'
    names and the bytes one pass over B reads from the store (every stored
    channel where B is converted).
    """
    from ..btf import channel_position
    from ..color import COLOR_MODELS
    from ..io.store import BtfStore

    st = store if isinstance(store, BtfStore) else BtfStore(store)
    have = st.color_model
    want = have if color_model in (None, have) or have == "custom" else color_model
    names = st.channels if want == have else COLOR_MODELS[want]
    if channels is None:
        channels = list(names) if several else ["logY" if "logY" in names else 0]
    cs = [channel_position(names, ch, str(st.path)) for ch in channels]
    if want == have:
        read = len(cs)
        if several:  # every channel of a block in one chunk, what stream_channels steps on
            B = st.dask()[cs].rechunk((len(cs), st.n, st.block_columns))
        else:
            B = st.dask(cs[0])
    else:  # every channel of a block, converted on the worker (colour transforms act per texel)
        read = len(st.channels)
        full = st.dask().rechunk((len(st.channels), st.n, st.block_columns))
        if several:
            chunks = ((len(cs),), (st.n,), full.chunks[2])
            B = full.map_blocks(_converted, have, want, cs, chunks=chunks, dtype=np.float32)
        else:
            B = full.map_blocks(_converted, have, want, cs[0], drop_axis=0, dtype=np.float32)
    if width is not None:
        B = B.rechunk({B.ndim - 1: width})
    return B.map_blocks(_finite, dtype=np.float32), st, tuple(names[c] for c in cs), 4 * read * st.n * st.m


def _store_matrix(store, channel, width: int | None = None, color_model: str | None = None):
    """The (n, m) dask array of one channel of a store (in ``color_model``), NaN-checked per chunk; the store."""
    B, st, _, _ = _store_array(store, None if channel is None else [channel], color_model, width=width, several=False)
    return B, st


def channel_passes(client, store, channels, color_model, info) -> DaskPasses:
    """The provider of :func:`linbtf.linalg.algorithms.one_pass_svds` over a store's channels on a cluster.

    Each chunk of ``info.block_columns`` columns holds every channel (converted
    to ``color_model`` on its worker), so one pass reads the store once for all
    of them (:meth:`DaskPasses.stream_channels`).

    Parameters
    ----------
    client : distributed.Client
    store : BtfStore or path of a store
    channels : sequence of str
    color_model : str or None
        As :func:`linbtf.scale.source.as_channels`.
    info : OutOfCoreInfo
        The plan (``block_columns``) and the accounting.
    """
    B, _, names, read = _store_array(store, channels, color_model, width=info.block_columns)
    return DaskPasses(client, B, info, transpose=False, channels=names, pass_bytes=read)


def svd(
    client,
    data,
    k: int,
    *,
    method: str = "auto",
    channel=None,
    color_model: str | None = None,
    memory=None,
    oversample: int | None = None,
    power_iters: int | str = "auto",
    rng=DEFAULT_SEED,
    factors: str = "USV",
):
    """Rank-k truncated SVD of one channel of a store (or a 2-D dask array), computed on a dask cluster.

    Parameters
    ----------
    client : distributed.Client
        See :func:`cluster`.
    data : BtfStore, path of a store, or dask.array.Array of shape (n, m)
        Any aspect ratio (a tall matrix runs on its transpose).
    k : int
        Rank, 1 <= k <= min(n, m).
    method : {"auto", "gram", "randomized", "one-pass"}
        As :func:`linbtf.scale.outofcore.svd` (the same plan; ``one-pass``
        streams the chunks to this process in order, see
        :meth:`DaskPasses.stream`).
    channel : str or int, optional
        A store's channel (default ``logY`` where there is one).
    color_model : str, optional
        A store: the colour model the channel is taken from, converted block
        by block on the workers (default: the stored channels).
    memory : int or str, optional
        The budget *per worker* that sizes the blocks (default: half the
        memory available here).
    oversample, power_iters, rng, factors
        As :func:`linbtf.scale.outofcore.svd`; the same ``rng`` gives the
        same factors as the in-memory and out-of-core paths.

    Returns
    -------
    SvdResult
        ``U, S, V``: (n, k), (k,), (m, k) float32 (V None with
        ``factors="US"``); ``.info`` is an :class:`~linbtf.scale.outofcore.OutOfCoreInfo`.
        No checkpoints: a cluster recomputes lost pieces itself.
    """
    _, da, _ = _dask()
    t0 = time.perf_counter()
    if isinstance(data, da.Array):
        if data.ndim != 2:
            raise ShapeError(f"a dask matrix (n, m) is needed, got shape {data.shape}")
        B, align, pass_bytes = data.astype(np.float32), int(data.chunks[1][0]), None
    else:
        B, st, _, pass_bytes = _store_array(data, None if channel is None else [channel], color_model, several=False)
        align = st.block_columns
    n, m = (int(s) for s in B.shape)
    k, info = prepare(n, m, k, method, memory, oversample, power_iters, factors, align)
    B = B.rechunk((n, info.block_columns))
    U, S, V, norm2 = run_method(
        DaskPasses(client, B, info, transpose=info.method != "one-pass", pass_bytes=pass_bytes),
        k,
        info.method,
        oversample=oversample,
        power_iters=power_iters,
        seed=seed_of(rng),
        factors=factors,
    )
    return float32_result(U, S, V, norm2, info, t0)


def gram_matrix(client, store, *, channel=None, memory=None) -> tuple[np.ndarray, float]:
    """``B B^T`` (float64) and ``||B||^2`` of one channel of a store, summed over its blocks on the cluster.

    Parameters
    ----------
    client : distributed.Client
    store : BtfStore or path
    channel : str or int, optional
    memory : int or str, optional
        Budget per worker (sizes the blocks).
    """
    from .outofcore import OutOfCoreInfo

    B, st = _store_matrix(store, channel)
    plan = plan_blocks(st.n, st.m, 1, memory=memory_budget(memory), method="gram", factors="US", align=st.block_columns)
    info = OutOfCoreInfo(method="gram", block_columns=plan.block_columns)
    return DaskPasses(client, B.rechunk((st.n, plan.block_columns)), info).gram_matrix()
