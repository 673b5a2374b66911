"""Verbs on files: ``info`` (what a file holds) and ``convert`` (between every supported format)."""

from __future__ import annotations

import json
import sys


def _summary(obj) -> dict:
    """What ``linbtf info`` says of a Btf, LinearModel or Basis."""
    from ..basis import Basis
    from ..btf import Btf

    s = obj.sampling
    out = {"kind": type(obj).__name__, "sampling": {"name": s.name, "angle_pairs": s.n,
                                                    "grid": list(s.grid) if s.grid else None}}
    if isinstance(obj, Basis):
        out.update(channel=obj.channel, color_model=obj.color_model, size=obj.k, materials=list(obj.materials))
        return out
    out.update(name=obj.name, height=obj.shape[0], width=obj.shape[1], color_model=obj.color_model)
    if isinstance(obj, Btf):
        out.update(channels=list(obj.channels), bytes=obj.nbytes)
        for key in ("encoding", "saturated_count", "source"):
            if key in obj.meta:
                out[key] = obj.meta[key]
    else:
        out.update(channels=list(obj.channel_names), components=obj.ranks)
    return out


def _cmd_info(args) -> int:
    from .. import io

    fmt = io.detect(args.file)
    if fmt == "btf":
        info = io.open_btf(args.file).header()
        if args.check:
            io.open_btf(args.file).check()
            info["factors_checked"] = True
    elif fmt == "zarr":
        from ..io import store

        h = store.open_store(args.file)
        info = {"kind": type(h).__name__, "repr": repr(h)}
        if not isinstance(h, store.BtfStore):
            info = _summary(h)
        else:
            info.update(n=h.n, m=h.m, bytes=h.nbytes)
    else:
        info = _summary(io.read(args.file))
    info = {"file": str(args.file), "container": fmt, **info}
    if args.json:
        print(json.dumps(info, indent=1))
        return 0
    for key, value in info.items():
        if key == "sampling" and isinstance(value, dict):
            value = {k: v for k, v in value.items() if not k.endswith("_deg")}
        if key == "rotations" and isinstance(value, list):
            value = f"{len(value)} matrices"
        print(f"{key:>22}: {value}")
    return 0


def _cmd_convert(args) -> int:
    from .. import io

    out = io.convert(args.input, args.output, args.format, rank=args.rank, dtype=args.dtype,
                     color_model=args.color_model, progress=not args.quiet)
    print(json.dumps({"input": str(args.input), "output": str(out), "format": io.detect(out)}))
    if not args.quiet:
        print(f"wrote {out}", file=sys.stderr)
    return 0


def register(sub) -> None:
    """Add this module's verbs to the ``linbtf`` sub-parsers."""
    i = sub.add_parser("info", help="describe a BTF, model or basis file: header, sampling, sizes, "
                       "colour model, components")
    i.add_argument("file", help=".btf (DFMF/FMF), .npz, .zarr store, or image set (folder or zip)")
    i.add_argument("--json", action="store_true")
    i.add_argument("--check", action="store_true", help=".btf: also read every factor (NaN/Inf check)")
    i.set_defaults(func=_cmd_info)

    c = sub.add_parser("convert", help="convert between .btf, .npz, .zarr and image sets (by OUT's extension)")
    c.add_argument("input")
    c.add_argument("output", help="*.btf (DFMF), *.npz or *.zarr")
    c.add_argument("--format", choices=["npz", "zarr", "dfmf"], help="override the output extension")
    c.add_argument("--rank", type=int, help="components per channel when fitting a raw BTF to .btf "
                   "(default: full rank where min(n, m) <= 1024) or truncating a model")
    c.add_argument("--dtype", choices=["half", "single"], default="half", help=".btf scalar type")
    c.add_argument("--color-model", help="colour model of the fit for .btf (default: the BTF's own)")
    c.add_argument("-q", "--quiet", action="store_true")
    c.set_defaults(func=_cmd_convert)
