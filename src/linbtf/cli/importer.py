"""The ``import`` verb: one's own multi-light photographs (RTI, photometric stereo, psm, several views)
to a BTF file (:func:`linbtf.io.import_photographs`)."""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import ArgumentError
from ._common import check_output
from ._directions import parse_direction
from ._options import add_force


def _cmd_import(args) -> int:
    from .. import io
    from ..io.photographs import import_photographs

    folder = Path(args.folder)
    if not folder.exists():
        raise ArgumentError(f"{folder}: no such folder")
    if not folder.is_dir():
        raise ArgumentError(f"{folder}: a file, not a folder of photographs")
    if Path(args.output).suffix.lower() == ".btf":
        raise ArgumentError(
            f"-o {args.output}: the imported BTF is written as .npz or .zarr, as measured (a .btf "
            "holds a fitted model: linbtf convert OUT.npz MODEL.btf --rank K)"
        )
    check_output(args.output, what="the imported BTF", suffixes=(".npz", ".zarr"), force=args.force)
    view = parse_direction(args.view, "--view", index=False) if args.view else None
    btf = import_photographs(
        args.folder,
        lights=args.lights,
        intensities=args.intensities,
        mask=args.mask,
        view=view,
        encoding=args.encoding,
        object=args.object,
        progress=args.progress,
    )
    out = io.write(args.output, btf)
    m = btf.meta
    info = {
        "folder": str(args.folder),
        "output": str(out),
        "layout": m["layout"],
        "name": btf.name,
        "angle_pairs": btf.n,
        "lights": btf.sampling.grid[0] if btf.sampling.grid else None,
        "views": btf.sampling.grid[1] if btf.sampling.grid else None,
        "image_shape": m["image_shape"],
        "texels": btf.m,
        "masked": bool(m.get("masked")),
        "encoding": m["encoding"],
        "encoding_assumed": m["encoding_assumed"],
        "saturated_count": m["saturated_count"],
        "intensities_divided": m["intensities_divided"],
    }
    if args.json:
        print(json.dumps(info, indent=1))
    else:
        H, W = m["image_shape"]
        print(
            f"wrote {out}: {m['layout']} folder, {btf.n} angle pairs, {W} x {H} images, {btf.m} texels"
            + (" (masked)" if m.get("masked") else "")
            + f", encoding {m['encoding']}"
            + (" (assumed)" if m["encoding_assumed"] else "")
            + f", {m['saturated_count']} saturated values"
            + (", light intensities divided out" if m["intensities_divided"] else "")
        )
    return 0


def register(sub) -> None:
    """Add ``import`` to the ``linbtf`` sub-parsers."""
    from ..io.imagesets import ENCODING_CHOICES

    i = sub.add_parser(
        "import",
        help="multi-light photographs (RTI .lp, photometric stereo, psm, several views) to a BTF file",
        description="Read a folder of photographs into a BTF (.npz or .zarr). Layouts: an RTI .lp "
        "file; light_directions.txt (+ light_intensities.txt, mask.png, filenames.txt); the psm "
        "lists (lights.txt, NAME.txt); view_directions.txt naming one such folder per view. Every "
        "direction is in the sample frame (z = the sample's normal; for one camera looking along "
        "it, the camera frame with z towards the camera).",
    )
    i.add_argument("folder", help="the folder of photographs")
    i.add_argument("-o", "--output", required=True, help="output file: .npz or .zarr")
    i.add_argument(
        "--lights",
        help="light directions file (.lp or 'x y z' lines) instead of the one found (default: found in the folder)",
    )
    i.add_argument(
        "--intensities",
        help="per-image light intensities to divide out, 'r g b' or one value a line "
        "(default: light_intensities.txt where present)",
    )
    i.add_argument("--mask", help="mask image, non-zero inside (default: mask.png where present; none: every pixel)")
    i.add_argument(
        "--view",
        metavar="THETA,PHI|X,Y,Z",
        help="view direction of a one-view folder, degrees or a "
        "vector in the sample frame (default: 0,0,1, the normal)",
    )
    i.add_argument(
        "--object", help="psm layout: the object to import, e.g. cat (default: none; required for a psm root folder)"
    )
    enc = i.add_mutually_exclusive_group()
    enc.add_argument(
        "--encoding",
        choices=("auto",) + ENCODING_CHOICES,
        default="auto",
        help="transfer function of integer images: auto (default: sRGB for 8-bit images, the standard "
        "curve of JPEGs and PNGs without a profile, as RTI cameras write them; linear for 16-bit "
        "ones, the convention of photometric-stereo captures), srgb, gamma2.2 (a pure power, as "
        "other BTF tools read 8-bit images: darker in the shadows, 28%% at code 32), or linear "
        "(codes / max)",
    )
    enc.add_argument("--srgb", action="store_const", dest="encoding", const="srgb", help="the same as --encoding srgb")
    enc.add_argument(
        "--linear", action="store_const", dest="encoding", const="linear", help="the same as --encoding linear"
    )
    i.add_argument("--json", action="store_true", help="print what was imported as JSON")
    i.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    add_force(i)
    i.set_defaults(func=_cmd_import)
