"""One entry point for every file linbtf reads or writes, recognised by content.

=================  ===============================  =================================  ================
format             recognised by                    :func:`read` returns               :func:`write`
=================  ===============================  =================================  ================
``npz``            zip holding ``__linbtf__.npy``   Btf, LinearModel or Basis          any of the three
``zarr``           directory with a linbtf          Btf, LinearModel or Basis          any of the three
                   ``zarr.json`` (:mod:`.store`)
``btf`` (dfmf)     signature ``!DFMF08FCR``,        Btf (``kind="model"``: the         LinearModel, or a
                   ``!FMF...`` (:mod:`.ubo`)        factors as a LinearModel)          Btf fitted on the way
``images``         folder/zip of angle-named        Btf                                --
                   images or with sampling.json
``ptm``            first bytes ``PTM_1.2``          Btf sampled at a dome of lights    ``linbtf export
                   (:mod:`.rti`)                    (:func:`.rti.read_rti_btf`)        --format ptm``
``rti``            first bytes ``#HSH1.2``          the same                           ``--format rti``
``relight``        folder (or its ``info.json``)    Btf at its lights, as OpenLIME     ``linbtf view
                   of Relight's web format          shows them                         --format relight``
                                                    (:mod:`linbtf.io.relight`)
=================  ===============================  =================================  ================

Every error on bad input is a :class:`linbtf.errors.LinbtfError` naming the
file (and the field); every write is atomic.
"""

from __future__ import annotations

import dataclasses
import os
import zipfile
from pathlib import Path

import numpy as np

from ..basis import Basis
from ..btf import Btf
from ..errors import ArgumentError, FormatError, RankError
from ..model import LinearModel

__all__ = [
    "read",
    "write",
    "convert",
    "converted",
    "detect",
    "read_sampling",
    "read_btf",
    "capture_kind",
    "floor_lossy",
    "check_radiance",
    "FORMATS",
    "EXTENSIONS",
    "DEFAULT_MAX_BYTES",
    "FULL_RANK_LIMIT",
]

FORMATS = ("npz", "zarr", "btf", "images", "ptm", "rti", "relight")
#: Output format of each extension.
EXTENSIONS = {".npz": "npz", ".zarr": "zarr", ".btf": "dfmf"}
#: :func:`read` refuses to expand a ``.btf`` file beyond this (use :func:`linbtf.io.open_btf`).
DEFAULT_MAX_BYTES = 4 * 2**30
#: A raw BTF written as DFMF without a rank is fitted at full rank when min(n, m) is at most this.
FULL_RANK_LIMIT = 1024


def detect(path: str | os.PathLike) -> str:
    """The format of ``path`` by its content: one of :data:`FORMATS`.

    Raises
    ------
    FormatError
        No such file, or content that is none of the formats.
    """
    from . import imagesets, relight, rti, store, ubo

    path = Path(path)
    if relight.is_relight(path):
        return "relight"
    if path.is_dir():
        if store.is_store(path):
            return "zarr"
        if (path / "zarr.json").is_file():
            raise FormatError(f"{path}: a Zarr store without a linbtf header (field 'linbtf' in zarr.json)")
        if imagesets.is_image_set(path):
            return "images"
        if (path / "psmImages" / "lights.txt").is_file() or (path / "lights.txt").is_file():
            raise FormatError(f"{path}: a psm photograph folder; read one object with linbtf.io.load_psm(folder, name)")
        raise FormatError(f"{path}: a folder that is neither a linbtf store nor an image set")
    if not path.is_file():
        raise FormatError(f"{path}: no such file")
    if ubo.is_ubo(path):
        return "btf"
    if rti.is_ptm(path):
        return "ptm"
    if rti.is_hsh(path):
        return "rti"
    with open(path, "rb") as fh:
        head = fh.read(4)
    if head == b"PK\x03\x04":
        try:
            with zipfile.ZipFile(path) as z:
                names = z.namelist()
        except (zipfile.BadZipFile, OSError, EOFError, ValueError) as exc:
            raise FormatError(f"{path}: corrupt zip archive ({exc})") from None
        if "__linbtf__.npy" in names or any(n.endswith(".npy") for n in names):
            return "npz"  # a foreign .npz is refused by the npz reader, naming the missing header
        if imagesets.is_image_set(path):
            return "images"
        raise FormatError(f"{path}: a zip archive that is neither a linbtf .npz nor an image set")
    raise FormatError(
        f"{path}: unrecognised content (first bytes {head!r}); linbtf reads .npz, Zarr stores, "
        "UBO .btf (DFMF/FMF), image sets, .ptm, .rti and Relight folders"
    )


