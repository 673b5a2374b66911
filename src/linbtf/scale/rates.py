"""What binds an out-of-core fit: the data's read rate against each method's compute, measured, for ``auto``.

Out of core a pass costs ``max(read, compute)``: the reader thread reads the
next block while the current one is multiplied (:class:`~linbtf.scale.blocks.BlockPasses`).
So a method's time is predicted as

- ``one-pass``: ``max(read, its compute)``, one read (of every channel at
  once where several are fitted, :func:`linbtf.scale.channels.svd_channels`),
  plus the pipeline's ends (the first block's read or the last block's
  compute, whichever is shorter, is not hidden) and the finishing work on
  the long array (carrying the coefficients to the final basis, its Gram,
  the rank-k factors: a few GEMMs of M x l by l x l);
- ``randomized``: ``passes x (max(read, compute of a pass) + the pipeline's
  ends)`` per channel, with the six passes its automatic stop makes on BTF
  matrices (:data:`RANDOMIZED_PASSES`);
- ``gram`` (where its n x n matrix fits): ``passes x max(read, compute)``.

:func:`measure` reads a sample of the data's blocks (whole shards, spread
over the columns: at most 1/:data:`SAMPLE_FRACTION` of them) and times, on
the first sample block, each method's compute: the one-pass step on the
whole block (every update group, the carrying of the block's coefficients,
its norm) after the model has filled, the mean of the repeats (a fit runs
under the load the machine has, not at its best moment); the float32 block
products of a randomized pass, the float64 Gram update. :func:`choose`
predicts and picks.

"Cold" here: the sample blocks are read through the same reader as the fit,
as it finds them (this process has not read them before; whatever the
operating system's page cache holds of them is served from it: dropping it
needs privileges the fit does not assume). A store larger than the page
cache is cold for every pass of a multi-pass method; one in the cache reads
at the cache's rate, and the measurement sees that.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np

from ..errors import NonFiniteError
from ..linalg.kernels import UPDATE_COLUMNS, add_gram, one_pass_width, sketch_width
from .source import ColumnSource

__all__ = ["Rates", "measure", "predict", "choose", "seconds", "RANDOMIZED_PASSES", "SAMPLE_FRACTION"]

#: Passes of the randomized method's automatic stop on BTF matrices (q = 2: BENCHMARKS.md, the svd tables).
RANDOMIZED_PASSES = 6

#: The sample reads at most this fraction of the columns (1 / SAMPLE_FRACTION), so that it adds at most
#: that much to the one read of the one-pass method.
SAMPLE_FRACTION = 32

#: Blocks the sample reads where the data is large enough (first, middle and last).
SAMPLE_BLOCKS = 3


@dataclass
class Rates:
    """What :func:`measure` found (rates of this machine and this data, now).

    Attributes
    ----------
    read_rate : float
        Bytes per second of the source's reads (every channel it reads,
        converted), over the sample.
    sample_bytes : int
        Bytes the sample read.
    sample_columns : int
    bytes_per_column : int
        What a column costs a pass of the source.
    one_pass_seconds_per_column : float
        Compute of the one-pass step per column and channel (model full, a
        whole sample block: its update groups and the per-block work).
    pass_seconds_per_column : float
        Compute of a randomized pass per column and channel: the float32
        block product of width l, the mean of B_j X and B_j^T Y.
    gram_seconds_per_column : float
        Compute of the float64 Gram update per column and channel (NaN where
        not measured).
    gemm_rate : float
        Float32 flops per second of the block products.
    """

    read_rate: float
    sample_bytes: int
    sample_columns: int
    bytes_per_column: int
    one_pass_seconds_per_column: float
    pass_seconds_per_column: float
    gram_seconds_per_column: float
    gemm_rate: float


def _sample(src: ColumnSource) -> list[tuple[int, int]]:
    """Blocks of whole shards and whole update groups, spread (first, middle, last), within the fraction."""
    width = min(src.m, int(np.lcm(max(1, src.align), UPDATE_COLUMNS)))
    most = max(1, src.m // SAMPLE_FRACTION // width)
    starts = sorted({0, (src.m // 2) // width * width, max(0, src.m - width) // width * width})
    return [(a, min(src.m, a + width)) for a in starts[: min(most, SAMPLE_BLOCKS)]]


def seconds(fn, *, repeat: int = 2, mean: bool = False) -> float:
    """The best (or the mean) of ``repeat`` timings of ``fn()``: the machine's rate with the least
    interference, or with the interference it has now."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.mean(times)) if mean else min(times)


