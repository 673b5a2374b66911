"""The ``info`` verb: what a file holds (every container linbtf reads), without decoding more than it must."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from ..errors import ArgumentError
from ._common import CONTAINER_NAMES
from ._options import add_encoding_option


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
    out: dict[str, Any] = {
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
    out: dict[str, Any] = {}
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
    from ..model import SMOOTH_CHOICE

    record = meta.get(SMOOTH_CHOICE)  # the smoother the fit's data chose
    if isinstance(record, dict) and isinstance(record.get("light_sets"), list):
        out["smooth_choice"] = "; ".join(_choice_text(r) for r in record["light_sets"] if isinstance(r, dict))
    return out


def _choice_text(rec: dict) -> str:
    """One light set's smoother (:attr:`linbtf.render.angular.SmoothHemisphere.choice`) in words."""
    lights = f"{rec.get('lights')} lights"
    if rec.get("kind") == "rbf":
        return f"{lights}: RBF, {rec.get('tail')} tail, sigma {rec.get('sigma')}, lambda {rec.get('lambda')}"
    return f"{lights}: {rec.get('kind')}"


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
        captures = io.read_captures(args.file)
        assert isinstance(captures, io.captures.Captures)  # capture_kind said so
        info = captures.summary()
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