def read(
    path: str | os.PathLike,
    *,
    kind: str | None = None,
    max_bytes: int | None = DEFAULT_MAX_BYTES,
    progress: bool = False,
) -> Btf | LinearModel | Basis:
    """Open any supported file (by content, not extension).

    Parameters
    ----------
    path : path-like
        A linbtf ``.npz``, a Zarr store, a UBO ``.btf`` (DFMF or FMF), or an
        image set (folder or zip).
    kind : {"btf", "model", "basis"}, optional
        What the caller needs. A ``.btf`` file gives a Btf by default (its
        factors expanded) and its factors as a :class:`LinearModel` with
        ``kind="model"``; for the other formats a mismatch is an error.
    max_bytes : int or None
        Largest expanded ``.btf`` accepted (default 4 GiB); beyond, use
        :func:`linbtf.io.open_btf` (lazy textures, ABRDFs, crops, blocks).
    progress : bool
        Progress bars where decoding is long.

    Raises
    ------
    FormatError
        Unrecognised or bad content (naming file and field), or a file that
        holds another kind than ``kind``.
    """
    from . import imagesets, store, ubo

    if kind not in (None, "btf", "model", "basis"):
        raise ArgumentError(f"kind must be 'btf', 'model' or 'basis', got {kind!r}")
    fmt = detect(path)
    if fmt == "btf":
        if kind == "model":
            return ubo.read_model(path)
        if kind == "basis":
            raise FormatError(f"{path}: a UBO .btf file holds a BTF, not a basis")
        return floor_lossy(ubo.read_btf(path, max_bytes=max_bytes, progress=progress))
    if fmt in ("ptm", "rti", "relight"):
        from . import relight, rti

        if kind not in (None, "btf"):
            raise FormatError(
                f"{path}: a {fmt} file holds per-pixel functions of the light, read as a BTF, not a {kind}"
            )
        reader = relight.read_relight_btf if fmt == "relight" else rti.read_rti_btf
        return reader(path, max_bytes=max_bytes)
    if fmt == "images":
        obj = imagesets.read_image_set(path, progress=progress)
    elif fmt == "zarr":
        obj = store.read_store(path)
    else:
        obj = _read_npz(path)
    if isinstance(obj, Btf):
        obj = floor_lossy(obj)
    want = {"btf": Btf, "model": LinearModel, "basis": Basis}.get(kind)
    if want is not None and not isinstance(obj, want):
        raise FormatError(f"{path} holds a {type(obj).__name__}, not a {want.__name__}")
    return obj


def capture_kind(path: str | os.PathLike) -> str | None:
    """``"captures"`` or ``"demultiplexed"`` for the files of :mod:`linbtf.io.captures`, else None.

    Reads the header (or, for a headerless capture file of an earlier version, the archive's names) only.
    """
    from . import captures, npz

    try:
        header = npz.read_header(path)
        return header["kind"] if captures.is_capture_kind(header) else None
    except FormatError:
        try:
            with zipfile.ZipFile(path) as z:
                names = z.namelist()
        except (zipfile.BadZipFile, OSError, EOFError, ValueError):
            return None
        return "captures" if "captured.npy" in names and "__linbtf__.npy" not in names else None


