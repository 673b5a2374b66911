"""Verbs on files: ``info`` (what a file holds) and ``convert`` (between every supported format)."""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import ArgumentError
from ._common import (
    BTF_SUFFIXES,
    add_encoding_option,
    add_force,
    check_output,
    positive_int,
)


def _summary(obj) -> dict:
    """What ``linbtf info`` says of any container: the same fields first for every one.

    ``kind``, ``name``, ``sampling`` (name, angle pairs, grid), ``height``/``width``/``texels``,
    ``channels``, ``color_model`` (the colour model the values are in), ``components`` (models), then
    what the container adds.
    """
    from ..basis import Basis
    from ..btf import Btf
    from ..io.store import BtfStore

    s = obj.sampling
    out = {
        "kind": "BTF" if isinstance(obj, (Btf, BtfStore)) else "basis" if isinstance(obj, Basis) else "model",
        "sampling": {"name": s.name, "angle_pairs": s.n, "grid": list(s.grid) if s.grid else None},
    }
    if isinstance(obj, Basis):
        out.update(
            name=obj.meta.get("name", ""),
            channels=[obj.channel],
            color_model=obj.color_model,
            size=obj.k,
            materials=list(obj.materials),
        )
        return out
    h, w = obj.shape
    out.update(name=obj.name, height=h, width=w, texels=h * w)
    if isinstance(obj, (Btf, BtfStore)):
        out.update(channels=list(obj.channels), color_model=obj.color_model, bytes=obj.nbytes)
        if isinstance(obj, BtfStore):
            out["lazy"] = True  # read block by block; fitted out of core
    else:
        out.update(channels=list(obj.channel_names), color_model=obj.color_model, components=obj.ranks)
    out.update(_meta_fields(obj.meta or {}))
    return out


def _meta_fields(meta: dict) -> dict:
    """What ``info`` shows of a container's ``meta``: the image a masked capture came from, provenance."""
    out = {}
    if meta.get("image_shape") is not None and meta.get("pixels") is not None:
        out["image_shape"] = list(meta["image_shape"])
        out["masked"] = True
    for key in (
        "layout",
        "encoding",
        "saturated_count",
        "source",
        "kind",
        "provenance",
        "cosine_in_data",
        "measured_channel",
        "demultiplexed_from",
    ):
        if key in meta and not isinstance(meta[key], (dict, list)):
            out["material_kind" if key == "kind" else key] = meta[key]
    return out


def _rti_summary(path, fmt: str) -> dict:
    """:func:`_summary`'s fields of a ``.ptm`` / ``.rti`` / Relight folder from its header alone: the BTF
    :func:`linbtf.io.read` would sample (a dome of lights, or the folder's lights), plus the header."""
    from ..io import relight, rti

    if fmt == "relight":
        header = relight.read_relight(path, header_only=True)
        n, name = header["lights"], f"relight-{header['lights']}"
    else:
        header = rti.rti_header(path)
        n = len(rti.dome_lights())
        name = rti.dome_name(header["format"], n)
    h, w = header["height"], header["width"]
    return {
        "kind": "BTF",
        "sampling": {"name": name, "angle_pairs": n, "grid": [n, 1]},
        "name": Path(path).stem
        if fmt != "relight"
        else (Path(path).parent if Path(path).is_file() else Path(path)).name,
        "height": h,
        "width": w,
        "texels": h * w,
        "channels": ["R", "G", "B"],
        "color_model": "rgb",
        "bytes": 3 * n * h * w * 4,
        "layout": "photometric-stereo",
        "encoding": "srgb",
        fmt: header,
    }


def _btf_summary(f, header: dict) -> dict:
    """:func:`_summary`'s fields, in its order, of a ``.btf`` from its header alone (``f``: the
    :class:`~linbtf.io.ubo.UboFile`, ``header``: its :meth:`~linbtf.io.ubo.UboFile.header`).

    ``info`` reads the header and the sizes, never the factors: the model a ``.btf`` holds would be the
    factors orthonormalised (minutes for a full-rank file), and nothing ``info`` prints needs it.
    """
    reduced = f.fmf.get("dynamic_range_reduced")  # factors of log-values: a BTF, not a linear model
    out = {
        "kind": "BTF" if reduced else "model",
        "sampling": {"name": f.sampling.name, "angle_pairs": f.n, "grid": list(f.sampling.grid)},
    }
    if not reduced:
        h, w = f.shape
        out.update(name=f._stored_name(), height=h, width=w, texels=h * w)
    out.update(channels=header["channels"], color_model=f.native_color_model, components=header["components"])
    if not reduced:
        out.update(_meta_fields(f._provenance()))
    return out


