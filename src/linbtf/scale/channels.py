"""Every channel of a store or a ``.btf`` fitted from one read: the one-pass method over a multi-channel source.

A channel of another colour model than the stored one (the paper's log Y,
U/Y, V/Y of an RGB store) is computed from every stored channel of a block,
so fitting the channels one after another reads the data once per channel
even with the one-pass method. :func:`svd_channels` reads each column block
once (:func:`~linbtf.scale.source.as_channels`: all its channels, converted
once) and feeds each channel's incremental SVD from it
(:func:`~linbtf.linalg.algorithms.one_pass_svds`, through
:meth:`~linbtf.scale.blocks.BlockPasses.stream_channels`), so the factors
are those of the one-pass method run channel by channel, and the fit's
``bytes_read`` is the data's size once. With a ``client`` the chunks are
read (and converted) on a dask cluster, every channel of a chunk at once
(:func:`linbtf.scale.distributed.channel_passes`), and the updates run here:
the same plan and the same factors.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import time

from ..errors import ArgumentError, ShapeError
from ..io.store import BtfStore, is_store
from ..linalg.algorithms import one_pass_svds
from ..linalg.svd import oriented
from .blocks import BlockPasses
from .outofcore import float32_result, prepare
from .source import ColumnSource, as_channels, memory_budget

__all__ = ["svd_channels"]


def svd_channels(
    source,
    k: int,
    *,
    channels=None,
    color_model: str | None = None,
    memory=None,
    oversample: int | None = None,
    progress: bool = True,
    rates: dict | None = None,
    client=None,
) -> dict:
    """Rank-k one-pass SVDs of several channels, every column block read once for all of them.

    Parameters
    ----------
    source : BtfStore, UboFile, path of a store or .btf, or a multi-channel ColumnSource
    k : int
        Rank, 1 <= k <= min(n, m).
    channels : sequence of str, optional
        Default: every channel of the colour model.
    color_model : str, optional
        As :func:`linbtf.scale.source.as_channels`.
    memory : int or str, optional
        The budget for all channels together (each channel's state and its
        share of the block are planned in budget / C).
    oversample : int, optional
        l - k of the one-pass method.
    progress : bool
    rates : dict, optional
        What ``auto`` measured (:func:`linbtf.scale.rates.choose`), recorded
        in each channel's ``info.auto``; the sample's bytes are counted in
        ``bytes_read``.
    client : distributed.Client, optional
        Read a store's chunks on this cluster (every channel of a chunk
        computed, and converted, on a worker once), the updates run here
        (:func:`linbtf.scale.distributed.channel_passes`); the same plan, so
        the same factors as in this process to float32 rounding.

    Returns
    -------
    dict
        Channel name -> :class:`~linbtf.linalg.svd.SvdResult` (float32), in
        the source's order. Each ``info`` is an
        :class:`~linbtf.scale.outofcore.OutOfCoreInfo` with ``passes`` 1,
        ``read_shared_by`` C and its share of the read in ``bytes_read``
        (they sum to the bytes read).
    """
    t0 = time.perf_counter()
    if client is not None and not (
        isinstance(source, BtfStore) or (isinstance(source, (str, os.PathLike)) and is_store(source))
    ):
        raise ShapeError(
            f"{getattr(source, 'path', source)}: a cluster reads Zarr stores; convert it first "
            "(linbtf convert FILE STORE.zarr)"
        )
    src = (
        source if isinstance(source, ColumnSource) else as_channels(source, channels=channels, color_model=color_model)
    )
    if not src.channels:
        raise ArgumentError("svd_channels reads a multi-channel source (linbtf.scale.source.as_channels)")
    C = len(src.channels)
    budget = memory_budget(memory)
    k, info = prepare(
        src.n,
        src.m,
        k,
        "one-pass",
        budget // C,
        oversample,
        "auto",
        "USV",
        src.align,
        reader_per_column=src.reader_bytes_per_column // C,
    )
    info.memory_budget, info.planned_bytes = budget, C * info.planned_bytes
    info.reason = f"every channel ({', '.join(src.channels)}) from one read of each block"
    if rates is not None:
        info.reason = f"{rates['reason']}; {info.reason}"
        info.bytes_read += rates["sample_bytes"]
    passes: contextlib.AbstractContextManager
    if client is None:
        passes = BlockPasses(src, info.block_columns, info, progress=progress, transpose=False)
    else:
        from .distributed import channel_passes

        passes = contextlib.nullcontext(channel_passes(client, source, src.channels, color_model, info))
    with passes as op:
        states = one_pass_svds(op, k, oversample=oversample)
        fits = [oriented(op, *factors) for factors, _ in states], [err for _, err in states]
    out = {}
    share, extra = divmod(info.bytes_read, C)
    for c, (ch, (U, S, V, norm2), err) in enumerate(zip(src.channels, *fits)):
        ci = dataclasses.replace(
            info,
            error_estimate=err,
            history=[err],
            bytes_read=share + (extra if c == 0 else 0),
            read_shared_by=C,
            pass_seconds=list(info.pass_seconds),
            auto=None if rates is None else dict(rates),
        )
        out[ch] = float32_result(U, S, V, norm2, ci, t0)
    return out


def fit_channels(st, k: int, channels, *, color_model, method: str, memory=None, oversample=None, progress=True):
    """The one-read fit of :func:`linbtf.scale.database.fit_store`: ``(results, method, auto)``.

    ``method="one-pass"``: every channel from one read (:func:`svd_channels`).
    ``"auto"``: the measured choice between that and the multi-pass method
    run channel by channel (:func:`linbtf.scale.outofcore.measured_choice`);
    where the multi-pass method wins, ``results`` is None and ``method`` names
    it for the per-channel fits, ``auto`` holds what was measured (its sample's
    bytes are the caller's to count).
    """
    from ..linalg.kernels import check_rank
    from .outofcore import measured_choice
    from .source import as_source

    src = as_channels(st, channels=channels, color_model=color_model)
    auto = None
    if method == "auto":
        one = as_source(st, src.channels[0], color_model=color_model)
        method, auto = measured_choice(
            src,
            check_rank(k, (src.n, src.m), name="rank"),  # before the sample is read
            memory=memory,
            oversample=oversample,
            channels=len(src.channels),
            channel_bytes_per_column=one.bytes_per_column,
        )
    if method != "one-pass":
        return None, method, auto
    return svd_channels(src, k, memory=memory, oversample=oversample, progress=progress, rates=auto), method, auto