def _read_npz(path):
    """A linbtf ``.npz``: a BTF, model or basis, or a demultiplexed file as its BTF; a capture file refused."""
    from . import captures, npz

    which = capture_kind(path)
    if which == "captures":
        raise FormatError(
            f"{path}: a multiplexed capture file (images under patterns of several lights); run "
            f"'linbtf multiplex demux {path} -o images.npz' for the single-light images"
        )
    if which == "demultiplexed":
        return captures.read(path).to_btf()
    return npz.read(path)


def read_sampling(path: str | os.PathLike):
    """The :class:`~linbtf.sampling.Sampling` of any readable file, without decoding its data where it can.

    A ``.btf`` file and a Zarr store give theirs from the header; other
    formats are read whole.
    """
    from . import store, ubo

    fmt = detect(path)
    if fmt == "btf":
        return ubo.open_btf(path).sampling
    if fmt == "zarr":
        return store.open_store(path).sampling
    if fmt == "npz" and capture_kind(path):
        from . import captures

        sampling = captures.read(path).sampling
        if sampling is None:
            raise FormatError(f"{path}: a capture file of an earlier version, without its sampling")
        return sampling
    return read(path).sampling


#: ``meta["format"]`` of a BTF decoded from a (lossy) factorisation: the UBO .btf formats; and of single-light
#: images demultiplexed from noisy captures (:mod:`linbtf.io.captures`), whose negatives are noise too.
LOSSY_FORMATS = ("DFMF", "FMF", "demultiplexed")


def floor_lossy(btf: Btf) -> Btf:
    """The policy for the small negative radiance a lossy model decodes to: floored, counted, reported.

    A truncated factorisation (a DFMF/FMF ``.btf``, or a store converted from
    one: ``meta["format"]`` in :data:`LOSSY_FORMATS`) reconstructs values
    slightly below zero where the data is dark. They are not measurements,
    so they are floored at zero -- luminance 0, i.e. ``log(0 + eps)`` =
    ``log(eps)`` in the UBO2014 colour model (eps = :data:`linbtf.color.EPS`)
    -- and their number is kept in ``meta["floored_negative_values"]``
    (reported by the verbs that read the file). Only the channels that must
    be non-negative are floored: R, G, B of ``rgb`` and Y of ``yuv``. Any
    other BTF is returned as it is; negative values in measured data stay an
    error where a transform needs them non-negative.
    """
    if btf.meta.get("format") not in LOSSY_FORMATS:
        return btf
    floored, count = btf.floor_negative_radiance()
    if not count:
        return btf
    return dataclasses.replace(floored, meta={**btf.meta, "floored_negative_values": count})


def check_radiance(btf: Btf, *, source: str | os.PathLike | None = None) -> None:
    """Refuse negative linear radiance (RGB, or Y of YUV), naming the source and the first position.

    Raises
    ------
    ColorError
        ``SOURCE: negative radiance V at channel C, row r, column j (texel x, y)``.
    """
    from ..color import first_negative
    from ..errors import ColorError

    if btf.color_model not in ("rgb", "yuv"):
        return
    bad = first_negative(btf.data if btf.color_model == "rgb" else btf.data[:1], btf.channels)
    if bad is not None:
        ch, r, j, v = bad
        w = btf.shape[1]
        raise ColorError(
            f"{source or btf.name}: negative radiance {v:.6g} at channel {ch}, row {r}, column {j} "
            f"(texel x={j % w}, y={j // w}); measured linear radiance is non-negative"
        )


def read_btf(path: str | os.PathLike, **kwargs) -> Btf:
    """A BTF to fit or project: :func:`read` with ``kind="btf"``, the lossy-model policy of
    :func:`floor_lossy` applied (its count in ``meta["floored_negative_values"]``), and negative
    measured radiance refused (:func:`check_radiance`)."""
    btf = read(path, kind="btf", **kwargs)
    check_radiance(btf, source=path)
    return btf


