"""The ``convert`` verb: between every supported container, truncated and in another colour model on the way."""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import ArgumentError
from ._common import BTF_SUFFIXES, CONTAINER_NAMES, check_output
from ._options import add_encoding_option, add_force, rank_spec


def _cmd_convert(args) -> int:
    from .. import io
    from ..io.files import EXTENSIONS
    from ..model import COLOR_CHANGE_HOW, color_model_change, rank_label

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
            color_model_change(str(source_cm), args.color_model)  # a model always has one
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
        what.append(f"rank {rank_label(args.rank)}")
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
    """Add ``convert`` to the ``linbtf`` sub-parsers."""
    c = sub.add_parser(
        "convert",
        help="convert any file linbtf reads (.btf, .npz, .zarr, image sets) to .btf, .npz or .zarr (by OUT's extension); "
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
        type=rank_spec,
        help="components per channel of the output, or each channel its own in channel order "
        "(21/1/1): a model (or a .btf "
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
