"""linbtf's native chunked store: BTFs, models and bases as Zarr v3 groups.

Layout: a Zarr v3 group (a directory, conventionally ``*.zarr``) whose
attribute ``linbtf`` holds the same header as the ``.npz`` container
(:func:`linbtf.io.npz.encode`: format, version, kind, library version,
sampling, spatial shape, channels, colour model, provenance), and one array
per entry of that container: ``data`` (C, n, m) float32 for a BTF, ``U{i}``,
``S{i}``, ``V{i}`` per channel of a model, ``U`` and ``S`` of a basis, and the
sampling's ``light`` and ``view`` (n, 3).

Chunking of ``data`` (store layout 2, header field ``store_layout``): shards
that span every row and as many columns as make about 64 MiB, each holding
inner chunks of the shard's full width and as many rows as make about
256 KiB. The inner chunks of a shard are stored in row order, so the bytes
of a shard file (before its index) *are* the (rows, width) column block in C
order: the column-block passes of the out-of-core SVD (:mod:`linbtf.scale`)
map a shard file and multiply it where it lies in the page cache, without
decoding or copying it (:meth:`BtfStore.columns`), and one image (a row)
costs one inner chunk per shard. No compression: measured float32 BTF values
compress poorly and the passes are bound by read throughput. Stores of
layout 1 (square 256 x 256 inner chunks, what earlier versions wrote) read as
before, through zarr's own decoder, more than ten times slower per pass;
``linbtf convert OLD.zarr NEW.zarr`` rewrites one in layout 2.

Writes are atomic for a whole store: everything goes to a hidden sibling
directory, the header is written last with ``complete: true``, and the
directory is renamed into place. A store without that mark (an interrupted
write) is refused by every reader.

References
----------
Zarr v3 specification, https://zarr-specs.readthedocs.io/en/latest/v3/core/
(sharding codec: https://zarr-specs.readthedocs.io/en/latest/v3/codecs/sharding-indexed/).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from .._atomic import atomic_directory
from ..basis import Basis
from ..btf import Btf, BtfLike
from ..errors import FormatError, MissingDependencyError, NonFiniteError, ShapeError
from ..model import LinearModel
from ..sampling import Sampling
from .npz import FORMAT, VERSION, btf_header, decode, encode

__all__ = [
    "write_store",
    "read_store",
    "open_store",
    "is_store",
    "create_btf_store",
    "copy_btf_store",
    "BtfStore",
    "BtfStoreWriter",
    "data_chunks",
]

_ATTR = "linbtf"
#: Layout of ``data`` that this module writes (header field ``store_layout``; absent means 1).
STORE_LAYOUT = 2
#: Columns of a shard are a multiple of this (unless the whole matrix is narrower).
COLUMN_ALIGN = 256
#: Target bytes per inner chunk: what reading one image (a row) costs per shard.
INNER_BYTES = 256 * 2**10
#: Target bytes per shard file of ``data``.
SHARD_BYTES = 64 * 2**20


def _zarr():
    try:
        import zarr
    except ImportError as exc:  # pragma: no cover - zarr is a dependency
        raise ImportError("the native store needs zarr>=3: pip install 'zarr>=3'") from exc
    return zarr


def data_chunks(n: int, m: int, *, itemsize: int = 4) -> tuple[tuple[int, int], tuple[int, int]]:
    """Inner chunk and shard shape of an (n, m) channel of ``data`` (layout 2).

    Returns
    -------
    chunk : (int, int)
        The shard's full width, and as many rows as make about
        :data:`INNER_BYTES` (at least one, at most n).
    shard : (int, int)
        Every row (rounded up to whole inner chunks) and a multiple of
        :data:`COLUMN_ALIGN` columns making about :data:`SHARD_BYTES`; all m
        columns where that is fewer.
    """
    cols = max(COLUMN_ALIGN, (SHARD_BYTES // (n * itemsize)) // COLUMN_ALIGN * COLUMN_ALIGN)
    cols = min(cols, m)
    rows_per_chunk = max(1, min(n, INNER_BYTES // (cols * itemsize)))
    rows = math.ceil(n / rows_per_chunk) * rows_per_chunk
    return (rows_per_chunk, cols), (rows, cols)


def is_store(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a directory holding a Zarr v3 group with a linbtf header."""
    meta = Path(path) / "zarr.json"
    if not meta.is_file():
        return False
    try:
        doc = json.loads(meta.read_text("utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return False
    return isinstance(doc, dict) and doc.get("node_type") == "group" and _ATTR in doc.get("attributes", {})


def _open_group(path: Path):
    """The group at ``path`` and its validated header; a `FormatError` naming what is wrong."""
    if not (path / "zarr.json").is_file():
        raise FormatError(f"{path}: not a Zarr store (no zarr.json)")
    if not is_store(path):
        raise FormatError(f"{path}: a Zarr store without a linbtf header (attribute {_ATTR!r})")
    zarr = _zarr()
    try:
        group = zarr.open_group(str(path), mode="r")
    except Exception as exc:  # zarr raises many types for a damaged store
        raise FormatError(f"{path}: cannot open the Zarr group ({exc})") from None
    header = group.attrs[_ATTR]
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise FormatError(f"{path}: header field 'format' is not {FORMAT!r}")
    if header.get("version") != VERSION:
        raise FormatError(f"{path}: unsupported format version {header.get('version')!r}")
    if header.get("complete") is not True:
        raise FormatError(f"{path}: incomplete store (an interrupted write); header field 'complete' is not set")
    return group, header


class _Fields:
    """A Zarr group seen as the name -> array mapping that :func:`linbtf.io.npz.decode` reads."""

    def __init__(self, group, path: Path):
        self._group, self._path = group, path
        try:
            self.files = list(group.array_keys())
        except Exception as exc:  # a damaged array zarr.json
            raise FormatError(f"{path}: an array's metadata (zarr.json) cannot be read ({exc})") from None

    def __contains__(self, key) -> bool:
        return key in self.files

    def __getitem__(self, key) -> np.ndarray:
        try:
            return np.asarray(self._group[key][...])
        except Exception as exc:
            raise FormatError(f"{self._damaged(key) or self._path}: array {key!r} cannot be read ({exc})") from None

    def _damaged(self, key) -> str | None:
        """The first chunk (shard) file of ``key`` that does not read, found one chunk at a time after a failure."""
        import itertools

        try:
            arr = self._group[key]
            grid = [math.ceil(n / c) for n, c in zip(arr.shape, arr.shards or arr.chunks)]
            step = arr.shards or arr.chunks
        except Exception:
            return None
        for idx in itertools.product(*(range(g) for g in grid)):
            sl = tuple(slice(i * c, (i + 1) * c) for i, c in zip(idx, step))
            try:
                arr[sl]
            except Exception:
                return f"{self._path / key / 'c' / '/'.join(map(str, idx))} (chunk {idx})"
        return None


def _sampling_of(group, path: Path, header) -> Sampling:
    f = _Fields(group, path)
    for key in ("light", "view"):
        if key not in f:
            raise FormatError(f"{path}: missing array {key!r}")
    sh = header["sampling"]
    return Sampling(f["light"], f["view"], grid=sh["grid"], name=sh["name"])


class BtfStore(BtfLike):
    """A BTF in a store, opened lazily: metadata now, values block by block.

    ``n``, ``m``, ``C``, ``height``, ``width`` and :meth:`channel_index` are
    those of :class:`~linbtf.btf.BtfLike`, the protocol it shares with
    :class:`~linbtf.btf.Btf` and the ``.btf`` handle.

    Attributes
    ----------
    path : Path
    sampling : Sampling
    shape : (int, int)
        Texture height and width; m = h * w.
    channels : tuple of str
    color_model, name : str
    meta : dict
    data : zarr.Array
        (C, n, m) float32, chunked as :func:`data_chunks` says.
    layout : int
        The store layout (2 for stores this version writes; 1 for older ones,
        read through zarr's decoder).
    """

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        group, header = _open_group(self.path)
        if header.get("kind") != "btf":
            raise FormatError(f"{self.path}: holds a {header.get('kind')!r}, not a BTF")
        try:
            if "data" not in group.array_keys():
                raise FormatError(f"{self.path}: missing array 'data'")
            self.data = group["data"]
        except FormatError:
            raise
        except Exception as exc:  # a damaged data/zarr.json: zarr raises JSON, Unicode, Key errors
            raise FormatError(f"{self.path / 'data' / 'zarr.json'}: array 'data' cannot be opened ({exc})") from None
        self.sampling = _sampling_of(group, self.path, header)
        self.shape = tuple(header["shape"])
        self.channels = tuple(header["channels"])
        self.color_model = header["color_model"]
        self.name = header["name"]
        self.meta = header.get("meta", {})
        self.layout = int(header.get("store_layout", 1))
        C, n, m = self.data.shape
        if (C, n, m) != (len(self.channels), self.sampling.n, self.shape[0] * self.shape[1]):
            raise FormatError(
                f"{self.path}: array 'data' is {self.data.shape}, the header says "
                f"{len(self.channels)} channels x {self.sampling.n} angle pairs x "
                f"{self.shape[0]} x {self.shape[1]} texels"
            )

    @property
    def label(self) -> str:
        """How error messages name the store: its path."""
        return str(self.path)

    @property
    def nbytes(self) -> int:
        """Bytes of the values, all channels."""
        return int(np.prod(self.data.shape)) * self.data.dtype.itemsize

    @property
    def block_columns(self) -> int:
        """Columns per shard: the natural width of a column block."""
        return int(self.data.shards[2]) if self.data.shards else int(self.data.chunks[2])

    def columns(self, channel: str | int, start: int, stop: int) -> np.ndarray:
        """Columns ``start:stop`` of one channel as an (n, stop - start) float32 array.

        Within one shard of a layout-2 store the result is a read-only view
        of the shard file mapped into memory (no copy: the product that uses
        it reads the page cache directly; the mapping is populated when
        made, so the prefetching thread also does the disk reads). Across
        shards, each shard is copied into the result once. Other layouts read
        one shard at a time through zarr, so that at most one shard buffer is
        held besides the result.
        """
        c = self.channel_index(channel)
        if not 0 <= start <= stop <= self.m:
            raise ShapeError(f"{self.path}: columns {start}:{stop} outside 0:{self.m}")
        width = self.block_columns
        first, last = start // width, max(start, stop - 1) // width
        if first == last and stop > start:
            return self._shard(c, first)[:, start - first * width : stop - first * width]
        out = np.empty((self.n, stop - start), dtype=np.float32)
        for si in range(first, last + 1):
            a, b = max(start, si * width), min(stop, (si + 1) * width)
            if a < b:
                out[:, a - start : b - start] = self._shard(c, si)[:, a - si * width : b - si * width]
        return out

    def _shard_file(self, c: int, si: int) -> Path:
        return self.path / "data" / "c" / str(c) / "0" / str(si)

    def _damaged(self, c: int, si: int, why) -> FormatError:
        a, b = si * self.block_columns, min(self.m, (si + 1) * self.block_columns)
        return FormatError(
            f"{self._shard_file(c, si)}: damaged shard of channel {self.channels[c]!r} (columns {a}..{b - 1}): {why}"
        )

    def _shard(self, c: int, si: int) -> np.ndarray:
        """Shard ``si`` of channel ``c``: (n, valid columns), a mapped view where the layout allows."""
        if self._mappable():
            return self._mapped_shard(c, si)
        a, b = si * self.block_columns, min(self.m, (si + 1) * self.block_columns)
        try:
            return self.data[c, :, a:b]
        except Exception as exc:  # zarr raises ValueError, OSError, ... for damaged chunks
            raise self._damaged(c, si, exc) from None

    @property
    def zero_copy(self) -> bool:
        """Whether :meth:`columns` within one shard returns a view of the mapped shard file (layout 2)."""
        return self._mappable()

    def _mappable(self) -> bool:
        """Whether shards are layout 2 as this module writes it, so that a shard file is its block.

        That is: the sharding codec alone, uncompressed little-endian float32
        inner chunks as wide as the shard, the index at the end as
        little-endian uint64 (offset, nbytes) pairs plus a CRC32C, the default
        chunk keys. Anything else (a store edited by other tools, layout 1)
        reads through zarr.
        """
        import mmap

        if hasattr(self, "_can_map"):
            return self._can_map
        self._can_map: bool = False
        if not hasattr(mmap, "PROT_READ"):  # no POSIX mmap (Windows): zarr's reader
            return False
        try:
            meta = json.loads((self.path / "data" / "zarr.json").read_text("utf-8"))
            (shard_codec,) = meta["codecs"]
            cfg = shard_codec["configuration"]
            inner, shard = cfg["chunk_shape"], meta["chunk_grid"]["configuration"]["chunk_shape"]
            self._can_map = (
                self.layout >= 2
                and shard_codec["name"] == "sharding_indexed"
                and cfg["codecs"] == [{"name": "bytes", "configuration": {"endian": "little"}}]
                and cfg["index_codecs"]
                == [{"name": "bytes", "configuration": {"endian": "little"}}, {"name": "crc32c"}]
                and cfg.get("index_location", "end") == "end"
                and meta["data_type"] == "float32"
                and meta["chunk_key_encoding"] == {"name": "default", "configuration": {"separator": "/"}}
                and inner[0] == shard[0] == 1
                and inner[2] == shard[2] == self.block_columns
                and shard[1] % inner[1] == 0
                and shard[1] >= self.n
            )
            self._inner_rows, self._shard_rows = int(inner[1]), int(shard[1])
        except (OSError, KeyError, TypeError, ValueError):
            pass
        return self._can_map

    def _mapped_shard(self, c: int, si: int) -> np.ndarray:
        """The shard file mapped read-only (MAP_POPULATE) and viewed as its (n, valid columns) block.

        The index is checked as zarr's reader checks it (its CRC32C) and must
        say what layout 2 writes: inner chunk i at byte i * chunk bytes, all
        present. A shard whose inner chunks zarr stored otherwise (e.g. one
        left out as all fill value) reads through zarr.
        """
        import mmap

        import google_crc32c  # a zarr dependency: the checksum zarr's own reader verifies

        width = self.block_columns
        chunks = self._shard_rows // self._inner_rows
        chunk_bytes = 4 * self._inner_rows * width
        tail = 16 * chunks + 4
        f = self._shard_file(c, si)
        try:
            fd = os.open(f, os.O_RDONLY)
        except FileNotFoundError:  # never written: the fill value, as zarr reads it
            return np.full((self.n, min(self.m, (si + 1) * width) - si * width), np.nan, np.float32)
        try:
            size = os.fstat(fd).st_size
            if size < tail:
                raise self._damaged(c, si, f"{size} bytes, shorter than its chunk index")
            with open(fd, "rb", closefd=False) as fh:
                fh.seek(size - tail)
                index_bytes = fh.read(tail)
            if np.uint32(google_crc32c.value(index_bytes[:-4])).tobytes() != index_bytes[-4:]:
                raise self._damaged(c, si, "the checksum of its chunk index does not match")
            index = np.frombuffer(index_bytes, dtype="<u8", count=2 * chunks).reshape(chunks, 2)
            if size != chunks * chunk_bytes + tail or not (
                np.array_equal(index[:, 0], np.arange(chunks, dtype=np.uint64) * chunk_bytes)
                and (index[:, 1] == chunk_bytes).all()
            ):
                a, b = si * width, min(self.m, (si + 1) * width)
                try:
                    return self.data[c, :, a:b]
                except Exception as exc:
                    raise self._damaged(c, si, exc) from None
            mm = mmap.mmap(
                fd, chunks * chunk_bytes, flags=mmap.MAP_SHARED | getattr(mmap, "MAP_POPULATE", 0), prot=mmap.PROT_READ
            )
        finally:
            os.close(fd)
        block = np.frombuffer(mm, dtype="<f4", count=self.n * width).reshape(self.n, width)
        return block[:, : min(self.m, (si + 1) * width) - si * width]

    def blocks(self, channel: str | int, *, width: int | None = None) -> Iterator[tuple[int, int]]:
        """``(start, stop)`` of consecutive column blocks, ``width`` (default a shard) each."""
        width = width or self.block_columns
        for start in range(0, self.m, width):
            yield start, min(start + width, self.m)

    def dask(self, channel: str | int | None = None):
        """The values as a dask array, (n, m) for one channel or (C, n, m), one chunk per shard."""
        try:
            import dask.array as da
        except ImportError:
            raise MissingDependencyError(f"{self.path}: a dask array needs dask: pip install 'linbtf[dask]'") from None

        arr = da.from_zarr(self.data, chunks=(1, self.n, self.block_columns))
        return arr if channel is None else arr[self.channel_index(channel)]

    def to_btf(self) -> Btf:
        """The whole BTF in memory."""
        return Btf(
            np.asarray(self.data[...]),
            sampling=self.sampling,
            shape=self.shape,
            channels=self.channels,
            color_model=self.color_model,
            name=self.name,
            meta=self.meta,
        )

    def __repr__(self) -> str:
        return (
            f"BtfStore({str(self.path)!r}, {self.name!r}, {len(self.channels)} x {self.n} x {self.m}, "
            f"{self.nbytes / 2**30:.2f} GiB)"
        )


def open_store(path: str | os.PathLike) -> BtfStore | LinearModel | Basis:
    """Open a store: a lazy :class:`BtfStore` for a BTF, the object itself for a model or a basis."""
    path = Path(path)
    group, header = _open_group(path)
    if header.get("kind") == "btf":
        return BtfStore(path)
    return _decode_group(group, path, header)


def _decode_group(group, path: Path, header):
    try:
        return decode(_Fields(group, path), path, header)
    except KeyError as exc:
        raise FormatError(f"{path}: header lacks the field {exc.args[0]!r}") from None
    except NonFiniteError as exc:  # values that are NaN/Inf: the store's content, not its format
        raise NonFiniteError(f"{path}: {exc}") from None
    except ValueError as exc:
        if isinstance(exc, FormatError):
            raise
        raise FormatError(f"{path}: {exc}") from None


def read_store(path: str | os.PathLike) -> Btf | LinearModel | Basis:
    """Read a whole store into memory: a :class:`~linbtf.btf.Btf`, a model or a basis.

    Raises
    ------
    FormatError
        Not a linbtf store, an interrupted write, a missing array or header
        field, or shapes that disagree; the message names the store and field.
    NonFiniteError
        Values that are NaN or Inf (the message names the store and the first entry).
    """
    path = Path(path)
    group, header = _open_group(path)
    return _decode_group(group, path, header)


def _finish(group, header: dict) -> None:
    """Write the header last, marked complete, and flush it."""
    group.attrs[_ATTR] = dict(header, complete=True)


def write_store(path: str | os.PathLike, obj: Btf | LinearModel | Basis) -> Path:
    """Write a BTF, a model or a basis as a store at ``path``, atomically.

    Returns
    -------
    Path
        The written path.
    """
    path = Path(path)
    header, arrays = encode(obj)
    header["store_layout"] = STORE_LAYOUT
    zarr = _zarr()
    with atomic_directory(path) as tmp:
        group = zarr.open_group(str(tmp), mode="w", zarr_format=3)
        for key, value in arrays.items():
            value = np.ascontiguousarray(value)
            if key == "data":
                (cr, cc), (sr, sc) = data_chunks(value.shape[1], value.shape[2], itemsize=value.dtype.itemsize)
                arr = group.create_array(
                    key,
                    shape=value.shape,
                    dtype=value.dtype,
                    chunks=(1, cr, cc),
                    shards=(1, sr, sc),
                    compressors=None,
                    fill_value=np.nan,
                )
            else:
                arr = group.create_array(key, shape=value.shape, dtype=value.dtype, compressors=None)
            arr[...] = value
        _finish(group, header)
    return path


class BtfStoreWriter:
    """A BTF store being written column block by column block (see :func:`create_btf_store`).

    Attributes
    ----------
    data : zarr.Array
        (C, n, m) float32, NaN until written.
    block_columns : int
        Columns per shard; blocks aligned to it are written without rereading.
    """

    def __init__(self, group, header: dict, n: int, m: int, C: int):
        self._group, self._header = group, header
        (cr, cc), (sr, sc) = data_chunks(n, m)
        self.data = group.create_array(
            "data",
            shape=(C, n, m),
            dtype=np.float32,
            chunks=(1, cr, cc),
            shards=(1, sr, sc),
            compressors=None,
            fill_value=np.nan,
        )
        self.block_columns = sc
        self.shape = (C, n, m)

    def write_columns(self, start: int, block: np.ndarray) -> None:
        """Store ``block`` ((C, n, b) or (n, b) for one channel) as columns ``start:start + b``."""
        block = np.asarray(block, dtype=np.float32)
        C, n, m = self.shape
        if block.ndim == 2:
            block = block[None]
        if block.shape[:2] != (C, n) or not 0 <= start <= m - block.shape[2]:
            raise ShapeError(f"block of shape {block.shape} at column {start} does not fit a {C} x {n} x {m} BTF")
        if not np.isfinite(block).all():
            raise NonFiniteError(f"block at column {start} holds NaN or infinite values")
        self.data[:, :, start : start + block.shape[2]] = block


def create_btf_store(
    path: str | os.PathLike,
    sampling: Sampling,
    shape: tuple[int, int],
    *,
    channels=("Y",),
    color_model: str = "rgb",
    name: str = "btf",
    meta: dict | None = None,
):
    """Write a BTF store larger than memory: a context manager yielding a :class:`BtfStoreWriter`.

    The store appears at ``path`` only when the block exits without an
    exception and every column has been written (a `ShapeError` otherwise).

    Examples
    --------
    >>> with create_btf_store("big.zarr", sampling, (h, w), channels=("logY",)) as w:  # doctest: +SKIP
    ...     for start in range(0, h * w, w.block_columns):
    ...         w.write_columns(start, make_block(start))
    """
    return _create(Path(path), sampling, tuple(shape), tuple(channels), color_model, name, meta or {})


@contextlib.contextmanager
def _create(path, sampling, shape, channels, color_model, name, meta):
    zarr = _zarr()
    if len(shape) != 2 or min(shape) < 1:
        raise ShapeError(f"spatial shape must be (h, w) with h, w >= 1, got {shape}")
    n, m = sampling.n, shape[0] * shape[1]
    header = btf_header(sampling, shape, channels, color_model, name, meta)
    header["store_layout"] = STORE_LAYOUT
    with atomic_directory(path) as tmp:
        group = zarr.open_group(str(tmp), mode="w", zarr_format=3)
        for key, value in (("light", sampling.light), ("view", sampling.view)):
            group.create_array(key, shape=value.shape, dtype=value.dtype, compressors=None)[...] = value
        writer = BtfStoreWriter(group, header, n, m, len(channels))
        yield writer
        # A column never written still holds the fill value: refuse to publish it.
        for start in range(0, m, writer.block_columns):
            stop = min(start + writer.block_columns, m)
            if np.isnan(np.asarray(writer.data[:, :1, start:stop])).any():
                raise ShapeError(f"{path}: columns {start}..{stop - 1} were never written")
        _finish(group, header)


def copy_btf_store(source: BtfStore | str | os.PathLike, target: str | os.PathLike, *, progress: bool = False) -> Path:
    """Rewrite a BTF store in the current layout (:data:`STORE_LAYOUT`), a shard at a time (any size).

    What ``linbtf convert OLD.zarr NEW.zarr`` does for a BTF store, e.g. to
    give a layout-1 store the mapped reads of layout 2. Values, sampling,
    channels, colour model, name and meta are kept exactly.

    Returns
    -------
    Path
        The written target.
    """
    from tqdm.auto import tqdm

    st = source if isinstance(source, BtfStore) else BtfStore(source)
    with create_btf_store(
        target, st.sampling, st.shape, channels=st.channels, color_model=st.color_model, name=st.name, meta=st.meta
    ) as w:
        width = w.block_columns
        for a in tqdm(range(0, st.m, width), desc="convert", unit="shard", disable=not progress):
            b = min(st.m, a + width)
            w.write_columns(a, np.stack([st.columns(c, a, b) for c in range(len(st.channels))]))
    return Path(target)