def _format_of(path: Path, format: str | None) -> str:
    if format is not None:
        fmt = {"btf": "dfmf"}.get(format, format)
        if fmt not in ("npz", "zarr", "dfmf"):
            raise FormatError(f"{path}: cannot write format {format!r}; choose npz, zarr or dfmf (.btf)")
        return fmt
    try:
        return EXTENSIONS[path.suffix.lower()]
    except KeyError:
        raise FormatError(
            f"{path}: unknown output extension {path.suffix!r}; use one of {sorted(EXTENSIONS)} or pass format="
        ) from None


def write(
    path: str | os.PathLike,
    obj: Btf | LinearModel | Basis,
    *,
    format: str | None = None,
    rank: int | None = None,
    dtype: str = "half",
    color_model: str | None = None,
    progress: bool = False,
) -> Path:
    """Write a BTF, model or basis, atomically; the format by ``format`` or the extension.

    Parameters
    ----------
    path : path-like
    obj : Btf, LinearModel or Basis
    format : {"npz", "zarr", "dfmf"}, optional
        Default from the extension (``.npz``, ``.zarr``, ``.btf``).
    rank : int, optional
        DFMF of a :class:`Btf`: fit this many components per channel
        (:func:`linbtf.fit`). Without it the fit is full rank (lossless up to
        the stored precision) where ``min(n, m) <= FULL_RANK_LIMIT``, and an
        error otherwise. Of a model: truncate to this rank.
    dtype : {"half", "single"}
        DFMF scalar type (half as the Bonn writer; single keeps float32).
    color_model : str, optional
        DFMF of a Btf: colour model of the fit (default the BTF's own).
    progress : bool
        Progress bar of the fit.

    Returns
    -------
    Path
    """
    from . import npz, store, ubo

    path = Path(path)
    fmt = _format_of(path, format)
    if fmt != "dfmf" and rank is not None:
        raise ArgumentError(f"{path}: rank= (--rank) applies to a .btf output; .{fmt} stores the object as it is")
    if fmt == "npz":
        return npz.write(path, obj)
    if fmt == "zarr":
        return store.write_store(path, obj)
    if isinstance(obj, Basis):
        raise FormatError(f"{path}: a basis has no per-texel weights; DFMF holds a BTF model (write it as .npz/.zarr)")
    if isinstance(obj, Btf):
        obj = fit_for_dfmf(obj, rank, color_model=color_model, progress=progress)
    else:
        if color_model is not None and color_model != obj.color_model:
            raise ArgumentError(
                f"{path}: a model keeps the colour model it was fitted in ({obj.color_model!r}); "
                f"color_model={color_model!r} (--color-model) applies to fitting a raw BTF"
            )
        if rank is not None:
            top = max(obj.ranks.values())
            if isinstance(rank, bool) or not isinstance(rank, (int, np.integer)) or not 1 <= rank <= top:
                raise RankError(
                    f"{path}: cannot truncate the rank-{top} model {obj.name!r} to rank {rank!r} (choose 1..{top})"
                )
            obj = obj.truncate(rank)
    return ubo.write_dfmf(path, obj, dtype=dtype)