def measure(src: ColumnSource, k: int, *, oversample: int | None = None, gram: bool = False) -> Rates:
    """Read a sample of ``src`` and time each method's compute on it.

    Parameters
    ----------
    src : ColumnSource
        One channel, or several (:func:`~linbtf.scale.source.as_channels`):
        the compute is timed on the first channel and counted per channel.
    k : int
        Rank (sizes l of each method).
    oversample : int, optional
    gram : bool
        Also time the float64 Gram update (n x n per block).

    Returns
    -------
    Rates
    """
    from ..linalg.incremental import IncrementalSvd

    blocks = _sample(src)
    t0, checking, first = time.perf_counter(), 0.0, None
    for a, b in blocks:
        blk = src.read(a, b)
        t1 = time.perf_counter()
        # the fit checks each block's products; the updates below are timed on the sample, so it is checked
        # here (and the check's time kept out of the read rate)
        if not np.isfinite(np.sum(blk, dtype=np.float64)):
            raise NonFiniteError(f"{src.name}: columns {a}:{b} hold NaN or Inf")
        first = blk if first is None else first
        checking += time.perf_counter() - t1
    read_s = max(time.perf_counter() - t0 - checking, 1e-9)
    assert first is not None  # _sample gives at least one block
    cols = sum(b - a for a, b in blocks)
    B = first[0] if src.channels else first
    n, w = B.shape
    r = min(n, src.m)
    # The one-pass step of the whole block fed to a model the first group filled (its steady state: the
    # cost of an update depends on the sizes, not on the values, so the same columns serve twice).
    state = IncrementalSvd(n, one_pass_width(k, r, oversample=oversample))
    g = min(UPDATE_COLUMNS, w)
    state.step(0, g, B[:, :g])
    wo = w if w < UPDATE_COLUMNS else w // UPDATE_COLUMNS * UPDATE_COLUMNS
    t_one = seconds(lambda: state.copy().step(UPDATE_COLUMNS, UPDATE_COLUMNS + wo, B[:, :wo]), mean=True)
    l = sketch_width(k, r, oversample=oversample)
    rng = np.random.default_rng(0)
    X = rng.standard_normal((w, l)).astype(np.float32)
    Y = rng.standard_normal((n, l)).astype(np.float32)
    t_right = seconds(lambda: B @ X)
    t_left = seconds(lambda: B.T @ Y)
    t_pass = (t_right + t_left) / 2
    t_gram = float("nan")
    if gram:
        G = np.zeros((n, n))
        t_gram = seconds(lambda: add_gram(G, B), repeat=1) / w
    return Rates(
        read_rate=cols * src.bytes_per_column / read_s,
        sample_bytes=cols * src.bytes_per_column,
        sample_columns=cols,
        bytes_per_column=src.bytes_per_column,
        one_pass_seconds_per_column=t_one / wo,
        pass_seconds_per_column=t_pass / w,
        gram_seconds_per_column=t_gram,
        gemm_rate=2.0 * n * w * l / max(t_pass, 1e-12),
    )


