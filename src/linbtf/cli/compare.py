"""The ``compare`` verb: a BTF or model against a reference, per channel, per texture, per texel, with error maps."""

from __future__ import annotations

import json
import math
import sys

from ..errors import ArgumentError
from ._common import check_output
from ._options import add_encoding_option, add_force, add_report_options, positive_float, rank_spec


def _cmd_compare(args) -> int:
    from ..model import rank_label
    from ..workflows import compare

    if args.vmax is not None and not args.output:
        raise ArgumentError("--vmax sets the error maps' colour scale; it needs -o DIR")
    if args.vmax is not None and not (math.isfinite(args.vmax) and args.vmax > 0):
        raise ArgumentError(f"--vmax must be a positive number, got {args.vmax!r}")
    if args.output:
        check_output(
            args.output, what="the error maps", folder=True, force=args.force, inputs=[args.reference, args.candidate]
        )
    result = compare(args.reference, args.candidate, rank=args.rank, exposure=args.exposure)
    maps = [str(p) for p in result.write_maps(args.output, vmax=args.vmax)] if args.output else []
    if args.json:
        print(json.dumps({**result.to_dict(), "maps": maps}, indent=1))
    else:
        print(
            f"{args.candidate} against {args.reference}"
            + (f" at rank {rank_label(result.rank)}" if result.rank is not None else "")
        )
        for line in result.lines():
            print(f"  {line}")
        for p in maps:
            if not args.quiet:
                print(f"wrote {p}", file=sys.stderr)
    return 0


def register(sub) -> None:
    """Add ``compare`` to the ``linbtf`` sub-parsers."""
    c = sub.add_parser(
        "compare",
        help="compare a BTF or model with a reference: relative error per channel, "
        "PSNR, RMSE of log Y, per-texture errors, error maps",
        description="Compare CANDIDATE against REFERENCE in linear RGB (both decoded with "
        "linbtf.color.decode_rgb; a .btf file is evaluated from its factors).",
    )
    c.add_argument("reference", help="the reference (measured) BTF, or any BTF/model file")
    c.add_argument(
        "candidate",
        help="the BTF or model compared with it (same sampling and size); a .ptm, .rti or Relight "
        "folder (a function of the light) is evaluated at the reference's lights and pixels",
    )
    c.add_argument(
        "--rank",
        type=rank_spec,
        help="evaluate a candidate model at its first RANK components, each channel at most its own, "
        "or per channel (21/1/1) (default: each channel's own)",
    )
    c.add_argument(
        "-o",
        "--output",
        metavar="DIR",
        help="write error maps (PNG) into the folder DIR, created (its parent must exist; default: none)",
    )
    c.add_argument(
        "--vmax",
        type=float,
        help="top of the error maps' colour scales, shared by both maps (give "
        "the same value to compare the maps of several candidates; default: each map's own 99.5th "
        "percentile)",
    )
    c.add_argument(
        "--exposure",
        type=positive_float,
        help="a .ptm/.rti candidate: the exposure it was written at, divided out (default: the "
        "reference's capture exposure, export's own default; a Relight folder records its own)",
    )
    add_force(c)
    add_report_options(
        c, json_help="print the result as JSON, with every texture's error", quiet_help="no 'wrote' lines on stderr"
    )
    add_encoding_option(c, "reference", "candidate")
    c.set_defaults(func=_cmd_compare)