def fit_for_dfmf(
    btf: Btf, rank: int | None = None, *, color_model: str | None = None, progress: bool = False
) -> LinearModel:
    """The model a raw BTF is stored as in DFMF: full rank where small, else ``rank`` components.

    The fit is exact (``method="exact"``, full spectrum) at full rank and
    :func:`linbtf.fit`'s default backend otherwise, in the BTF's own colour
    model unless ``color_model`` says otherwise.

    Parameters
    ----------
    btf : Btf
    rank : int, optional
        Components per channel, in [1, min(n, m)]; default full rank where
        min(n, m) <= :data:`FULL_RANK_LIMIT`.
    color_model : str, optional
        Colour model of the fit (default the BTF's).
    progress : bool

    Returns
    -------
    LinearModel

    Raises
    ------
    RankError
        ``rank`` outside [1, min(n, m)], or none given for a BTF too large for full rank.
    """
    from ..model import fit

    full = min(btf.n, btf.m)
    if rank is None:
        if full > FULL_RANK_LIMIT:
            raise RankError(
                f"BTF {btf.name!r} is {btf.n} x {btf.m}: a full-rank DFMF would hold {full} components "
                f"per channel (limit {FULL_RANK_LIMIT}); pass rank=K (CLI: --rank K)"
            )
        return fit(btf, full, color_model=color_model or btf.color_model, method="exact", progress=progress)
    if isinstance(rank, bool) or not isinstance(rank, (int, np.integer)) or not 1 <= rank <= full:
        raise RankError(f"rank {rank!r} outside [1, {full}] for the {btf.n} x {btf.m} BTF {btf.name!r}")
    return fit(btf, rank, color_model=color_model or btf.color_model, progress=progress)


