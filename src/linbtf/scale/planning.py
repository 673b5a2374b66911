"""A model of the time and memory of fitting a database and training a global basis on N machines.

From measured rates (``benchmarks/scale.py`` measures them: the disk's
sequential read rate, the read throughput the out-of-core passes achieve, and
the GEMM rate of one machine), :func:`estimate` predicts, for a database of
materials of n angle pairs x m texels (default: UBO2014, 22,801 x 160,000, 84
materials, 3 channels):

- per material and channel, the fit's passes, bytes read and compute: the
  randomized method's 2q + 2 passes of float32 GEMMs, or the one-pass
  method's single read with its float64 incremental updates
  (``method="auto"``: the cheaper of the two at the given rates); a pass
  costs the larger of its read time and its compute time (blocks are
  prefetched while the previous one is multiplied);
- the reads through the network where the data sits on a shared store
  (``network_rate`` per machine, ``store_rate`` the store's total), and the
  factors sent to the merge;
- the block width a worker's memory budget allows, the shard-aligned chunking
  of the store and the scratch Z = B^T Q each fit keeps on disk;
- the fits spread over N machines as a map (one material per worker; a
  machine's disk and cores shared by its workers);
- the global basis: rank-r factors merged in a binary tree of SVDs of
  n x 2w matrices (``linbtf.basis.merge``), or the exact Gram sum (needs the
  n x n float64 matrix: 4.2 GB at n = 22,801, beyond the Gram method's limit).

The rates come from measurements: :func:`measure_rates` times this
machine's float32 GEMM at the pass shape and the one-pass update on a few
column groups (seconds); the disk rate is ``benchmarks/scale.py``'s (page
cache dropped). The model ignores the scheduler's overhead (a few ms per
task) and assumes the workers' stores do not share a disk unless
``workers_per_machine`` says so.
"""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass

import numpy as np

from ..errors import ArgumentError
from ..io.store import data_chunks
from ..linalg.kernels import UPDATE_COLUMNS, one_pass_width, sketch_width
from .outofcore import plan_blocks

__all__ = ["estimate", "Estimate", "MachineRates", "measure_rates", "plan_table"]

#: Columns per block of the measurement (a shard of a layout-2 store of the UBO2014 shape).
_MEASURE_COLUMNS = 512


@dataclass(kw_only=True)
class Estimate:
    """What :func:`estimate` predicts; all times in seconds, sizes in bytes.

    ``method`` is the per-material method the estimate assumes (``auto``
    resolved); ``passes`` and ``bytes_per_pass`` are per fit (material and
    channel); ``bytes_read_total`` is every fit's reads together,
    ``network_bytes`` what crosses the network (the reads of a shared store
    and the factors sent to the merge; 0 for local stores and one machine).
    """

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
    method: str = "randomized"
    machines: int = 1
    workers: int = 1
    fits: int = 1
    bytes_read_total: int = 0
    network_bytes: int = 0
    read_rate: float = 0.0

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(kw_only=True)
class MachineRates:
    """Measured rates of one machine (:func:`measure_rates`), the inputs of :func:`estimate`.

    Attributes
    ----------
    gemm_rate : float
        float32 flop/s of the pass products ``B_j X`` at the pass shape, all cores.
    update_seconds : (float, float)
        The one-pass update of one group of 256 columns: seconds independent
        of the rows (the small SVD of the (l + 256)-square core) and seconds
        per row (the products and the QR with the n rows), at ``rank``.
    rank : int
        The fit rank the rates were measured at (l follows from it).
    """

    gemm_rate: float
    update_seconds: tuple
    rank: int

    def as_dict(self) -> dict:
        return asdict(self)


