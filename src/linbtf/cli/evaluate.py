"""``linbtf evaluate``: fit on some directions, predict the held-out ones, compare with the baselines.

Parse, call :func:`linbtf.workflows.evaluate.evaluate`, print.
"""

from __future__ import annotations

import json
import sys

from ..errors import ArgumentError


def _list(text: str, what: str) -> list[str]:
    items = [p.strip() for p in str(text).split(",") if p.strip()]
    if not items:
        raise ArgumentError(f"{what} {text!r}: an empty list")
    return items


def _ranks(text: str) -> list:
    """``9,16`` -> [9, 16]; ``9,21/1/1`` -> [9, (21, 1, 1)], in the order given (the table's rows)."""
    import argparse

    from ._options import rank_spec

    try:
        return [rank_spec(p) for p in _list(text, "--rank")]
    except argparse.ArgumentTypeError as exc:
        raise ArgumentError(f"--rank {text!r}: {exc}") from None


def _cmd_evaluate(args) -> int:
    from ..workflows.evaluate import evaluate
    from ._common import check_output, read_btf

    if args.output:
        check_output(
            args.output, what="the figure", suffixes=(".png", ".pdf", ".svg"), force=args.force, inputs=[args.file]
        )
    baselines = () if args.baselines.strip().lower() == "none" else _list(args.baselines, "--baselines")
    ranks, cms = _ranks(args.rank), _list(args.color_model, "--color-model")
    btf = read_btf(args.file)  # as linbtf fit reads it (floored lossy values reported on stderr)
    result = evaluate(
        btf,
        name=str(args.file),
        holdout=args.holdout,
        ranks=ranks,
        color_models=cms,
        method=args.method,
        baselines=baselines,
        seed=args.seed,
        progress=args.progress,
    )
    figure = str(result.write_figure(args.output)) if args.output else None
    if args.json:
        print(json.dumps({**result.to_json(), "figure": figure}, indent=1))
    else:
        for line in result.lines():
            print(line)
    if figure and not args.quiet:
        print(f"wrote {figure}", file=sys.stderr)
    return 0


def register(sub) -> None:
    """Add ``evaluate`` to the ``linbtf`` sub-parsers."""
    from ._options import add_force, non_negative_int

    e = sub.add_parser(
        "evaluate",
        help="held-out evaluation: fit on some directions, predict the others; PSNR, "
        "SSIM and relative error against PTM, HSH, nearest and kNN",
        description="Hold out some rows (angle pairs) of FILE, fit the model on the rest, predict "
        "the held-out textures (linbtf.render.texture) and measure them: PSNR in 8-bit sRGB, SSIM "
        "(Wang et al. 2004, 11x11 Gaussian, sigma 1.5) and the relative error in linear RGB, per "
        "direction and in the mean, beside the baselines on the same split, with bytes per pixel "
        "(the model's basis included).",
    )
    e.add_argument(
        "file",
        help="a BTF file (.npz, .zarr, .btf, image set), read as linbtf fit reads it; "
        "photographs: linbtf import FOLDER -o FILE.npz first",
    )
    e.add_argument(
        "--holdout",
        default="every:5",
        help="held-out rows: every:K (rows 0, K, 2K, ...), random:F "
        "(a fraction, drawn with --seed), rows:I,J,... or loo (each row in turn)",
    )
    e.add_argument("--seed", type=non_negative_int, default=0, help="seed of random:F")
    e.add_argument(
        "--rank",
        default="9",
        help="model rank(s), comma-separated, e.g. 9,16; an entry may give "
        "each channel its own rank, '/'-separated in channel order (ubo2014: logY/U/V), e.g. "
        "9,21/1/1: fitted at the largest, then truncated per channel",
    )
    e.add_argument(
        "--color-model", default="ubo2014", help="colour model(s) of the fit, comma-separated: rgb, yuv, ubo2014"
    )
    e.add_argument(
        "--method",
        default=None,
        help="how the model is evaluated between measured directions: one "
        "of linbtf.render.METHODS: smooth (the continuous angular model), interpolate (barycentric), "
        "nearest (default: linbtf.render.texture's own)",
    )
    e.add_argument("--baselines", default="ptm,hsh2,hsh3,nearest,knn", help="baselines, comma-separated, or none")
    e.add_argument("--json", action="store_true", help="print every direction's numbers as JSON")
    e.add_argument("-o", "--output", metavar="FIGURE.png", help="write the per-light PSNR figure (default: none)")
    e.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    add_force(e)
    e.set_defaults(func=_cmd_evaluate)
