"""Column sources: a matrix on disk (or in memory), read one column block at a time.

Every out-of-core path reads its data through a :class:`ColumnSource`: one
channel of a :class:`~linbtf.io.store.BtfStore` (the native Zarr store) or
of a lazily decoded ``.btf`` file (:func:`linbtf.io.ubo.open_btf`), in the
colour model asked for (converted block by block: colour transforms act on
each texel alone), a 2-D Zarr array, a NumPy memory map or an array. Blocks
are aligned to the store's shards so that each read is one sequential file
read.
"""

from __future__ import annotations

import logging
import os
import re
from dataclasses import KW_ONLY, dataclass
from pathlib import Path

import numpy as np

from ..btf import channel_position
from ..errors import ArgumentError, FormatError, ShapeError

__all__ = ["ColumnSource", "as_source", "as_channels", "memory_budget", "parse_bytes"]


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
    view_width : int
        Blocks up to this width that lie in one shard are read as views of
        the mapped shard file, not copied (a layout-2 store's shard width;
        0: every read copies). The planner caps blocks at it.
    reader_bytes_per_column : int
        Bytes per column the reader holds for a moment beyond the block it
        returns: every channel of a block and the colour conversion's
        temporaries where a channel of another colour model is read
        (:data:`CONVERSION_BYTES` per row), which the planner counts against
        the budget for the block being read ahead.
    channels : tuple of str
        Empty: a matrix, blocks (n, w). Else the channels of a multi-channel
        source (:func:`as_channels`), blocks (C, n, w).
    read_bytes_per_column : int
        Bytes per column read from the data (0: the block's own float32
        bytes). A channel of another colour model reads every stored channel
        of the block, so it reads C times its own bytes.
    """

    reader: object
    n: int
    m: int
    name: str
    _: KW_ONLY
    align: int = 1
    identity: str = ""
    view_width: int = 0
    reader_bytes_per_column: int = 0
    channels: tuple = ()
    read_bytes_per_column: int = 0

    def read(self, start: int, stop: int) -> np.ndarray:
        """Columns ``start:stop`` as a C-ordered (n, stop - start) float32 array ((C, n, w) with channels)."""
        block = np.ascontiguousarray(self.reader(start, stop), dtype=np.float32)
        want = (len(self.channels),) * bool(self.channels) + (self.n, stop - start)
        if block.shape != want:
            raise ShapeError(f"{self.name}: columns {start}:{stop} read as {block.shape}")
        return block

    @property
    def bytes_per_column(self) -> int:
        """Bytes one column costs a pass: what is read from the data for it."""
        return self.read_bytes_per_column or 4 * self.n * max(1, len(self.channels))

    @property
    def nbytes(self) -> int:
        """Bytes of one full pass (what is read from the data)."""
        return self.bytes_per_column * self.m

    def blocks(self, width: int) -> list[tuple[int, int]]:
        """``(start, stop)`` of the column blocks of ``width`` columns."""
        return [(a, min(a + width, self.m)) for a in range(0, self.m, width)]


#: Peak bytes per row and column of :func:`linbtf.color.convert` on a (C, n, w) float32 block beyond its
#: input, rounded up (measured with tracemalloc: 14.5 for rgb to ubo2014 and to yuv).
CONVERSION_BYTES = 16


def _color_reader(read_all, have: str, want: str, c):
    """Channel ``c`` (a position, or a list of them: a (C, n, w) stack) of colour model ``want`` from blocks
    (C, n, w) in colour model ``have``."""
    from .. import color

    def read(a, b):
        block = read_all(a, b)
        if want != have:
            block = color.convert(block, have, want, axis=0)
        return block[c]

    return read


def as_source(obj, channel: str | int | None = None, *, color_model: str | None = None) -> ColumnSource:
    """A :class:`ColumnSource` over ``obj``.

    Parameters
    ----------
    obj : BtfStore, UboFile, path of a store or a .btf file, 2-D zarr.Array, numpy.memmap or ndarray
        For a store or a file, ``channel`` picks the channel (default:
        ``logY`` if there is one, else the first).
    channel : str or int, optional
    color_model : str, optional
        Store or file: the colour model the channel is taken from (e.g.
        ``"ubo2014"``, what :func:`linbtf.fit` fits); each block is read in
        all channels and converted. Default: the stored channels as they are.

    Raises
    ------
    ShapeError
        Not a matrix, or no such channel.
    FormatError
        A path that is neither a store nor a .btf file.
    """
    return _source(obj, None if channel is None else [channel], color_model, several=False)


def as_channels(obj, *, channels=None, color_model: str | None = None) -> ColumnSource:
    """A multi-channel :class:`ColumnSource` of a store or ``.btf``: blocks (C, n, w), each read (and
    converted to ``color_model``) once for all its channels.

    Parameters
    ----------
    obj : BtfStore, UboFile or path of a store or a .btf file
    channels : sequence of str or int, optional
        Default: every channel of the colour model.
    color_model : str, optional
        As :func:`as_source`.

    Raises
    ------
    ShapeError
        No such channel, or not a store or a file.
    """
    src = _source(obj, None if channels is None else list(channels), color_model, several=True)
    if not src.channels:
        raise ShapeError(f"{src.name}: several channels are read from a store or a .btf file, not a matrix")
    return src


def _source(obj, channels, color_model, *, several: bool) -> ColumnSource:
    """The one home of :func:`as_source` (one channel, blocks (n, w)) and :func:`as_channels` (blocks (C, n, w))."""
    from ..io.store import STORE_LAYOUT, BtfStore, is_store
    from ..io.ubo import UboFile, is_ubo, open_btf

    if isinstance(obj, (str, os.PathLike)):
        if is_store(obj):
            obj = BtfStore(obj)
        elif is_ubo(obj):
            obj = open_btf(obj)
        else:
            raise FormatError(f"{obj}: neither a linbtf Zarr store nor a .btf file (out-of-core paths read those)")

    def picked(names, label):
        chans = channels or (list(names) if several else ["logY" if "logY" in names else 0])
        cs = [channel_position(names, ch, label) for ch in chans]
        return cs, (cs if several else cs[0]), tuple(names[c] for c in cs)

    if isinstance(obj, BtfStore):
        st = obj
        names, have = st.channels, st.color_model
        want = have if color_model in (None, have) or have == "custom" else color_model
        if want != have:
            from ..color import COLOR_MODELS

            names = COLOR_MODELS[want]
        cs, sel, chosen = picked(names, str(st.path))
        C = len(st.channels)
        if want == have and not several:

            def reader(a, b):
                return st.columns(sel, a, b)
        elif want == have:

            def reader(a, b):
                return np.stack([st.columns(c, a, b) for c in cs])
        else:
            reader = _color_reader(lambda a, b: np.stack([st.columns(i, a, b) for i in range(C)]), have, want, sel)
        if st.layout < STORE_LAYOUT:
            logging.getLogger("linbtf.scale").warning(
                "%s: store layout %d reads through zarr's decoder, more than ten times slower per pass than "
                "layout %d; `linbtf convert %s NEW.zarr` rewrites it",
                st.path,
                st.layout,
                STORE_LAYOUT,
                st.path,
            )
        label = ",".join(chosen)
        return ColumnSource(
            reader,
            st.n,
            st.m,
            f"{st.path}[{label}]",
            align=st.block_columns,
            identity=f"store:{Path(st.path).resolve()}:{want}:{label}:{st.n}x{st.m}",
            view_width=st.block_columns if want == have and st.zero_copy and not several else 0,
            reader_bytes_per_column=0 if want == have else (4 * C + CONVERSION_BYTES) * st.n,
            channels=chosen if several else (),
            read_bytes_per_column=4 * st.n * (len(cs) if want == have else C),
        )
    if isinstance(obj, UboFile):
        from ..color import COLOR_MODELS

        f = obj
        full = f.stored_color_model is not None and tuple(f.channel_names) == COLOR_MODELS[f.stored_color_model]
        have = f.stored_color_model if full else ("rgb" if f.decodable else "custom")
        names = f.channel_names if have == "custom" else None
        want = have if color_model is None or have == "custom" else color_model

        names = names or COLOR_MODELS[want]
        cs, sel, chosen = picked(names, str(f.path))

        def read_all(a, b):
            stored = f.stored(None, slice(a, b))
            if not full and have == "rgb":
                from ..color import decode_ubo_rgb

                stored = decode_ubo_rgb(stored, f.color_model_id, mean=f.color_mean, matrix=f.color_matrix, axis=0)
            return np.asarray(stored, dtype=np.float32)

        label = ",".join(chosen)
        # Every channel of the block as stored and decoded, then the conversion (the decode's own
        # temporaries counted as one more copy of the block: not measured separately).
        return ColumnSource(
            _color_reader(read_all, have, want, sel),
            f.n,
            f.m,
            f"{f.path}[{label}]",
            identity=f"btf:{Path(f.path).resolve()}:{want}:{label}:{f.n}x{f.m}",
            reader_bytes_per_column=(2 * 4 * f.C + CONVERSION_BYTES) * f.n,
            channels=chosen if several else (),
            read_bytes_per_column=4 * f.C * f.n,
        )
    shape = getattr(obj, "shape", None)
    if several:
        raise ShapeError(f"several channels are read from a store or a .btf file, got {type(obj).__name__}")
    if shape is None or len(shape) != 2:
        raise ShapeError(f"an out-of-core source must be a matrix (n, m), got shape {shape}")
    n, m = (int(s) for s in shape)
    if channels is not None or color_model is not None:
        raise ShapeError("channel= and color_model= apply to stores and files only; pass the channel's matrix")
    shards = getattr(obj, "shards", None) or getattr(obj, "chunks", None)
    align = int(shards[1]) if isinstance(shards, tuple) and len(shards) == 2 else 1
    ident = f"{type(obj).__name__}:{getattr(obj, 'filename', None) or id(obj)}:{n}x{m}"
    return ColumnSource(lambda a, b: obj[:, a:b], n, m, f"{type(obj).__name__} {n} x {m}", align=align, identity=ident)


_UNITS = {"": 1, "B": 1, "K": 2**10, "M": 2**20, "G": 2**30, "T": 2**40}


def parse_bytes(text: str | int) -> int:
    """``"2G"``, ``"512M"``, ``"1.5GiB"`` or a number of bytes, as bytes."""
    if isinstance(text, (int, np.integer)):
        return int(text)
    m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+)\s*([KMGT]?)(i?B)?\s*", str(text), re.I)
    if not m:
        raise ArgumentError(f"cannot read {text!r} as a size (e.g. 2G, 512M, 1.5GiB)")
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
        raise ArgumentError(f"memory budget must be positive, got {memory!r}")
    return budget
