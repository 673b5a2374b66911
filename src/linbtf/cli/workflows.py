"""Verbs on one's own data: ``import`` (photographs to a BTF), ``export`` (textures as images),
``compare`` (two BTFs or models)."""

from __future__ import annotations

import json
import sys


def _cmd_compare(args) -> int:
    from ..workflows import compare

    result = compare(args.reference, args.candidate, rank=args.rank)
    maps = [str(p) for p in result.write_maps(args.output)] if args.output else []
    if args.json:
        print(json.dumps({**result.to_dict(), "maps": maps}, indent=1))
    else:
        print(f"{args.candidate} against {args.reference}"
              + (f" at rank {result.rank}" if result.rank is not None else ""))
        for line in result.lines():
            print(f"  {line}")
        for p in maps:
            print(f"wrote {p}", file=sys.stderr)
    return 0


def register(sub) -> None:
    """Add this module's verbs to the ``linbtf`` sub-parsers."""
    c = sub.add_parser("compare", help="compare a BTF or model with a reference: relative error per channel, "
                       "PSNR, RMSE of log Y, per-texture errors, error maps",
                       description="Compare CANDIDATE against REFERENCE in linear RGB (both decoded with "
                       "linbtf.color.decode_rgb; a .btf file is evaluated from its factors).")
    c.add_argument("reference", help="the reference (measured) BTF, or any BTF/model file")
    c.add_argument("candidate", help="the BTF or model compared with it (same sampling and size)")
    c.add_argument("--rank", type=int, help="evaluate a candidate model at its first RANK components "
                   "(default: all)")
    c.add_argument("-o", "--output", metavar="DIR", help="write error maps (PNG) into DIR (default: none)")
    c.add_argument("--json", action="store_true", help="print the result as JSON, with every texture's error")
    c.set_defaults(func=_cmd_compare)
