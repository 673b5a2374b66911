"""Verbs on one's own data: ``import`` (photographs to a BTF), ``export`` (textures as images),
``compare`` (two BTFs or models)."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from ..errors import ArgumentError, LinbtfError
from ._common import add_encoding_option, add_force, add_report_options, check_output, parse_direction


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


def _cmd_export_rti(args) -> int:
    from ..workflows.rtifiles import write_rti_file

    suffix = ".rti" if args.format == "rti" else ".ptm"
    if Path(args.output).suffix.lower() != suffix:
        raise ArgumentError(f"-o {args.output}: --format {args.format} writes a {suffix} file")
    given = [o for o in ("light", "method") if getattr(args, o) not in (None, "interpolate")]
    if given:
        raise ArgumentError(f"--{given[0]} does not apply to --format {args.format} (the file holds every light)")
    check_output(args.output, what=f"the {suffix} file", suffixes=(suffix,), force=args.force, inputs=[args.file])
    view = None
    if args.view is not None:
        if not args.view.strip().isdigit():
            raise ArgumentError(f"--view {args.view}: --format {args.format} takes the INDEX of a distinct view")
        view = int(args.view)
    result = write_rti_file(args.file, args.output, fmt=args.format, rank=args.rank, view=view, exposure=args.exposure)
    if args.json:
        print(json.dumps({"file": str(args.file), **result}, indent=1))
    else:
        print(
            f"wrote {result['output']} ({args.format}: {result['lights']} lights fitted, "
            f"{result['fit_psnr_db']} dB against them before quantisation, exposure {result['exposure']:g})"
        )
    return 0


def _per_pixel_file(path) -> bool:
    from .. import io

    try:
        return io.detect(path) in ("ptm", "rti", "relight")
    except LinbtfError:  # an unreadable input: export's own read names what is wrong
        return False


def _cmd_export_file_light(args, light, view) -> int:
    """A .ptm / .rti / Relight folder at a light direction: the file's own function, evaluated exactly."""
    from ..workflows.rtifiles import export_file_light

    if view is not None and (
        isinstance(view, int) and view != 0 or not isinstance(view, int) and abs(float(view[2]) - 1.0) > 1e-9
    ):
        raise ArgumentError(f"--view {args.view}: {args.file} holds one view (the camera on the normal: index 0)")
    if args.method != "interpolate" or args.rank is not None:
        raise ArgumentError(
            f"--{'method' if args.method != 'interpolate' else 'rank'} does not apply to "
            f"{args.file} at a light direction (its own function of the light is evaluated)"
        )
    result = export_file_light(args.file, args.output, light, exposure=args.exposure)
    if args.json:
        print(json.dumps({"file": str(args.file), **result}, indent=1))
    else:
        print(
            f"wrote {result['output']}: {args.file}'s own function at light {args.light[0]}, exposure "
            f"{result['exposure']:g}"
            + (f", {result['negative_count']} negative values set to 0" if result["negative_count"] else "")
        )
    return 0


def _cmd_export(args) -> int:
    from ..workflows import export
    from ..workflows.export import IMAGE_FORMATS, LIGHT_FIELD, light_outputs
    from ..workflows.rtifiles import RTI_FORMATS

    if args.format in RTI_FORMATS:
        return _cmd_export_rti(args)

    # img.png / img.exr is one image; any other name is a folder of them (export's own rule).
    one = Path(args.output).suffix.lower() in IMAGE_FORMATS
    if Path(args.output).suffix and not one and not Path(args.output).is_dir():
        raise ArgumentError(
            f"-o {args.output}: an image is written as .png or .exr (or name a folder, without an extension)"
        )
    lights = [parse_direction(text, "--light") for text in args.light or ()]
    several = len(lights) > 1 or LIGHT_FIELD in Path(args.output).name
    if several:
        lights = lights or [None]  # -o 'NAME-{i}.png' alone: the default light, as NAME-0.png
        if not one:
            raise ArgumentError(
                f"-o {args.output}: several --light are written as image files: -o NAME.png "
                "(NAME-0.png, NAME-1.png, ...) or -o 'NAME-{i}.png'"
            )
        for path in light_outputs(args.output, len(lights)):  # every output checked before any work
            check_output(path, what="an image", force=args.force, inputs=[args.file])
    else:
        check_output(
            args.output, what="an image" if one else "the images", folder=not one, force=args.force, inputs=[args.file]
        )

    view = parse_direction(args.view, "--view") if args.view is not None else None
    if one and not several and lights and not isinstance(lights[0], int) and _per_pixel_file(args.file):
        return _cmd_export_file_light(args, lights[0], view)
    result = export(
        args.file,
        args.output,
        light=None if several or not lights else lights[0],
        view=view,
        rank=args.rank,
        method=args.method,
        exposure=args.exposure,
        fmt=args.format,
        lights=lights if several else None,
    )
    if args.json:
        print(json.dumps({"file": str(args.file), "output": str(args.output), "images": result.images}, indent=1))
    else:
        for line in result.lines():
            print(line)
    return 0


