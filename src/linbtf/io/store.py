"""linbtf's native chunked store: BTFs, models and bases as Zarr v3 groups.

Layout: a Zarr v3 group (a directory, conventionally ``*.zarr``) whose
attribute ``linbtf`` holds the same header as the ``.npz`` container
(:func:`linbtf.io.npz.encode`: format, version, kind, library version,
sampling, spatial shape, channels, colour model, provenance), and one array
per entry of that container: ``data`` (C, n, m) float32 for a BTF, ``U{i}``,
``S{i}``, ``V{i}`` per channel of a model, ``U`` and ``S`` of a basis, and the
sampling's ``light`` and ``view`` (n, 3).

Chunking of ``data``: square inner chunks of 256 x 256 values (256 KiB), so
that one image (a row) and one ABRDF (a column) cost the same, grouped into
shards that span every row and as many columns as make about 64 MiB, so that
the column-block passes of the out-of-core SVD (:mod:`linbtf.scale`) read whole
shard files sequentially. No compression by default: measured float32 BTF
values compress poorly and the passes are bound by read throughput.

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
from ..errors import FormatError, NonFiniteError, ShapeError
from ..model import LinearModel
from ..sampling import Sampling
from .npz import FORMAT, VERSION, btf_header, decode, encode

__all__ = ["write_store", "read_store", "open_store", "is_store", "create_btf_store", "BtfStore",
           "BtfStoreWriter", "data_chunks"]

_ATTR = "linbtf"
#: Inner chunk side (values); a row or a column read costs the same.
CHUNK_SIDE = 256
#: Target bytes per shard file of ``data``.
SHARD_BYTES = 64 * 2**20


def _zarr():
    try:
        import zarr
    except ImportError as exc:  # pragma: no cover - zarr is a dependency
        raise ImportError("the native store needs zarr>=3: pip install 'zarr>=3'") from exc
    return zarr


def data_chunks(n: int, m: int, itemsize: int = 4) -> tuple[tuple[int, int], tuple[int, int]]:
    """Inner chunk and shard shape of an (n, m) channel of ``data``.

    Returns
    -------
    chunk : (int, int)
        At most 256 x 256 (smaller when the matrix is).
    shard : (int, int)
        Every row (rounded up to whole chunks) and a multiple of the chunk
        width making about :data:`SHARD_BYTES`.
    """
    cr, cc = min(CHUNK_SIDE, n), min(CHUNK_SIDE, m)
    rows = math.ceil(n / cr) * cr
    cols = max(cc, (SHARD_BYTES // (rows * itemsize)) // cc * cc)
    cols = min(cols, math.ceil(m / cc) * cc)
    return (cr, cc), (rows, cols)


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
        C, n, m = self.data.shape
        if (C, n, m) != (len(self.channels), self.sampling.n, self.shape[0] * self.shape[1]):
            raise FormatError(f"{self.path}: array 'data' is {self.data.shape}, the header says "
                              f"{len(self.channels)} channels x {self.sampling.n} angle pairs x "
                              f"{self.shape[0]} x {self.shape[1]} texels")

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

        Read one shard at a time into the result: zarr fetches each shard it
        needs whole and up to ``async.concurrency`` (10) of them at once, so a
        wide block read in one call would hold ten 64 MiB shard buffers
        besides the result; this way at most one.
        """
        c = self.channel_index(channel)
        if not 0 <= start <= stop <= self.m:
            raise ShapeError(f"{self.path}: columns {start}:{stop} outside 0:{self.m}")
        out = np.empty((self.n, stop - start), dtype=self.data.dtype)
        width, a = self.block_columns, start
        fast = self._raw_layout()
        while a < stop:
            si = a // width
            b = min(stop, (si + 1) * width)      # to the end of a's shard
            if fast is not None and a == si * width and b == min(self.m, (si + 1) * width):
                self._read_shard(c, si, fast, out[:, a - start:b - start])
            else:
                try:
                    out[:, a - start:b - start] = self.data[c, :, a:b]
                except Exception as exc:  # zarr raises ValueError, OSError, ... for damaged chunks
                    raise FormatError(f"{self.path / 'data' / 'c' / str(c) / '0' / str(si)}: damaged shard of "
                                      f"channel {self.channels[c]!r} (columns {a}..{b - 1}): {exc}") from None
            a = b
        return out

    def _raw_layout(self):
        """(inner chunk rows, inner chunk columns) where whole shards may be decoded directly, else None.

        zarr's own sharding reader costs about as much CPU per 256 KiB inner
        chunk as reading it from disk (measured: 250 MiB/s from the page cache
        against 1.2 GB/s for the raw files), so a pass over a store would be
        bound by it. For the layout this module writes -- uncompressed
        little-endian float32 inner chunks, the shard index at the end as
        little-endian uint64 (offset, nbytes) pairs plus a CRC32C -- a whole
        shard is one file read and a copy per chunk. Any other layout (or a
        store not on a local file system) reads through zarr.
        """
        if hasattr(self, "_layout"):
            return self._layout
        self._layout = None
        try:
            meta = json.loads((self.path / "data" / "zarr.json").read_text("utf-8"))
            (shard_codec,) = meta["codecs"]
            cfg = shard_codec["configuration"]
            ok = (shard_codec["name"] == "sharding_indexed"
                  and cfg["codecs"] == [{"name": "bytes", "configuration": {"endian": "little"}}]
                  and cfg["index_codecs"] == [{"name": "bytes", "configuration": {"endian": "little"}},
                                              {"name": "crc32c"}]
                  and cfg.get("index_location", "end") == "end" and meta["data_type"] == "float32"
                  and meta["chunk_key_encoding"] == {"name": "default", "configuration": {"separator": "/"}})
            inner = cfg["chunk_shape"]
            if ok and inner[0] == 1 and meta["chunk_grid"]["configuration"]["chunk_shape"][2] == self.block_columns:
                self._layout = (int(inner[1]), int(inner[2]))
        except (OSError, KeyError, TypeError, ValueError):
            pass
        return self._layout

    def _read_shard(self, c: int, si: int, layout, out: np.ndarray) -> None:
        """Decode shard ``si`` of channel ``c`` (every row) into ``out`` (n, valid columns of the shard)."""
        cr, cc = layout
        n, width = out.shape
        sr = self.data.shards[1]
        grid = (sr // cr, self.block_columns // cc)
        f = self.path / "data" / "c" / str(c) / "0" / str(si)
        try:
            raw = f.read_bytes()
        except FileNotFoundError:
            out[...] = np.nan                    # never written: the fill value
            return
        nidx = grid[0] * grid[1] * 2
        if len(raw) < 8 * nidx + 4:
            raise FormatError(f"{f}: shard of {len(raw)} bytes is shorter than its index")
        index_bytes = raw[len(raw) - 8 * nidx - 4:len(raw) - 4]
        import google_crc32c  # a zarr dependency: the checksum zarr's own reader verifies

        if np.uint32(google_crc32c.value(index_bytes)).tobytes() != raw[-4:]:
            raise FormatError(f"{f}: damaged shard of channel {self.channels[c]!r} (columns "
                              f"{si * self.block_columns}..{min(self.m, (si + 1) * self.block_columns) - 1}): "
                              "the checksum of its chunk index does not match")
        index = np.frombuffer(index_bytes, dtype="<u8", count=nidx).reshape(grid + (2,))
        chunk_bytes = 4 * cr * cc
        for i in range(grid[0]):
            r0 = i * cr
            if r0 >= n:
                break
            r1 = min(n, r0 + cr)
            for j in range(grid[1]):
                c0 = j * cc
                if c0 >= width:
                    break
                c1 = min(width, c0 + cc)
                off, nb = (int(v) for v in index[i, j])
                if off == 2**64 - 1:
                    out[r0:r1, c0:c1] = np.nan
                    continue
                if nb != chunk_bytes or off + nb > len(raw) - 8 * nidx - 4:
                    raise FormatError(f"{f}: inner chunk ({i}, {j}) at {off} of {nb} bytes does not fit the shard")
                chunk = np.frombuffer(raw, dtype="<f4", count=cr * cc, offset=off).reshape(cr, cc)
                out[r0:r1, c0:c1] = chunk[: r1 - r0, : c1 - c0]

    def blocks(self, channel: str | int, width: int | None = None) -> Iterator[tuple[int, int]]:
        """``(start, stop)`` of consecutive column blocks, ``width`` (default a shard) each."""
        width = width or self.block_columns
        for start in range(0, self.m, width):
            yield start, min(start + width, self.m)

    def dask(self, channel: str | int | None = None):
        """The values as a dask array, (n, m) for one channel or (C, n, m), one chunk per shard."""
        import dask.array as da

        arr = da.from_zarr(self.data, chunks=(1, self.n, self.block_columns))
        return arr if channel is None else arr[self.channel_index(channel)]

    def to_btf(self) -> Btf:
        """The whole BTF in memory."""
        return Btf(np.asarray(self.data[...]), sampling=self.sampling, shape=self.shape,
                   channels=self.channels, color_model=self.color_model, name=self.name, meta=self.meta)

    def __repr__(self) -> str:
        return (f"BtfStore({str(self.path)!r}, {self.name!r}, {len(self.channels)} x {self.n} x {self.m}, "
                f"{self.nbytes / 2**30:.2f} GiB)")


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
    except NonFiniteError as exc:       # values that are NaN/Inf: the store's content, not its format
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
    zarr = _zarr()
    with atomic_directory(path) as tmp:
        group = zarr.open_group(str(tmp), mode="w", zarr_format=3)
        for key, value in arrays.items():
            value = np.ascontiguousarray(value)
            if key == "data":
                (cr, cc), (sr, sc) = data_chunks(value.shape[1], value.shape[2], value.dtype.itemsize)
                arr = group.create_array(key, shape=value.shape, dtype=value.dtype, chunks=(1, cr, cc),
                                         shards=(1, sr, sc), compressors=None, fill_value=np.nan)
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
        self.data = group.create_array("data", shape=(C, n, m), dtype=np.float32, chunks=(1, cr, cc),
                                       shards=(1, sr, sc), compressors=None, fill_value=np.nan)
        self.block_columns = sc
        self.shape = (C, n, m)

    def write_columns(self, start: int, block: np.ndarray) -> None:
        """Store ``block`` ((C, n, b) or (n, b) for one channel) as columns ``start:start + b``."""
        block = np.asarray(block, dtype=np.float32)
        C, n, m = self.shape
        if block.ndim == 2:
            block = block[None]
        if block.shape[:2] != (C, n) or not 0 <= start <= m - block.shape[2]:
            raise ShapeError(f"block of shape {block.shape} at column {start} does not fit a "
                             f"{C} x {n} x {m} BTF")
        if not np.isfinite(block).all():
            raise NonFiniteError(f"block at column {start} holds NaN or infinite values")
        self.data[:, :, start:start + block.shape[2]] = block


def create_btf_store(path: str | os.PathLike, sampling: Sampling, shape: tuple[int, int], *,
                     channels=("Y",), color_model: str = "rgb", name: str = "btf", meta: dict | None = None):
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