@functools.lru_cache(maxsize=8)
def measure_rates(*, n: int = 22801, rank: int = 512, rows=(2048, 4096), repeats: int = 2, rng=0) -> MachineRates:
    """This machine's GEMM and one-pass update rates at the pass shapes of a rank-``rank`` fit.

    The float32 product of a block of ``rows[-1]`` rows and 512 columns
    with the randomized sketch (l = k + p columns), best of ``repeats``
    (its cost is linear in the rows); and the one-pass update
    (:class:`linbtf.linalg.incremental.IncrementalSvd`, the code the fits
    run) of one group of 256 random columns into a model of l components, at
    each row count of ``rows``, best of ``repeats``: its cost is affine in
    the rows (the products and QR grow with them, the core's SVD does not),
    so two row counts give both parts. The update's row parts are timed
    one after another, the mode a fit's update starts in; the fit runs them
    at once on the cores only where its own groups run faster so
    (:class:`~linbtf.linalg.incremental.ThreadChoice`), so a fit's update
    takes at most the time planned. Takes seconds on a quiet machine.

    Parameters
    ----------
    n, rank : int
        Rows of the data (the sketch width's cap) and the fit rank (default: UBO2014, rank 512).
    rows : (int, int)
        The row counts measured.
    repeats : int
    rng : int
        Seed of the random operands (an integer: the result is cached per arguments in this process).

    Returns
    -------
    MachineRates
    """
    from ..linalg.incremental import IncrementalSvd, ThreadChoice
    from ..rng import as_generator
    from .rates import seconds

    gen = as_generator(rng)
    l = sketch_width(rank, n)
    r = int(rows[-1])
    B = gen.standard_normal((r, _MEASURE_COLUMNS), dtype=np.float32)
    X = gen.standard_normal((_MEASURE_COLUMNS, l), dtype=np.float32)
    gemm = 2.0 * r * _MEASURE_COLUMNS * l / seconds(lambda: B @ X, repeat=repeats)
    lp, g = one_pass_width(rank, n), UPDATE_COLUMNS
    times = []
    for r in rows:
        model = IncrementalSvd(int(r), lp)  # in the steady state: l components already
        model.threads = ThreadChoice.fixed(True)
        model.U = np.linalg.qr(gen.standard_normal((int(r), lp)))[0]
        model.S = np.sort(gen.random(lp))[::-1] + 1.0
        block = gen.standard_normal((int(r), g), dtype=np.float32)  # the data's dtype, as the fits read it
        times.append(seconds(lambda: model.step(0, g, block), repeat=repeats))  # noqa: B023 - called in this iteration
    per_row = max(0.0, (times[-1] - times[0]) / max(1, rows[-1] - rows[0]))
    fixed = max(0.0, times[0] - per_row * rows[0])
    return MachineRates(gemm_rate=gemm, update_seconds=(fixed, per_row), rank=int(rank))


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
    method: str = "randomized",
    update_seconds: tuple | None = None,
    network_rate: float | None = None,
    store_rate: float | None = None,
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
    method : {"randomized", "one-pass", "auto"}
        The per-material fits: 2q + 2 passes of float32 products, or one read
        with the incremental update (needs ``update_seconds``); ``auto``: the
        faster at these rates.
    update_seconds : (float, float), optional
        The one-pass update's :attr:`MachineRates.update_seconds`, measured at ``rank``.
    network_rate : float, optional
        Bytes/s of one machine's network link where the stores sit on a
        shared store (None: each machine reads a local store).
    store_rate : float, optional
        Bytes/s the shared store serves to all machines together (None:
        unlimited).
    """
    from ..deprecation import renamed_keyword

    k = renamed_keyword(deprecated, "basis_size", "k", k, "estimate")
    k = 2048 if k is None else k
    if method not in ("randomized", "one-pass", "auto"):
        raise ArgumentError(f"method must be 'randomized', 'one-pass' or 'auto', got {method!r}")
    if method != "randomized" and update_seconds is None:
        raise ArgumentError(f"method={method!r} needs the one-pass update's measured time (update_seconds=)")
    if method == "auto":
        kw = {key: val for key, val in locals().items() if key in _ESTIMATE_ARGS}
        runs = [estimate(**dict(kw, method=mth)) for mth in ("randomized", "one-pass")]
        return min(runs, key=lambda e: e.fit_seconds_per_material)
    workers = machines * workers_per_machine
    # The read rate of one worker: its share of the disk, of the machine's link and of the shared store.
    link = min(
        disk_rate * read_efficiency,
        network_rate or math.inf,
        (store_rate or math.inf) / machines,
    )
    disk = link / workers_per_machine
    gemm = gemm_rate / workers_per_machine
    bytes_per_pass = 4 * n * m
    if method == "one-pass":
        l = one_pass_width(rank, min(n, m))
        passes = 1
        assert update_seconds is not None  # refused above for one-pass and auto
        fixed, per_row = update_seconds
        # One update per group of the data's own columns (n rows each, any aspect ratio); the workers
        # of a machine share its cores.
        t_compute = workers_per_machine * math.ceil(m / UPDATE_COLUMNS) * (fixed + per_row * n)
        flops_per_pass = 12.0 * n * l * m  # about, for the record (the time is measured, not derived)
        # The final coefficients: the long array times the blocks' rotations (m x l x l) and by the small SVD.
        dense = 2.0 * m * l * (l + rank) / gemm
    else:
        l = sketch_width(rank, min(n, m))
        passes = 2 * power_iters + 2
        flops_per_pass = 2.0 * n * m * l
        t_compute = flops_per_pass / gemm
        # The small dense steps: QR of n x l, eigensolves of l x l, the final V = Z C T (m x l x k).
        dense = passes * (4.0 * n * l * l) / gemm + 2.0 * m * l * rank / gemm
    t_read = bytes_per_pass / disk
    per_pass = max(t_read, t_compute)
    fit_one = passes * per_pass + dense
    _, shard = data_chunks(n, m)
    # The block width the worker's budget allows, as the out-of-core planner chooses it (whole shards).
    width = plan_blocks(
        n, m, rank, memory=worker_memory, method=method, align=shard[1], view_width=shard[1]
    ).block_columns
    fits = materials * channels
    fit_total = math.ceil(fits / workers) * fit_one
    # Merge tree on log Y: materials - 1 SVDs of n x 2w (w = merge_width), randomized at ~6 passes of
    # 2 n (2w) (w + p) flops each, on one machine per node, log2(materials) levels in sequence; each node
    # receives its two children (n x w float32) over the network on a cluster.
    w = merge_width
    node = 6 * 2.0 * n * (2 * w) * sketch_width(w, n) / gemm_rate
    levels = math.ceil(math.log2(max(2, materials)))
    leaf_bytes = 4 * n * min(rank, n, m)
    node_bytes = 4 * n * 2 * w
    net = network_rate or disk_rate  # the factors cross the machines' links (a local cluster: the disk's rate)
    per_level = [math.ceil(math.ceil(materials / 2 ** (i + 1)) / machines) for i in range(levels)]
    send = node_bytes / net if machines > 1 else 0.0
    merge_total = sum(per_level) * (node + send)
    bytes_read_total = passes * bytes_per_pass * fits
    shipped = (materials * leaf_bytes + max(0, materials - 2) * 4 * n * w) if machines > 1 else 0
    network_bytes = (bytes_read_total if network_rate else 0) + shipped
    return Estimate(
        passes=passes,
        bytes_per_pass=bytes_per_pass,
        flops_per_pass=flops_per_pass,
        seconds_per_pass=per_pass,
        bound="read" if t_read >= t_compute else "compute",
        fit_seconds_per_material=fit_one,
        block_columns=int(width),
        shard=tuple(shard),
        scratch_bytes=4 * m * l,
        worker_memory=int(worker_memory),
        fit_seconds_total=fit_total,
        merge_seconds=merge_total,
        total_seconds=fit_total + merge_total,
        factor_bytes=4 * (n + m) * rank * fits,
        method=method,
        machines=int(machines),
        workers=int(workers),
        fits=int(fits),
        bytes_read_total=int(bytes_read_total),
        network_bytes=int(network_bytes),
        read_rate=float(disk),
    )


_ESTIMATE_ARGS = (
    "machines disk_rate gemm_rate worker_memory workers_per_machine n m materials channels rank power_iters k "
    "merge_width read_efficiency update_seconds network_rate store_rate"
).split()


def plan_table(machines, **kwargs) -> list[Estimate]:
    """:func:`estimate` for each number of machines in ``machines`` (the other arguments shared)."""
    return [estimate(machines=int(N), **kwargs) for N in machines]