def convert(
    source: str | os.PathLike,
    target: str | os.PathLike,
    *,
    format: str | None = None,
    rank: int | tuple[int, ...] | None = None,
    dtype: str = "half",
    color_model: str | None = None,
    max_bytes: int | None = DEFAULT_MAX_BYTES,
    progress: bool = False,
) -> Path:
    """Convert between any readable file and ``.npz``, ``.zarr`` or ``.btf`` (by ``target``'s extension),
    truncating and changing the colour model on the way.

    A ``.btf`` source is never expanded where it need not be: to ``.btf`` its
    factors are copied as a model, to ``.zarr`` it is decoded block by block
    into the store (bounded memory, any size). A raw BTF to ``.btf`` is fitted
    on the way (see :func:`write`). With ``rank`` or ``color_model`` the target
    holds what :func:`converted` makes of the source: a model (a ``.btf``
    source is read as its model) truncated or moved to the colour model, a raw
    BTF fitted at ``rank`` and/or converted.

    Parameters
    ----------
    source, target : path-like
        Any readable file; the output (``.npz``, ``.zarr`` or ``.btf``).
    format : {"npz", "zarr", "dfmf", "btf"}, optional
        The output container (default by ``target``'s extension).
    rank : int, optional
        Components per channel of the output's model (:func:`converted`).
    dtype : {"half", "single"}
        ``.btf`` output: scalar type.
    color_model : {"rgb", "yuv", "ubo2014"}, optional
        Colour model of the output (:func:`converted`).
    max_bytes : int, optional
        Refuse a source that would expand to more bytes in memory.
    progress : bool

    Returns
    -------
    Path
        The written target.
    """
    from . import store, ubo

    source, target = Path(source), Path(target)
    fmt = _format_of(target, format)
    changes = rank is not None or color_model is not None
    if detect(source) == "btf":
        f = ubo.open_btf(source)
        if fmt == "dfmf" or changes:
            obj = converted(f.to_model(), rank=rank, color_model=color_model, progress=progress)
            return write(target, obj, format=fmt, dtype=dtype)
        if fmt == "zarr":
            from tqdm.auto import tqdm

            proto = f.crop(0, 0, 1, 1)  # colour model and channel names of the decoded BTF
            with store.create_btf_store(
                target,
                f.sampling,
                f.shape,
                channels=proto.channels,
                color_model=proto.color_model,
                name=f.path.stem,
                meta=proto.meta,
            ) as w:
                width = max(1, w.block_columns)
                for start, _, block in tqdm(
                    f.blocks(width), total=-(-f.m // width), desc="convert", unit="block", disable=not progress
                ):
                    w.write_columns(start, block)
            return target
    if fmt == "zarr" and not changes and store.is_store(source) and source.resolve() != target.resolve():
        st = store.open_store(source)
        if isinstance(st, store.BtfStore):  # store to store: streamed, rewritten in the current layout
            return store.copy_btf_store(st, target, progress=progress)
    obj = read(source, max_bytes=max_bytes, progress=progress)
    if isinstance(obj, Btf) and fmt == "dfmf" and not isinstance(rank, tuple):  # the write fits it
        return write(target, obj, format=fmt, rank=rank, dtype=dtype, color_model=color_model, progress=progress)
    obj = converted(obj, rank=rank, color_model=color_model, progress=progress)
    return write(target, obj, format=fmt, dtype=dtype, progress=progress)


def converted(
    obj: Btf | LinearModel | Basis,
    *,
    rank: int | tuple[int, ...] | None = None,
    color_model: str | None = None,
    progress: bool = False,
) -> Btf | LinearModel | Basis:
    """What :func:`convert` writes of ``obj`` with ``rank`` and ``color_model``.

    - a model: moved to ``color_model`` (:func:`linbtf.model.change_color_model`:
      exact between ``rgb`` and ``yuv``, refitted to or from ``ubo2014``, as
      its ``meta["color_model_change"]`` records), truncated to ``rank``;
    - a BTF: converted to ``color_model``; with ``rank`` fitted, a model
      (exact SVD where ``rank`` is full);
    - a basis: truncated to its ``rank`` leading vectors (a basis is one
      channel: no colour model to change).

    Parameters
    ----------
    obj : Btf, LinearModel or Basis
    rank : int or tuple of int, optional
        Components per channel, 1 to the object's rank (a BTF's min(n, m)); or each
        channel its own, in channel order (``(21, 1, 1)``: fitted or moved at the largest,
        then cut, :meth:`~linbtf.model.LinearModel.truncate`).
    color_model : {"rgb", "yuv", "ubo2014"}, optional

    Raises
    ------
    RankError
        ``rank`` outside the object's range.
    ArgumentError
        ``color_model`` of a basis.
    """
    from ..model import fit, rank_label

    if isinstance(rank, tuple):  # per channel: the whole conversion at the largest, then each channel cut
        if isinstance(obj, Basis):
            raise RankError(f"rank {rank_label(rank)} (--rank): a basis holds one channel ({obj.channel})")
        out = converted(obj, rank=max(rank), color_model=color_model, progress=progress)
        assert isinstance(out, LinearModel)  # a BTF or model with a rank is a model
        return out.truncate(rank)
    if isinstance(obj, Basis):
        if color_model is not None:
            raise ArgumentError(f"a basis holds one channel ({obj.channel}); --color-model applies to BTFs and models")
        if rank is None:
            return obj
        _check_rank(rank, obj.k, f"the basis of {obj.k} vectors")
        return obj.truncate(rank)
    if isinstance(obj, Btf):
        if color_model is not None:
            obj = obj.in_color_model(color_model)
        if rank is None:
            return obj
        full = min(obj.n, obj.m)
        _check_rank(rank, full, f"the {obj.n} x {obj.m} BTF {obj.name!r}")
        return fit(
            obj, rank, color_model=obj.color_model, method="exact" if rank == full else "auto", progress=progress
        )
    top = max(obj.ranks.values())
    if color_model is not None and color_model != obj.color_model:
        _check_rank(rank, min(obj.sampling.n, obj.shape[0] * obj.shape[1]), f"the model {obj.name!r} in {color_model}")
        return obj.in_color_model(color_model, rank=rank, progress=progress)
    if rank is None:
        return obj
    _check_rank(rank, top, f"the rank-{top} model {obj.name!r}")
    return obj.truncate(rank)


def _check_rank(rank, top: int, what: str) -> None:
    if rank is None:
        return
    if isinstance(rank, bool) or not isinstance(rank, (int, np.integer)) or not 1 <= rank <= top:
        raise RankError(f"rank {rank!r} (--rank) for {what}: choose 1..{top}")