def predict(
    rates: Rates,
    m: int,
    *,
    channels: int = 1,
    channel_bytes_per_column: int | None = None,
    block_columns: int | None = None,
    pass_block_columns: int | None = None,
    one_pass_width: int = 0,
) -> dict:
    """Predicted seconds of each method for ``channels`` channels of m columns (see the module notes).

    Parameters
    ----------
    rates : Rates
    m : int
        Columns.
    channels : int
        Channels fitted; the one-pass method reads them together (its read
        is ``rates.bytes_per_column`` a column), the others one channel a
        pass.
    channel_bytes_per_column : int, optional
        What a column of one channel costs a multi-pass method's pass (a
        channel of another colour model reads every stored channel);
        default ``rates.bytes_per_column``.
    block_columns, pass_block_columns : int, optional
        Columns of the one-pass and of the multi-pass fit's blocks (default:
        the sample's), for the pipeline's unhidden ends: the first block's
        read or the last block's compute, whichever is shorter, once a pass.
    one_pass_width : int
        l of the one-pass method, for its finishing work on the long array
        (three M x l by l x l products at the measured GEMM rate, per channel).

    Returns
    -------
    dict
        ``{"one-pass": s, "randomized": s[, "gram": s], "read": s, "read_pass": s,
        "compute_pass": s, "one_pass_compute": s, "one_pass_finish": s}``: ``read`` is one read of the
        data (the one-pass method's), ``read_pass`` and ``compute_pass`` those of one channel's
        randomized pass, ``one_pass_compute`` the one-pass updates of every channel,
        ``one_pass_finish`` its work after the read.
    """
    per_col = rates.bytes_per_column if channel_bytes_per_column is None else channel_bytes_per_column
    w = min(m, rates.sample_columns if block_columns is None else int(block_columns))
    wp = min(m, rates.sample_columns if pass_block_columns is None else int(pass_block_columns))
    read_all = m * rates.bytes_per_column / rates.read_rate
    read_one = m * per_col / rates.read_rate
    one_compute = channels * m * rates.one_pass_seconds_per_column
    one_finish = channels * 3 * 2.0 * m * one_pass_width**2 / rates.gemm_rate
    one_ends = min(w * rates.bytes_per_column / rates.read_rate, channels * w * rates.one_pass_seconds_per_column)
    pass_ends = min(wp * per_col / rates.read_rate, wp * rates.pass_seconds_per_column)
    out = {
        "read": read_all,
        "read_pass": read_one,
        "compute_pass": m * rates.pass_seconds_per_column,
        "one_pass_compute": one_compute,
        "one_pass_finish": one_finish,
        "one-pass": max(read_all, one_compute) + one_ends + one_finish,
        "randomized": channels * RANDOMIZED_PASSES * (max(read_one, m * rates.pass_seconds_per_column) + pass_ends),
    }
    if np.isfinite(rates.gram_seconds_per_column):
        # Two passes: the Gram sum, then Z = B^T U (a randomized-like pass of width k).
        out["gram"] = channels * (
            max(read_one, m * rates.gram_seconds_per_column) + max(read_one, m * rates.pass_seconds_per_column)
        )
    return out


def choose(
    src: ColumnSource,
    k: int,
    *,
    methods=("one-pass", "randomized"),
    oversample: int | None = None,
    channel_bytes_per_column: int | None = None,
    block_columns: int | None = None,
    pass_block_columns: int | None = None,
) -> tuple[str, str, dict]:
    """The method that the measured rates predict fastest among ``methods``, why, and the numbers.

    Parameters
    ----------
    src : ColumnSource
        The data as the fit reads it (several channels: the one-pass method
        fits them from one read).
    k : int
    methods : sequence of str
        Candidates (``gram`` where its matrix fits, without ``one-pass``
        where a checkpoint is asked for).
    oversample : int, optional
    channel_bytes_per_column, block_columns, pass_block_columns : int, optional
        As :func:`predict`.

    Returns
    -------
    method : str
    reason : str
        One line with the rates and the predicted times.
    numbers : dict
        The :class:`Rates`, the predicted seconds (``predicted``), what binds
        a pass, the choice and the reason, for ``--json`` and ``info.auto``.
    """
    rates = measure(src, k, oversample=oversample, gram="gram" in methods)
    C = max(1, len(src.channels))
    times = predict(
        rates,
        src.m,
        channels=C,
        channel_bytes_per_column=channel_bytes_per_column,
        block_columns=block_columns,
        pass_block_columns=pass_block_columns,
        one_pass_width=one_pass_width(k, min(src.n, src.m), oversample=oversample),
    )
    method = min(methods, key=lambda x: times[x])
    binds = "the read" if times["read_pass"] >= times["compute_pass"] else "compute"
    reason = (
        f"measured {rates.read_rate / 1e6:.0f} MB/s of data (a sample of {rates.sample_bytes / 2**20:.1f} MiB) "
        f"and {rates.gemm_rate / 1e9:.1f} GFLOP/s; predicted "
        + ", ".join(f"{x} {times[x]:.3g} s" for x in methods)
        + f" against {times['read']:.3g} s for one read ({binds} binds a pass)"
    )
    numbers = dict(asdict(rates), predicted=times, binds=binds, chose=method, reason=reason)
    return method, reason, numbers