def _cmd_info(args) -> int:
    from .. import io

    fmt = io.detect(args.file)
    if args.check and fmt != "btf":
        raise ArgumentError(
            f"{args.file}: --check reads the factors of a .btf file; this is a {fmt} container "
            "(its values are checked when read)"
        )
    if fmt == "btf":
        f = io.open_btf(args.file)
        header = f.header()
        info = _btf_summary(f, header)
        info["btf"] = {k: v for k, v in header.items() if k not in ("file", "channels", "components")}
        if args.check:
            f.check(progress=args.progress)
            info["factors_checked"] = True
    elif fmt == "zarr":
        from ..io import store

        info = _summary(store.open_store(args.file))
    elif fmt in ("ptm", "rti", "relight"):
        info = _rti_summary(args.file, fmt)
    elif fmt == "npz" and io.files.capture_kind(args.file) == "captures":
        info = io.read_captures(args.file).summary()
    else:
        info = _summary(io.read(args.file))
    info = {"file": str(args.file), "container": CONTAINER_NAMES.get(fmt, fmt), **info}
    if args.json:
        print(json.dumps(info, indent=1))
        return 0
    for key, value in info.items():
        if key == "btf" and isinstance(value, dict):
            for k, v in value.items():
                if k == "sampling":
                    v = {a: b for a, b in v.items() if not a.endswith("_deg")}
                if k == "rotations" and isinstance(v, list):
                    v = f"{len(v)} matrices"
                if k == "meta" and isinstance(v, dict) and "xml" in v:
                    v = {**v, "xml": f"{len(v['xml'])} characters (linbtf's fields; --json shows them)"}
                print(f"{'btf.' + k:>22}: {v}")
            continue
        print(f"{key:>22}: {value}")
    return 0


#: Containers as the user types them (file extensions), for messages and ``info``.
CONTAINER_NAMES = {
    "npz": ".npz",
    "zarr": ".zarr",
    "btf": ".btf",
    "images": "image set",
    "ptm": ".ptm",
    "rti": ".rti",
    "relight": "Relight folder",
}


def _cmd_convert(args) -> int:
    from .. import io
    from ..io.files import EXTENSIONS
    from ..model import COLOR_CHANGE_HOW, color_model_change

    fmt = EXTENSIONS[args.format] if args.format else None
    # --format names the container, so any extension goes with it; without it the extension decides.
    check_output(
        args.output,
        what="a converted file",
        suffixes=None if fmt else BTF_SUFFIXES,
        force=args.force,
        option=None,
        inputs=[args.input],
    )
    target = fmt or EXTENSIONS.get(Path(args.output).suffix.lower())
    if target != "dfmf" and args.dtype is not None:
        raise ArgumentError(
            f"{args.output}: --dtype applies to a .btf output (the scalar type of its factors); "
            "this output stores float32"
        )
    kind, source_cm = _kind_and_color_model(args.input)
    if kind == "basis" and args.color_model is not None:
        raise ArgumentError(f"{args.input}: a basis holds one channel; --color-model applies to BTFs and models")
    # What the output holds: a model stays one; a BTF becomes a model where it is fitted (--rank, or any .btf).
    written_kind = (
        "model" if kind == "model" or (kind == "BTF" and (args.rank is not None or target == "dfmf")) else kind
    )
    change = None
    if args.color_model is not None and args.color_model != source_cm:
        how = (
            color_model_change(source_cm, args.color_model)
            if kind == "model"
            else ("refit" if target == "dfmf" or args.rank is not None else "values")
        )
        change = {
            "from": source_cm,
            "to": args.color_model,
            "how": how,
            "description": "values converted, then fitted"
            if how == "refit" and kind == "BTF"
            else "the values converted"
            if how == "values"
            else COLOR_CHANGE_HOW[how],
        }
    out = io.convert(
        args.input,
        args.output,
        format=fmt,
        rank=args.rank,
        dtype=args.dtype or "half",
        color_model=args.color_model,
        progress=args.progress,
    )
    written = io.detect(out)
    container = CONTAINER_NAMES.get(written, written)
    if args.json:
        print(
            json.dumps(
                {
                    "input": str(args.input),
                    "output": str(out),
                    "format": written,
                    "container": container,
                    "kind": written_kind,
                    "rank": args.rank,
                    "color_model": args.color_model or source_cm,
                    "color_model_change": change,
                }
            )
        )
        return 0
    what = [container, written_kind]
    if args.rank is not None:
        what.append(f"rank {args.rank}")
    if change is not None:
        what.append(f"colour model {change['from']} -> {change['to']}: {change['description']}")
    print(f"wrote {out} ({', '.join(what)})")
    return 0


