"""A model of the time and memory of fitting a database and training a global basis on N machines.

From measured rates (``benchmarks/scale.py`` measures them: the disk's
sequential read rate, the read throughput the out-of-core passes achieve, and
the GEMM rate of one machine), :func:`estimate` predicts, for a database of
materials of n angle pairs x m texels (default: UBO2014, 22,801 x 160,000, 84
materials, 3 channels):

- per material and channel, the randomized fit's passes (2q + 2), bytes read
  and flops; a pass costs the larger of its read time and its GEMM time
  (blocks are prefetched while the previous one is multiplied);
- the block width a worker's memory budget allows, the shard-aligned chunking
  of the store and the scratch Z = B^T Q each fit keeps on disk;
- the fits spread over N machines as a map (one material per worker; a
  machine's disk and cores shared by its workers);
- the global basis: rank-r factors merged in a binary tree of SVDs of
  n x 2w matrices (``linbtf.basis.merge``), or the exact Gram sum (needs the
  n x n float64 matrix: 4.2 GB at n = 22,801, beyond the Gram method's limit).

The model ignores the network (each worker reads its own material from a
shared or local store) and the scheduler's overhead (a few ms per task).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from ..io.store import data_chunks
from ..linalg.kernels import sketch_width
from .outofcore import plan_blocks

__all__ = ["estimate", "Estimate"]


@dataclass
class Estimate:
    """What :func:`estimate` predicts; all times in seconds, sizes in bytes."""

    passes: int
    bytes_per_pass: int
    flops_per_pass: float
    seconds_per_pass: float
    bound: str
    fit_seconds_per_material: float
    block_columns: int
    shard: tuple
    scratch_bytes: int
    worker_memory: int
    fit_seconds_total: float
    merge_seconds: float
    total_seconds: float
    factor_bytes: int

    def as_dict(self) -> dict:
        return asdict(self)


def estimate(
    *,
    machines: int,
    disk_rate: float,
    gemm_rate: float,
    worker_memory: int,
    workers_per_machine: int = 1,
    n: int = 22801,
    m: int = 160000,
    materials: int = 84,
    channels: int = 3,
    rank: int = 512,
    power_iters: int = 2,
    k: int | None = None,
    merge_width: int = 2048,
    read_efficiency: float = 1.0,
    **deprecated,
) -> Estimate:
    """Predicted time and memory of fitting ``materials`` BTFs and merging a global basis on ``machines``.

    Parameters
    ----------
    machines : int
    disk_rate : float
        Sequential read rate of one machine's store (bytes/s).
    gemm_rate : float
        float32 GEMM rate of one machine, all cores (flop/s).
    worker_memory : int
        Memory budget of one worker (bytes).
    workers_per_machine : int
        Workers sharing a machine's disk and cores.
    n, m, materials, channels
        The database (default: UBO2014, every colour channel fitted).
    rank, power_iters
        Per-material fit rank and power iterations (2q + 2 passes).
    k, merge_width
        Global basis size (default 2048; ``basis_size=`` is its deprecated name) and tree-merge width.
    read_efficiency : float
        Achieved read throughput over the disk rate (measured by
        ``benchmarks/scale.py``).
    """
    from ..deprecation import renamed_keyword

    k = renamed_keyword(deprecated, "basis_size", "k", k, "estimate")
    k = 2048 if k is None else k
    l = sketch_width(rank, min(n, m))
    passes = 2 * power_iters + 2
    bytes_per_pass = 4 * n * m
    flops_per_pass = 2.0 * n * m * l
    disk = disk_rate * read_efficiency / workers_per_machine
    gemm = gemm_rate / workers_per_machine
    t_read, t_gemm = bytes_per_pass / disk, flops_per_pass / gemm
    per_pass = max(t_read, t_gemm)
    # The small dense steps: QR of n x l, eigensolves of l x l, the final V = Z C T (m x l x k).
    dense = passes * (4.0 * n * l * l) / gemm + 2.0 * m * l * rank / gemm
    fit_one = passes * per_pass + dense
    _, shard = data_chunks(n, m)
    # The block width the worker's budget allows, as the out-of-core planner chooses it (whole shards).
    width = plan_blocks(
        n, m, rank, memory=worker_memory, method="randomized", align=shard[1], view_width=shard[1]
    ).block_columns
    workers = machines * workers_per_machine
    fits = materials * channels
    fit_total = math.ceil(fits / workers) * fit_one
    # Merge tree on log Y: materials - 1 SVDs of n x 2w (w = merge_width), randomized at ~6 passes of
    # 2 n (2w) (w + p) flops each, on one machine per node, log2(materials) levels in sequence.
    w = merge_width
    node = 6 * 2.0 * n * (2 * w) * sketch_width(w, n) / gemm_rate
    levels = math.ceil(math.log2(max(2, materials)))
    merge_total = sum(math.ceil(math.ceil(materials / 2 ** (i + 1)) / machines) for i in range(levels)) * node
    return Estimate(
        passes=passes,
        bytes_per_pass=bytes_per_pass,
        flops_per_pass=flops_per_pass,
        seconds_per_pass=per_pass,
        bound="read" if t_read >= t_gemm else "compute",
        fit_seconds_per_material=fit_one,
        block_columns=int(width),
        shard=tuple(shard),
        scratch_bytes=4 * m * l,
        worker_memory=int(worker_memory),
        fit_seconds_total=fit_total,
        merge_seconds=merge_total,
        total_seconds=fit_total + merge_total,
        factor_bytes=4 * (n + m) * rank * fits,
    )
