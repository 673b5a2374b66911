"""Truncated SVD of a matrix larger than memory: the engine's algorithms over column blocks.

The algorithms are those of :mod:`linbtf.linalg.algorithms`, run by
:func:`linbtf.linalg.svd.run_method` exactly as for an in-memory array; only
the provider differs: :class:`~linbtf.scale.blocks.BlockPasses` reads the
(n, m) matrix one column block at a time within a memory budget, prefetches
the next block, and saves checkpoints. With the same ``rng`` the factors
equal the in-memory ones to float32 rounding, element by element (the sketch
is drawn on a fixed grid of rows, and signs follow
:func:`~linbtf.linalg.kernels.svd_flip`).

``gram``
    G = sum_j B_j B_j^T accumulated in float64 (one pass), U and S from its
    eigenvectors; the right factor in a second pass (``factors="US"`` skips
    it, which is all a common basis needs). Needs the n x n float64 matrix
    in memory, and a wide matrix (column blocks give B B^T).
``randomized``
    The range finder with q power iterations, 2q + 2 passes; the long-side
    products Z = B^T Q live in a scratch file beside the checkpoint.

:func:`plan_blocks` sizes the blocks from the budget and picks the method
for ``auto``.

References
----------
Halko, Martinsson, Tropp, SIAM Review 53(2), 2011, Algorithms 4.3/4.4 and
section 6 (pass-efficient variants); den Brok, Weinmann, Klein 2015, section 3.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from ..errors import ArgumentError, ShapeError
from ..linalg.kernels import UPDATE_COLUMNS, check_power_iters, check_rank, one_pass_width, sketch_width
from ..linalg.svd import SvdInfo, SvdResult, run_method
from ..rng import DEFAULT_SEED, seed_of
from .blocks import BlockPasses, CheckpointMismatch, Interrupted, resolve_backend
from .source import ColumnSource, as_source, memory_budget

__all__ = [
    "svd",
    "gram_matrix",
    "plan_blocks",
    "BlockPlan",
    "OutOfCoreInfo",
    "CheckpointMismatch",
    "Interrupted",
    "fixed_bytes",
    "bytes_per_column",
    "READER_BYTES",
    "FLOPS_PER_BYTE",
]

log = logging.getLogger("linbtf.scale")


@dataclass
class OutOfCoreInfo(SvdInfo):
    """What an out-of-core SVD did; :class:`~linbtf.linalg.svd.SvdInfo` plus the I/O.

    Attributes
    ----------
    block_columns : int
        Columns per block.
    memory_budget : int
        Bytes planned for.
    planned_bytes : int
        Bytes the plan allocates at most (fixed arrays plus two blocks).
    bytes_read : int
        Bytes of B read, all passes.
    read_seconds : float
        Time spent waiting for blocks (not hidden behind computation).
    step_seconds : float
        Time of the block steps: the products with B (``gemm_seconds``, as
        for every provider) plus the small work around them (sketch
        generation, finiteness checks, scratch writes, the l x l Grams).
    blocks_done, blocks_resumed : int
        Blocks processed in this run, and blocks skipped because a checkpoint
        had them.
    norm2 : float
        ||B||^2, accumulated in float64 during the first pass.
    pass_seconds : list of float
        Wall time of each pass over B.
    read_shared_by : int
        Channels fitted from the same read (:func:`linbtf.scale.channels.svd_channels`):
        ``bytes_read`` is this channel's share of it.
    auto : dict or None
        What ``auto`` measured and predicted (:func:`linbtf.scale.rates.choose`).
    """

    block_columns: int = 0
    memory_budget: int = 0
    planned_bytes: int = 0
    bytes_read: int = 0
    read_seconds: float = 0.0
    step_seconds: float = 0.0
    blocks_done: int = 0
    blocks_resumed: int = 0
    norm2: float = float("nan")
    pass_seconds: list = field(default_factory=list)
    read_shared_by: int = 1
    auto: dict | None = None

    @property
    def read_throughput(self) -> float:
        """Bytes of the data per second of wall time over the passes (all channels of a shared read)."""
        total = sum(self.pass_seconds)
        return self.bytes_read * self.read_shared_by / total if total > 0 else float("nan")


# -- planning --------------------------------------------------------------------------------------

#: The store reader's buffers besides the block itself: zarr decodes up to ``async.concurrency``
#: (default 10) inner chunks of 256 KiB at once.
READER_BYTES = 16 * 256 * 1024

#: Balance of compute and I/O for the ``auto`` choice: flops that take as long as reading one byte
#: (about 100 GFLOP/s of GEMM against 0.5 GB/s of disk).
FLOPS_PER_BYTE = 200
#: The one-pass method's blocks are no wider than the columns over this many (whole shards): see plan_blocks.
PIPELINE_BLOCKS = 16

OUT_OF_CORE_METHODS = ("auto", "gram", "randomized", "one-pass")


def fixed_bytes(n: int, m: int, k: int, l: int, method: str, *, factors: str = "USV") -> int:
    """Bytes an out-of-core SVD of an (n, m) matrix holds besides its blocks.

    ``gram``: G and eigh's copy of it, the right factor (m x k) and the
    small k x k steps. ``randomized``, wide (n <= m): the short-side arrays
    (Y in float64, Q and its QR copy), l x l matrices and the (m x k) right
    factor; tall (n > m, run on the transpose): the long side (n x l: the
    sketch, the float64 accumulator of B Q and its float32 copy) is in
    memory too.
    """
    usv = factors == "USV"
    if method == "one-pass":
        # U, [U, Q_R] and the new U (float64), K and its SVD ((l + g)^2, three of them), the rotations of
        # the blocks (l x l each, kept to the end: at most m / g of them), the final Gram steps and V.
        g = UPDATE_COLUMNS
        blocks = -(-m // g)
        return 3 * 8 * n * (l + g) + 3 * 8 * (l + g) ** 2 + 4 * l * l * min(blocks, 64) + 8 * 8 * l * l + 2 * 4 * m * k
    if method == "gram":
        return 2 * 8 * n * n + (2 * 4 * k * m if usv else 0) + 8 * n * k * 2 + 8 * 8 * k * k
    if n <= m:
        return 8 * n * l + 2 * 4 * n * l + 8 * 8 * l * l + (2 * 4 * m * k if usv else 0)
    return 3 * 4 * m * l + (4 + 8 + 4) * n * l + 8 * 8 * l * l + 2 * 4 * (n + m) * k


def bytes_per_column(n: int, l: int, method: str) -> int:
    """Bytes per column of a block: two blocks in flight, the reader's shard share, the temporaries.

    Two float32 blocks (the current one and the prefetch), the shard the
    reader holds while it fills the prefetched block (at most a block's
    width of it), and the block's float64 copy (Gram) or its rows of the
    long-side arrays (randomized: Z_j in float32 and float64, P_j, the
    sketch rows).
    """
    if method == "gram":
        return 3 * 4 * n + 8 * n
    if method == "one-pass":
        return 3 * 4 * n + 8 * n + 12 * l  # the block's float64 copy; its rows (float64, then float32)
    return 3 * 4 * n + 24 * l


class BlockPlan(NamedTuple):
    """What :func:`plan_blocks` chose."""

    method: str
    block_columns: int
    planned_bytes: int
    reason: str


def plan_blocks(
    n: int,
    m: int,
    k: int,
    *,
    memory: int,
    method: str = "auto",
    oversample: int | None = None,
    factors: str = "USV",
    align: int = 1,
    view_width: int = 0,
    reader_per_column: int = 0,
) -> BlockPlan:
    """Method, block width and planned bytes of an out-of-core rank-k SVD of an (n, m) matrix.

    ``auto`` chooses the Gram method where the matrix is wide, its n x n
    float64 matrix fits the budget and its cost, counting I/O as
    :data:`FLOPS_PER_BYTE` flops a byte, is below that of ~6 randomized passes:
    small n (up to about 1,600 + 6 l angle pairs). Blocks are as wide as the
    rest of the budget allows, in multiples of ``align`` (whole shards), else
    of 256 columns, else any width; no wider than ``view_width`` where the
    source reads that much as a view of its file (a layout-2 store's shard:
    a wider block would be a copy, which on a page-cached store costs as
    much CPU as a good share of the block's products).

    Parameters
    ----------
    n, m : int
        Shape of the matrix.
    k : int
        Rank (checked by the caller).
    memory : int
        Budget in bytes.
    method : {"auto", "gram", "randomized"}
    oversample : int, optional
        Sketch oversampling p (randomized).
    factors : {"USV", "US"}
    align : int
        The store's shard width.
    view_width : int
        Widest block the source reads without a copy (0: no such limit);
        see :attr:`linbtf.scale.source.ColumnSource.view_width`.
    reader_per_column : int
        Bytes per column the source's reader holds beyond the block while it
        reads ahead (:attr:`linbtf.scale.source.ColumnSource.reader_bytes_per_column`).

    Returns
    -------
    BlockPlan
        ``(method, block_columns, planned_bytes, reason)``.

    Raises
    ------
    ArgumentError
        An unknown method.
    ShapeError
        The budget cannot hold the fixed arrays and one block; the message
        says how much is needed.
    """
    if method not in OUT_OF_CORE_METHODS:
        raise ArgumentError(f"method must be one of {', '.join(OUT_OF_CORE_METHODS)} out of core, got {method!r}")
    l = (one_pass_width if method == "one-pass" else sketch_width)(k, min(n, m), oversample=oversample)
    gram_fixed = fixed_bytes(n, m, k, l, "gram", factors=factors) + READER_BYTES
    if method == "auto":
        fits = n <= m and gram_fixed + bytes_per_column(n, l, "gram") * max(align, 1) <= memory
        # Cost per column, in flops, a pass of 4n bytes counted as FLOPS_PER_BYTE flops each: the
        # Gram method makes 2 passes (1 with factors="US") and n^2 float64 multiply-adds (twice
        # the float32 cost); the randomized one about 6 passes of 2 n l flops.
        passes_gram = 2 if factors == "USV" else 1
        cost_gram = passes_gram * 4 * n * FLOPS_PER_BYTE + 2 * 2 * n * n
        cost_rand = 6 * (4 * n * FLOPS_PER_BYTE + 2 * n * l)
        if fits and cost_gram <= cost_rand:
            method, reason = (
                "gram",
                (f"the {n} x {n} Gram matrix fits the budget and costs less than ~6 randomized passes of width {l}"),
            )
        elif n > m:
            method, reason = (
                "randomized",
                (f"a tall {n} x {m} matrix in column blocks: the randomized method on its transpose"),
            )
        else:
            method = "randomized"
            reason = (
                f"~6 passes of width {l} cost less than the {n} x {n} Gram matrix"
                if fits
                else f"the {n} x {n} Gram matrix does not fit {memory / 2**30:.2f} GiB"
            )
    else:
        reason = "requested"
        if method == "gram" and n > m:
            raise ArgumentError(
                f"method='gram' out of core needs a short, wide matrix (n <= m), got {n} x {m}: "
                "column blocks give B B^T, not the small B^T B; use method='randomized' (or 'auto')"
            )
    fixed = gram_fixed if method == "gram" else fixed_bytes(n, m, k, l, method, factors=factors) + READER_BYTES
    per_col = bytes_per_column(n, l, method) + int(reader_per_column)
    width = 0
    steps = (max(1, int(align)), min(256, max(1, int(align))), 1)
    if method == "one-pass":  # blocks on the update grid (multiples of it), whole shards where they fit
        steps = (int(np.lcm(max(1, int(align)), UPDATE_COLUMNS)), UPDATE_COLUMNS)
        view_width = view_width // UPDATE_COLUMNS * UPDATE_COLUMNS
    for step in dict.fromkeys(steps):
        width = (memory - fixed) // per_col // step * step
        if method == "one-pass":
            # The blocks' l x l rotations (float64 in the algorithm, float32 in the long array) are kept to the
            # end: fewer, wider blocks hold fewer of them.
            for _ in range(8):
                rot = 12 * l * l * -(-m // max(width, step))
                width = max(0, (memory - fixed - rot) // per_col // step * step)
            fixed_rot = fixed + 12 * l * l * -(-m // max(width, step))
        if width >= step or (method == "one-pass" and width >= m):
            break
    if method == "one-pass":
        fixed = fixed_rot
    if width < 1:
        need = fixed + per_col * min(m, UPDATE_COLUMNS if method == "one-pass" else max(1, int(align)))
        raise ShapeError(
            f"a memory budget of {memory / 2**20:.0f} MiB cannot hold the {method} method's "
            f"arrays and one block of columns for a {n} x {m} matrix at rank {k}: "
            f"it needs at least {need / 2**20:.0f} MiB"
        )
    width = min(width, m, view_width or m)
    if method == "one-pass":
        base = fixed_bytes(n, m, k, l, method, factors=factors) + READER_BYTES

        def planned(w: int) -> int:
            return base + 12 * l * l * -(-m // w) + per_col * w

        if width < m:
            width = max(UPDATE_COLUMNS, width // UPDATE_COLUMNS * UPDATE_COLUMNS)
        # The first block's read and the last block's update are the pipeline's ends, which nothing overlaps:
        # blocks of at most m / PIPELINE_BLOCKS columns (whole shards) keep them to a few per cent of a fit that
        # reads as fast as it updates, where a budget-wide block would leave a whole read or update unhidden.
        short = max(step, -(-m // PIPELINE_BLOCKS // step) * step)
        if short < width and planned(short) <= memory:
            width = short
        return BlockPlan(method, int(width), int(planned(width)), reason)
    return BlockPlan(method, int(width), int(fixed + per_col * width), reason)


def prepare(
    n: int,
    m: int,
    k,
    method: str,
    memory,
    oversample,
    power_iters,
    factors: str,
    align: int,
    *,
    view_width: int = 0,
    reader_per_column: int = 0,
):
    """Checked arguments and the block plan of an out-of-core or distributed SVD: (k, info).

    One home for both entry points' refusals (a rank out of range, unknown
    factors, method or power iterations) and for the block plan.
    """
    k = check_rank(k, (n, m), name="rank")
    if factors not in ("USV", "US"):
        raise ArgumentError(f"factors must be 'USV' or 'US', got {factors!r}")
    check_power_iters(power_iters)
    budget = memory_budget(memory)
    plan = plan_blocks(
        n,
        m,
        k,
        memory=budget,
        method=method,
        oversample=oversample,
        factors=factors,
        align=align,
        view_width=view_width,
        reader_per_column=reader_per_column,
    )
    return k, OutOfCoreInfo(
        method=plan.method,
        reason=plan.reason,
        block_columns=plan.block_columns,
        memory_budget=budget,
        planned_bytes=plan.planned_bytes,
    )


def measured_choice(
    src: ColumnSource,
    k: int,
    *,
    memory=None,
    oversample: int | None = None,
    factors: str = "USV",
    one_pass: bool = True,
    channels: int = 1,
    channel_bytes_per_column: int | None = None,
) -> tuple[str, dict]:
    """``auto`` out of core: the multi-pass method :func:`plan_blocks` picks, or ``one-pass`` where the
    measured read rate makes it faster (:func:`linbtf.scale.rates.choose`); the method and the numbers.

    ``one_pass=False`` (a checkpoint asked for) or a budget too small for the
    one-pass method's model leaves the multi-pass method, unmeasured.
    ``channels``: a multi-channel ``src`` is compared with ``channels`` per-channel
    multi-pass fits, each pass reading ``channel_bytes_per_column`` a column.
    """
    from . import rates

    budget = memory_budget(memory)
    plan_args: dict[str, Any] = dict(memory=budget // channels, oversample=oversample, factors=factors, align=src.align)
    static = plan_blocks(src.n, src.m, k, method="auto", **plan_args)
    if one_pass:
        try:
            width = plan_blocks(src.n, src.m, k, method="one-pass", **plan_args).block_columns
        except ShapeError:
            one_pass = False
    if not one_pass:
        return static.method, {"reason": static.reason, "chose": static.method}
    method, reason, numbers = rates.choose(
        src,
        k,
        methods=("one-pass", static.method),
        oversample=oversample,
        channel_bytes_per_column=channel_bytes_per_column,
        block_columns=width,
        pass_block_columns=static.block_columns,
    )
    numbers["reason"] = f"{reason}; {static.method}: {static.reason}"
    return method, numbers


# -- entry points ----------------------------------------------------------------------------------


def float32_result(U, S, V, norm2: float, info, t0: float) -> SvdResult:
    """The float32 :class:`~linbtf.linalg.svd.SvdResult` of an out-of-core or distributed run, info completed."""
    info.norm2 = norm2
    info.seconds = time.perf_counter() - t0
    S = np.asarray(S, dtype=np.float32)
    return SvdResult.make(
        np.ascontiguousarray(U, dtype=np.float32),
        S,
        None if V is None else np.ascontiguousarray(V, dtype=np.float32),
        S.astype(np.float64),
        info,
    )


def svd(
    source,
    k: int,
    *,
    method: str = "auto",
    channel=None,
    memory=None,
    oversample: int | None = None,
    power_iters: int | str = "auto",
    rng=DEFAULT_SEED,
    factors: str = "USV",
    checkpoint=None,
    checkpoint_seconds: float = 30.0,
    progress: bool = True,
    stop_after_blocks: int | None = None,
    backend: str = "numpy",
):
    """Rank-k truncated SVD of a matrix on disk, in bounded memory.

    Parameters
    ----------
    source : BtfStore, path of a store or .btf, UboFile, zarr.Array, numpy.memmap, ndarray or ColumnSource
        Shape (n, m), any aspect ratio; see
        :func:`linbtf.scale.source.as_source` (``channel`` picks a store's
        or file's channel, default ``logY`` where there is one).
    k : int
        Rank, 1 <= k <= min(n, m).
    method : {"auto", "gram", "randomized", "one-pass"}
        ``auto``: see :func:`plan_blocks`. ``one-pass`` reads the data once
        (:func:`linbtf.linalg.algorithms.one_pass_svd`; a wide matrix, no
        checkpoints).
    memory : int or str, optional
        Budget in bytes (or ``"2G"``); default half of the memory available.
    oversample, power_iters
        As :func:`linbtf.linalg.truncated_svd` (randomized only).
    rng : numpy.random.Generator, int or None
        Seed of the sketch (:func:`linbtf.rng.as_generator`, default 0). The
        same ``rng`` gives the same factors as :func:`~linbtf.linalg.truncated_svd`
        and the distributed SVD, resumed or not (a Generator's state is part
        of the checkpoint's key through the seed drawn from it).
    factors : {"USV", "US"}
        ``"US"`` skips the right factor (V is None) where that saves a pass.
    checkpoint : path, optional
        Folder for resumable state. A second call with the same folder and
        job continues where the first stopped.
    checkpoint_seconds : float
        Least time between two checkpoint writes.
    progress : bool
        Progress bars with throughput.
    stop_after_blocks : int, optional
        Test hook: raise :class:`Interrupted` after this many blocks.
    backend : {"numpy", "torch", "torch-cuda", "auto"}
        Array backend of the block products (:mod:`linbtf.linalg.backends`);
        ``auto`` measures the available ones on the first block and says why
        in ``info.reason``. Part of a checkpoint's key (other than numpy).

    Returns
    -------
    SvdResult
        ``U, S, V``: (n, k), (k,), (m, k) float32 (V None with
        ``factors="US"``); ``.info`` is an :class:`OutOfCoreInfo`.

    Raises
    ------
    RankError
        A rank out of range.
    ShapeError
        A budget too small (with the size needed).
    NonFiniteError
        Data holding NaN or Inf (checked block by block, in each block's products).
    CheckpointMismatch
        ``checkpoint`` holds another job's state.
    """
    t0 = time.perf_counter()
    src = source if isinstance(source, ColumnSource) else as_source(source, channel)
    n, m = src.n, src.m
    auto = None
    if method == "auto":
        method, auto = measured_choice(
            src,
            check_rank(k, (n, m), name="rank"),  # before the sample is read (prepare below plans with it)
            memory=memory,
            oversample=oversample,
            factors=factors,
            one_pass=checkpoint is None,
        )
    k, info = prepare(
        n,
        m,
        k,
        method,
        memory,
        oversample,
        power_iters,
        factors,
        src.align,
        view_width=src.view_width,
        reader_per_column=src.reader_bytes_per_column,
    )
    if auto is not None:
        info.reason, info.auto = auto["reason"], auto
        info.bytes_read += auto.get("sample_bytes", 0)
    log.info(
        "out-of-core %s: %s; blocks of %d columns, %.0f MiB planned of %.0f MiB",
        info.method,
        info.reason,
        info.block_columns,
        info.planned_bytes / 2**20,
        info.memory_budget / 2**20,
    )
    from ..linalg.backends.providers import check_backend

    check_backend(backend)
    # the one resolution of the backend on this path: a name, or "auto" measured on the first block
    be, why = resolve_backend(backend, src, info.block_columns, sketch_width(k, min(n, m), oversample=oversample), info)
    info.reason = "; ".join(x for x in (info.reason, why) if x)
    seed = seed_of(rng)
    key = {
        "data": src.identity or src.name,
        "n": n,
        "m": m,
        "k": k,
        "method": info.method,
        "width": info.block_columns,
        "oversample": oversample,
        "power_iters": str(power_iters),
        "seed": seed,
        "factors": factors,
    }
    if backend != "numpy":
        key["backend"] = backend
    with BlockPasses(
        src,
        info.block_columns,
        info,
        checkpoint=checkpoint,
        key=key,
        checkpoint_seconds=checkpoint_seconds,
        progress=progress,
        stop_after_blocks=stop_after_blocks,
        backend=be,
        transpose=info.method != "one-pass",
    ) as op:
        U, S, V, norm2 = run_method(
            op, k, info.method, oversample=oversample, power_iters=power_iters, seed=seed, factors=factors
        )
    return float32_result(U, S, V, norm2, info, t0)


def gram_matrix(
    source,
    *,
    channel=None,
    memory=None,
    checkpoint=None,
    checkpoint_seconds: float = 30.0,
    progress: bool = True,
    stop_after_blocks: int | None = None,
) -> tuple[np.ndarray, float]:
    """``B B^T`` (n x n, float64) and ``||B||^2`` of a matrix on disk, in one pass and bounded memory.

    What the exact common-basis training sums over materials (docs/architecture.md section 2.2).

    Parameters
    ----------
    source, channel, memory, checkpoint, checkpoint_seconds, progress, stop_after_blocks
        As :func:`svd`; the matrix must be wide (n <= m).

    Returns
    -------
    G : ndarray, shape (n, n), float64
    norm2 : float
    """
    src = source if isinstance(source, ColumnSource) else as_source(source, channel)
    budget = memory_budget(memory)
    plan = plan_blocks(
        src.n,
        src.m,
        1,
        memory=budget,
        method="gram",
        factors="US",
        align=src.align,
        view_width=src.view_width,
        reader_per_column=src.reader_bytes_per_column,
    )
    info = OutOfCoreInfo(
        method="gram", block_columns=plan.block_columns, memory_budget=budget, planned_bytes=plan.planned_bytes
    )
    key = {
        "data": src.identity or src.name,
        "n": src.n,
        "m": src.m,
        "method": "gram-matrix",
        "width": plan.block_columns,
    }
    with BlockPasses(
        src,
        plan.block_columns,
        info,
        checkpoint=checkpoint,
        key=key,
        checkpoint_seconds=checkpoint_seconds,
        progress=progress,
        stop_after_blocks=stop_after_blocks,
    ) as op:
        return op.gram_matrix()
