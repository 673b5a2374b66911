"""Column sources: a short, wide matrix on disk (or in memory), read one column block at a time.

Every out-of-core and distributed path reads its data through a
:class:`ColumnSource`: one channel of a :class:`~linbtf.io.store.BtfStore`
(the native Zarr store), a 2-D Zarr array, a NumPy memory map or an array.
Blocks are aligned to the store's shards so that each read is one sequential
file read.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import LinbtfError, ShapeError

__all__ = ["ColumnSource", "as_source", "memory_budget", "parse_bytes"]


@dataclass
class ColumnSource:
    """An (n, m) float32 matrix read in column blocks.

    Attributes
    ----------
    n, m : int
        Rows (angle pairs) and columns (texels).
    name : str
        What it is, for messages and checkpoints.
    align : int
        Column blocks are multiples of this (the store's shard width) so that
        reads are whole shards.
    identity : str
        A stable description of the data (path, channel, shape) for checkpoints.
    """

    reader: object
    n: int
    m: int
    name: str
    align: int = 1
    identity: str = ""

    def read(self, start: int, stop: int) -> np.ndarray:
        """Columns ``start:stop`` as a C-ordered (n, stop - start) float32 array."""
        block = np.ascontiguousarray(self.reader(start, stop), dtype=np.float32)
        if block.shape != (self.n, stop - start):
            raise ShapeError(f"{self.name}: columns {start}:{stop} read as {block.shape}")
        return block

    @property
    def nbytes(self) -> int:
        """Bytes of one full pass (float32)."""
        return 4 * self.n * self.m

    def blocks(self, width: int) -> list[tuple[int, int]]:
        """``(start, stop)`` of the column blocks of ``width`` columns."""
        return [(a, min(a + width, self.m)) for a in range(0, self.m, width)]


def as_source(obj, channel: str | int | None = None) -> ColumnSource:
    """A :class:`ColumnSource` over ``obj``.

    Parameters
    ----------
    obj : BtfStore, path of a store, 2-D zarr.Array, numpy.memmap or ndarray
        For a store, ``channel`` picks the channel (default: ``logY`` if there
        is one, else the first).
    channel : str or int, optional

    Raises
    ------
    ShapeError
        Not a matrix, or no such channel.
    """
    from ..io.store import BtfStore, is_store

    if isinstance(obj, (str, os.PathLike)):
        if not is_store(obj):
            raise LinbtfError(f"{obj}: not a linbtf Zarr store (out-of-core paths read stores)")
        obj = BtfStore(obj)
    if isinstance(obj, BtfStore):
        if channel is None:
            channel = "logY" if "logY" in obj.channels else 0
        c = obj.channel_index(channel)
        arr = obj.data
        return ColumnSource(lambda a, b: arr[c, :, a:b], obj.n, obj.m, f"{obj.path}[{obj.channels[c]}]",
                            align=obj.block_columns,
                            identity=f"store:{Path(obj.path).resolve()}:{obj.channels[c]}:{obj.n}x{obj.m}")
    shape = getattr(obj, "shape", None)
    if shape is None or len(shape) != 2:
        raise ShapeError(f"an out-of-core source must be a matrix (n, m), got shape {shape}")
    n, m = (int(s) for s in shape)
    if channel is not None:
        raise ShapeError("channel= applies to stores only; pass the channel's matrix")
    shards = getattr(obj, "shards", None) or getattr(obj, "chunks", None)
    align = int(shards[1]) if isinstance(shards, tuple) and len(shards) == 2 else 1
    ident = f"{type(obj).__name__}:{getattr(obj, 'filename', None) or id(obj)}:{n}x{m}"
    return ColumnSource(lambda a, b: obj[:, a:b], n, m, f"{type(obj).__name__} {n} x {m}", align=align,
                        identity=ident)


_UNITS = {"": 1, "B": 1, "K": 2**10, "M": 2**20, "G": 2**30, "T": 2**40}


def parse_bytes(text: str | int) -> int:
    """``"2G"``, ``"512M"``, ``"1.5GiB"`` or a number of bytes, as bytes."""
    if isinstance(text, (int, np.integer)):
        return int(text)
    m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+)\s*([KMGT]?)(i?B)?\s*", str(text), re.I)
    if not m:
        raise LinbtfError(f"cannot read {text!r} as a size (e.g. 2G, 512M, 1.5GiB)")
    return int(float(m.group(1)) * _UNITS[m.group(2).upper()])


def available_memory() -> int:
    """Bytes of memory available now (``MemAvailable``; total physical memory where unknown)."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


#: Default share of the available memory that an out-of-core run plans for.
DEFAULT_MEMORY_FRACTION = 0.5


def memory_budget(memory: str | int | None = None) -> int:
    """The memory budget in bytes: ``memory`` as given, else half of what is available now."""
    if memory is None:
        return int(DEFAULT_MEMORY_FRACTION * available_memory())
    budget = parse_bytes(memory)
    if budget <= 0:
        raise LinbtfError(f"memory budget must be positive, got {memory!r}")
    return budget