def _kind_and_color_model(path) -> tuple[str, str | None]:
    """What ``path`` holds ("BTF", "model" or "basis") and its colour model, from its header where it has one."""
    from .. import io
    from ..basis import Basis
    from ..io import store
    from ..io.npz import read_header

    fmt = io.detect(path)
    if fmt == "btf":
        return "model", io.open_btf(path).native_color_model  # convert reads a .btf as its factors
    if fmt == "npz":
        header = read_header(path)
        return str(header.get("kind", "BTF")).replace("btf", "BTF"), header.get("color_model")
    if fmt == "zarr":
        obj = store.open_store(path)
        kind = "basis" if isinstance(obj, Basis) else "BTF" if isinstance(obj, store.BtfStore) else "model"
        return kind, getattr(obj, "color_model", None)
    return "BTF", "rgb"  # an image set: photographs, linear RGB


def register(sub) -> None:
    """Add this module's verbs to the ``linbtf`` sub-parsers."""
    i = sub.add_parser(
        "info", help="describe a BTF, model or basis file: header, sampling, sizes, colour model, components"
    )
    i.add_argument(
        "file",
        help=".btf (DFMF/FMF), .npz (a BTF, model, basis, or multiplexed captures), .zarr "
        "store, or image set (folder or zip)",
    )
    i.add_argument("--json", action="store_true", help="print the description as JSON")
    i.add_argument("--check", action="store_true", help=".btf: also read every factor (NaN/Inf check)")
    i.add_argument(
        "-q", "--quiet", action="store_true", help="no progress bar (--check of a .btf shows one on a terminal)"
    )
    add_encoding_option(i, "file")
    i.set_defaults(func=_cmd_info)

    c = sub.add_parser(
        "convert",
        help="convert between .btf, .npz, .zarr and image sets (by OUT's extension); "
        "truncate (--rank) and change the colour model (--color-model) on the way",
    )
    c.add_argument("input", help="any readable file: .btf, .npz, .zarr, image set")
    c.add_argument("output", help="*.btf (DFMF), *.npz or *.zarr")
    c.add_argument(
        "--format",
        choices=BTF_SUFFIXES,
        help="the output container, instead of OUT's extension (default: by the extension)",
    )
    c.add_argument(
        "--rank",
        type=positive_int,
        help="components per channel of the output: a model (or a .btf "
        "input) is truncated, a basis keeps its leading vectors, a raw BTF is fitted into a model "
        "(default: as it is; a raw BTF into .btf is fitted at full rank where min(n, m) <= 1024)",
    )
    c.add_argument("--dtype", choices=["half", "single"], help=".btf: scalar type (default: half, as the Bonn files)")
    c.add_argument(
        "--color-model",
        choices=["rgb", "yuv", "ubo2014"],
        help="colour model of the output, any "
        "container: a BTF's values are converted; a model's factors are transformed exactly between rgb "
        "and yuv, and refitted from its reconstruction to or from ubo2014 (log Y: no exact map; the "
        "output and --json say which) (default: the input's own)",
    )
    c.add_argument("--json", action="store_true", help="print what was written as JSON")
    c.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    add_force(c)
    add_encoding_option(c, "input")
    c.set_defaults(func=_cmd_convert)
