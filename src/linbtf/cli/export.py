"""The ``export`` verb: textures of a BTF or model at any (light, view) as PNG or EXR, and one view as .ptm/.rti."""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import ArgumentError, LinbtfError
from ._common import check_output
from ._directions import parse_direction
from ._options import add_encoding_option, add_force, add_report_options, rank_spec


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
        ridge = f", ridge {result['ridge']:g}: least squares lost more to 8 bits" if result["ridge"] else ""
        print(
            f"wrote {result['output']} ({args.format}: {result['lights']} lights fitted, {result['file_psnr_db']} dB "
            f"against them as written, {result['fit_psnr_db']} dB before quantisation{ridge}, "
            f"exposure {result['exposure']:g})"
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


def register(sub) -> None:
    """Add ``export`` to the ``linbtf`` sub-parsers."""
    from ..render.evaluate import METHODS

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
    e.add_argument(
        "--rank",
        type=rank_spec,
        help="a model's first RANK components, each channel at most its own, or per channel (21/1/1) "
        "(default: each channel's own)",
    )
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
