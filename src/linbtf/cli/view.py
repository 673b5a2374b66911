"""The ``view`` verb: the relighting viewer of a model (or BTF), or its Relight web format."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ..errors import ArgumentError
from ._common import check_output, emit, read_btf
from ._options import add_encoding_option, add_force, add_report_options, rank_spec

#: Options that only one --format understands (a given option the format ignores is an error).
_VIEWER_ONLY = ("serve", "port", "reference", "precision", "presets")
_RELIGHT_ONLY = ("view", "planes", "quality", "exposure", "method")


def _cmd_view(args) -> int:
    from ..model import rank_label, rank_value

    wrong = _RELIGHT_ONLY if args.format == "viewer" else _VIEWER_ONLY
    given = [name for name in wrong if getattr(args, name) not in (None, False)]
    if given:
        raise ArgumentError(f"--{given[0]} does not apply to --format {args.format}")
    if args.port is not None and not args.serve:
        raise ArgumentError("--port needs --serve")
    out = Path(args.out) if args.out else Path(f"{Path(args.model).stem}-{args.format}")
    check_output(
        out,
        what=f"the {args.format} folder",
        folder=True,
        force=args.force,
        option="--out",
        inputs=[args.model, args.reference],
    )
    from ..workflows.comparison import read_appearance

    # as compare and export read it: a .btf as its model (its factors), a basis refused
    source, _ = read_appearance(args.model, what="the viewer")
    if args.format == "relight":
        from ..view import write_relight

        path = write_relight(
            source,
            out,
            rank=args.rank,
            view=args.view,
            planes=9 if args.planes is None else args.planes,
            quality=95 if args.quality is None else args.quality,
            exposure=args.exposure,
            method=args.method,
        )
        exposure = json.loads(path.read_text(encoding="utf-8"))["linbtf"]["exposure"]
        emit(
            {"format": "relight", "output": str(out), "info": str(path), "exposure": exposure},
            args.json,
            [f"wrote {out} (Relight web format, exposure {exposure:.4g}; {path} describes it)"],
        )
        return 0
    from ..view import write_viewer

    reference = read_btf(args.reference) if args.reference else None
    index, packed = write_viewer(
        source,
        out,
        rank=args.rank,
        precision=args.precision or "u16",
        reference=reference,
        presets=24 if args.presets is None else args.presets,
    )
    sizes = packed.bytes_per_texel()
    emit(
        {
            "format": "viewer",
            "output": str(out),
            "index": str(index),
            "rank": rank_value(packed.meta["ranks"]),
            "coefficient_bytes_per_texel": sizes["coefficients"],
            "bytes_per_texel_with_basis": round(sizes["with_basis"], 2),
            "exposure": packed.meta["defaults"]["exposure"],
        },
        args.json,
        [
            f"wrote {out}: viewer of rank {rank_label(packed.meta['ranks'])}, {sizes['coefficients']} coefficient bytes per "
            f"texel ({sizes['with_basis']:.2f} with the basis), exposure {packed.meta['defaults']['exposure']:.4g}"
        ],
    )
    sys.stdout.flush()  # before the server blocks: a script reading the summary gets it at once
    if args.serve:
        from ..view import serve
        from ._common import outputs_complete

        outputs_complete()  # the viewer is written: Ctrl-C now stops the server and removes nothing

        serve(out, port=args.port or 0, announce=lambda url: print(f"serving {url} (Ctrl-C stops)", flush=True))
    elif not args.quiet:
        print(f"open {index.resolve().as_uri()}", file=sys.stderr)
    return 0


def register(sub) -> None:
    """Add the ``view`` verb to the ``linbtf`` sub-parsers."""
    from ..render.evaluate import METHODS

    v = sub.add_parser(
        "view",
        help="write the relighting viewer of a model or BTF (a folder that works "
        "from disk), or with --format relight the Relight web format for OpenLIME",
    )
    v.add_argument("model", help="a linbtf model or BTF file (.npz, .btf, .zarr, image set)")
    v.add_argument(
        "--out",
        help="output folder, created; its parent must exist (default: MODEL-viewer or "
        "MODEL-relight in the current folder)",
    )
    v.add_argument(
        "--rank",
        type=rank_spec,
        help="components shown, each channel at most its own, or per channel (21/1/1) (default: each "
        "channel's own; required for a BTF, which is fitted)",
    )
    v.add_argument(
        "--format",
        choices=["viewer", "relight"],
        default="viewer",
        help="viewer: linbtf's relighting page; relight: the Relight web format (OpenLIME)",
    )
    add_force(v)
    add_report_options(v, json_help="print what was written as JSON", quiet_help="no 'open' line on stderr")
    g = v.add_argument_group("viewer")
    g.add_argument("--serve", action="store_true", help="serve the folder on 127.0.0.1 and print the address")
    g.add_argument("--port", type=int, help="with --serve: the port (default: any free one)")
    g.add_argument("--reference", help="the measured BTF, shown side by side with the model and the difference")
    g.add_argument(
        "--precision",
        choices=["u16", "u8", "f16"],
        help="coefficients as 16- or 8-bit integers with per-component scale and bias, or half floats (default u16)",
    )
    g.add_argument("--presets", type=int, help="measured pairs offered as presets (default 24)")
    r = v.add_argument_group("relight")
    r.add_argument("--view", type=int, help="which view of a multi-view BTF (index of its distinct views)")
    r.add_argument("--planes", type=int, help="PCA coefficient planes (default 9)")
    r.add_argument("--quality", type=int, help="JPEG quality (default 95)")
    r.add_argument(
        "--exposure",
        type=float,
        help="linear scale before sRGB (default: the capture's one exposure, "
        "linbtf.render.capture_exposure, as export and the viewer use)",
    )
    r.add_argument(
        "--method",
        choices=METHODS,
        help="fit the rbf basis samples so that OpenLIME's own blend of "
        "them relights as linbtf does with this method (smooth: the continuous angular model) at the "
        "measured lights and 60 unmeasured ones (default: none, each sample is its measured light's "
        "image, Relight's convention)",
    )
    add_encoding_option(v, "model", "reference")
    v.set_defaults(func=_cmd_view)