def _cmd_compare(args) -> int:
    from ..workflows import compare

    if args.vmax is not None and not args.output:
        raise ArgumentError("--vmax sets the error maps' colour scale; it needs -o DIR")
    if args.vmax is not None and not (math.isfinite(args.vmax) and args.vmax > 0):
        raise ArgumentError(f"--vmax must be a positive number, got {args.vmax!r}")
    if args.output:
        check_output(
            args.output, what="the error maps", folder=True, force=args.force, inputs=[args.reference, args.candidate]
        )
    result = compare(args.reference, args.candidate, rank=args.rank)
    maps = [str(p) for p in result.write_maps(args.output, vmax=args.vmax)] if args.output else []
    if args.json:
        print(json.dumps({**result.to_dict(), "maps": maps}, indent=1))
    else:
        print(
            f"{args.candidate} against {args.reference}"
            + (f" at rank {result.rank}" if result.rank is not None else "")
        )
        for line in result.lines():
            print(f"  {line}")
        for p in maps:
            if not args.quiet:
                print(f"wrote {p}", file=sys.stderr)
    return 0


def register(sub) -> None:
    """Add this module's verbs to the ``linbtf`` sub-parsers."""
    from ..io.imagesets import ENCODING_CHOICES
    from ..render.evaluate import METHODS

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

    e = sub.add_parser(
        "export",
        help="textures of a BTF or model at any (light, view) as PNG (sRGB) or EXR (linear float)",
        description="Write the texture of one (light, view) pair (-o img.png|img.exr), of several "
        "lights of one view (--light repeated), or of every light of one view (-o DIR). Directions: "
        "an INDEX (--view: of the sampling's distinct views; --light: of the lights measured from "
        "that view), THETA,PHI in degrees, or X,Y,Z, in the "
        "sample frame (z = normal). Masked photographs go back into their image.",
    )
    e.add_argument("file", help="a BTF or model file (.npz, .zarr, .btf, image set)")
    e.add_argument("-o", "--output", required=True, help="img.png, img.exr, or a folder (one image per light)")
    e.add_argument(
        "--light",
        metavar="INDEX|THETA,PHI|X,Y,Z",
        action="append",
        help="light (default: index 0); repeated, one image per light, named NAME-0.png, NAME-1.png, "
        "... after -o NAME.png (the light's position on the command line), or where -o has {i}; all "
        "with one exposure",
    )
    e.add_argument("--view", metavar="INDEX|THETA,PHI|X,Y,Z", help="view (default: index 0)")
    e.add_argument(
        "--method",
        choices=METHODS,
        default="interpolate",
        help="directions between the measured ones: interpolate (barycentric over the 2-3 nearest), "
        "nearest (the nearest measured pair) or smooth (the continuous angular model: a smooth function "
        "of the light per view, chosen by leave-one-out) (default: interpolate); indices are always the "
        "measured pair",
    )
    e.add_argument("--rank", type=int, help="a model's first RANK components (default: all)")
    e.add_argument(
        "--exposure",
        type=float,
        help="PNG: linear scale before sRGB encoding (default: the capture's "
        "one exposure, the 99.5th percentile of its measured images to white, the same for every light "
        "and for `linbtf view`; stated in the output)",
    )
    e.add_argument(
        "--format",
        choices=("png", "exr", "ptm", "ptm-lrgb", "rti"),
        help="image format of a folder output (default: png); or a per-pixel file of every light of "
        "one view for RTIViewer and Relight: ptm (PTM 1.2 RGB), ptm-lrgb (PTM 1.2 LRGB) or rti (HSH "
        "order 3), fitted to the view's measured lights (-o FILE.ptm / FILE.rti; --view: an INDEX)",
    )
    add_force(e)
    add_report_options(
        e, json_help="print what was written as JSON", quiet_help="accepted for scripts; export shows no progress"
    )
    add_encoding_option(e, "file")
    e.set_defaults(func=_cmd_export)

    c = sub.add_parser(
        "compare",
        help="compare a BTF or model with a reference: relative error per channel, "
        "PSNR, RMSE of log Y, per-texture errors, error maps",
        description="Compare CANDIDATE against REFERENCE in linear RGB (both decoded with "
        "linbtf.color.decode_rgb; a .btf file is evaluated from its factors).",
    )
    c.add_argument("reference", help="the reference (measured) BTF, or any BTF/model file")
    c.add_argument("candidate", help="the BTF or model compared with it (same sampling and size)")
    c.add_argument("--rank", type=int, help="evaluate a candidate model at its first RANK components (default: all)")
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
    add_force(c)
    add_report_options(
        c, json_help="print the result as JSON, with every texture's error", quiet_help="no 'wrote' lines on stderr"
    )
    add_encoding_option(c, "reference", "candidate")
    c.set_defaults(func=_cmd_compare)
