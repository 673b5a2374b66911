"""Verbs in coefficient space: ``search`` (nearest ABRDFs across a database) and ``classify`` (the nearest class basis)."""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import ShapeError
from ._common import read_basis, read_btf
from ._options import add_encoding_option, non_negative_int, positive_int, renamed_option


def _cmd_search(args) -> int:
    from ..similarity import AbrdfIndex
    from ..workflows.layout import column_at, image_layout, pixel_of

    basis = read_basis(args.basis)
    query = read_btf(args.query)
    index = AbrdfIndex(basis, dims=args.dims)
    layouts = {}  # each material's columns in its image: hits are named by pixel
    for f in args.database:
        btf = read_btf(f)
        index.add(btf)
        layouts[btf.name] = btf
    # x, y in the query's image (photographs imported through a mask: the pixel, not the column)
    (h, w), _ = image_layout(query)
    x = w // 2 if args.x is None else args.x
    y = h // 2 if args.y is None else args.y
    try:
        col = column_at(query, x, y)
    except ShapeError:
        if args.x is not None or args.y is not None:
            raise
        col = (query.shape[0] * query.shape[1]) // 2  # the image's centre lies outside the mask: the middle column
        x, y = pixel_of(query, col)
    Xq = basis.truncate(index.dims).project(query)[:, [col]]
    dist, mats, texels = index.query(Xq, top=args.top)
    hits = []
    for d, mname, t in zip(dist[0], mats[0], texels[0]):
        px, py = pixel_of(layouts[str(mname)], int(t)) if str(mname) in layouts else (None, None)
        hits.append({"material": str(mname), "texel": int(t), "x": px, "y": py, "distance": float(d)})
    result = {
        "query": str(args.query),
        "texel": [x, y],
        "dims": index.dims,
        "database_texels": index.size,
        "neighbours": hits,
    }
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        for hit in hits:
            where = f" (x {hit['x']}, y {hit['y']})" if hit["x"] is not None else ""
            print(f"{hit['material']:>20} texel {hit['texel']:>7}{where}  distance {hit['distance']:.5g}")
    return 0


def _cmd_classify(args) -> int:
    from ..similarity import classify

    btf = read_btf(args.file)
    bases = {}
    for f in args.bases:
        b = read_basis(f)
        bases[b.meta.get("name") or Path(f).stem] = b
    kind, errors = classify(btf, bases, args.basis_size)
    if args.json:
        print(json.dumps({"file": str(args.file), "class": kind, "projection_errors": errors}, indent=1))
    else:
        print(kind)
        for k, e in sorted(errors.items(), key=lambda kv: kv[1]):
            print(f"  {k:>12}: projection error {e:.5g}")
    return 0


def register(sub) -> None:
    """Add ``search`` and ``classify`` to the ``linbtf`` sub-parsers."""
    se = sub.add_parser("search", help="nearest ABRDFs of a query texel across a database")
    se.add_argument("query", help="the BTF whose texel is searched for")
    se.add_argument("--basis", required=True, help="the basis that codes the ABRDFs")
    se.add_argument("--database", nargs="+", required=True, help="BTF files to search")
    se.add_argument(
        "--x",
        type=non_negative_int,
        help="query pixel x in its image (photographs: the image, not the masked columns; default: centre)",
    )
    se.add_argument("--y", type=non_negative_int, help="query pixel y in its image (default: centre)")
    se.add_argument("--top", type=positive_int, default=5, help="neighbours listed")
    se.add_argument("--dims", type=positive_int, help="coefficients compared (default: the whole basis)")
    se.add_argument("--json", action="store_true", help="print the result as JSON")
    se.add_argument("-q", "--quiet", action="store_true", help="accepted for scripts; search shows no progress")
    add_encoding_option(se, "query", "database")
    se.set_defaults(func=_cmd_search)

    c = sub.add_parser("classify", help="the class of a material by the nearest class basis")
    c.add_argument("file", help="the BTF to classify")
    c.add_argument("--bases", nargs="+", required=True, help="one basis per class")
    c.add_argument("--basis-size", type=positive_int, help="basis vectors used per class (default: all)")
    renamed_option(c, "--size", "--basis-size", type=positive_int)
    c.add_argument("--json", action="store_true", help="print the result as JSON")
    c.add_argument("-q", "--quiet", action="store_true", help="accepted for scripts; classify shows no progress")
    add_encoding_option(c, "file")
    c.set_defaults(func=_cmd_classify)
