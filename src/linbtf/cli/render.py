"""``linbtf render``: a model or BTF on a built-in Mitsuba 3 scene (:mod:`linbtf.render.scenes`)."""

from __future__ import annotations

import sys
import time

from ..errors import ArgumentError
from ._common import check_output, emit
from ._directions import direction_angles
from ._options import add_encoding_option, add_force, add_report_options, parse_resolution, positive_int


def _progress(done: int, total: int, seconds: float) -> None:
    from ..render.scenes import duration_text

    left = seconds / done * (total - done)
    end = "\n" if done == total else ""
    print(
        f"\rrendering: {done}/{total} spp, {duration_text(seconds)}, about {duration_text(left)} left   ",
        end=end,
        file=sys.stderr,
        flush=True,
    )


def _cmd_render(args) -> int:
    from ..render import scenes
    from ..render.mitsuba import llvm_library, load_material
    from ..workflows.layout import image_layout

    out = check_output(
        args.output, what="a rendering", suffixes=(".png", ".exr"), force=args.force, inputs=[args.model, args.envmap]
    )
    variant = args.variant or scenes.default_variant()
    scalar = variant == "scalar_rgb"
    res_default, spp_default = scenes.RENDER_DEFAULTS["scalar" if scalar else "jit"]
    resolution = res_default if args.resolution is None else parse_resolution(args.resolution)
    args.spp = spp_default if args.spp is None else args.spp
    if args.spp < 1:
        raise ArgumentError(f"--spp must be >= 1, got {args.spp}")
    light = None if args.light.lower() == "none" else direction_angles(args.light, "--light")
    view = direction_angles(args.view, "--view")
    if args.view != "0,0" and args.scene != "patch":
        raise ArgumentError("--view applies to the patch scene only (the other scenes have a fixed camera)")
    if view[0] >= 90 - 1e-9:
        # A direction on the horizon is a direction (the parser's rule), but a camera there sees the flat
        # patch edge-on: an image of nothing.
        raise ArgumentError(
            f"--view {args.view!r}: a camera on the horizon sees the patch edge-on; theta must be below 90 degrees"
        )
    material = load_material(
        args.model,
        rank=args.rank,
        scale=args.scale,
        cosine=args.cosine,
        method=args.method,
        sampler=args.sampler,
        filter=args.filter,
        stochastic=args.stochastic,
    )
    talk = not (args.quiet or args.json)
    (H, W), pixels = image_layout(material.source)
    if pixels is not None:
        # The material's texture is its columns; for photographs imported through a mask those are the
        # object's pixels alone, which tile the surface as a strip, not as the photograph.
        print(
            f"linbtf render: warning: {args.model} holds the {pixels.size} pixels inside a mask of a {W} x {H} "
            f"image; they texture the surface as a {pixels.size} x 1 strip, not as the image (import the "
            "photographs with --mask none to render the image)",
            file=sys.stderr,
        )

    def warn_scalar():
        # After the scene has loaded (a bad option is reported alone), before the long wait.
        per = scenes.estimate_seconds(material, variant=variant)
        total = per * resolution[0] * resolution[1] * args.spp
        why = "" if llvm_library() else " (LLVM 19 not found: apt-get install libllvm19 for llvm_ad_rgb)"
        print(
            f"linbtf render: warning: scalar_rgb{why} evaluates the material one sample at a time, about "
            f"{per * 1e6:.0f} us each here: {resolution[0]} x {resolution[1]} x {args.spp} spp takes about "
            f"{scenes.duration_text(total)}",
            file=sys.stderr,
        )

    t0 = time.perf_counter()
    rgb = scenes.render(
        material,
        scene=args.scene,
        light=light,
        envmap=args.envmap,
        ambient=args.ambient,
        view=view,
        resolution=resolution,
        spp=args.spp,
        max_depth=args.max_depth,
        seed=args.seed,
        variant=variant,
        progress=_progress if talk and sys.stderr.isatty() else None,
        started=warn_scalar if scalar and talk else None,
    )
    seconds = time.perf_counter() - t0
    scenes.write_image(out, rgb, exposure=args.exposure)
    import mitsuba as mi

    summary = {
        "output": str(out),
        "width": int(rgb.shape[1]),
        "height": int(rgb.shape[0]),
        "spp": args.spp,
        "variant": mi.variant(),
        "scene": args.scene,
        "seconds": seconds,
    }
    if args.json:
        emit(summary, True, [])
    elif not args.quiet:
        print(
            f"wrote {out} ({rgb.shape[1]} x {rgb.shape[0]}, {args.spp} spp, {mi.variant()}, "
            f"rendered in {seconds:.1f} s)",
            file=sys.stderr,
        )
    return 0


def register(sub) -> None:
    """Add ``render`` to the ``linbtf`` sub-parsers."""
    from ..render.evaluate import METHODS
    from ..render.mitsuba import COSINE_OPTIONS, FILTERS, RGB_VARIANTS, SAMPLERS
    from ..render.scenes import SCENES

    r = sub.add_parser(
        "render",
        help="render a model or BTF with Mitsuba 3 on a sphere, cloth, cylinder or flat patch (needs linbtf[mitsuba])",
    )
    r.add_argument("model", help="a fitted model or BTF: .npz, .zarr or UBO .btf")
    r.add_argument("-o", "--output", required=True, help="image to write: .png (tone-mapped sRGB) or .exr (linear)")
    r.add_argument(
        "--scene", choices=SCENES, default="sphere", help="the built-in scene the material is put on (default sphere)"
    )
    r.add_argument(
        "--light",
        default="45,30",
        metavar="THETA,PHI|X,Y,Z",
        help="direction of a directional light "
        "of unit irradiance, degrees (theta in [-90, 90]) or a vector, z towards the camera; 'none' for "
        "no directional light (default 45,30)",
    )
    r.add_argument("--envmap", help="lat-long environment map (.exr/.hdr), +y up (default: none)")
    r.add_argument("--ambient", type=float, default=0.0, help="radiance of a constant environment (default 0)")
    r.add_argument(
        "--view",
        default="0,0",
        metavar="THETA,PHI|X,Y,Z",
        help="patch scene: direction of the orthographic camera, below the horizon's 90 degrees (default 0,0)",
    )
    r.add_argument(
        "--spp", type=int, help="samples per pixel, rendered in up to 16 passes (default 64; 16 in scalar_rgb)"
    )
    r.add_argument("--resolution", help="W or W,H in pixels (default 512; 128 in scalar_rgb)")
    r.add_argument(
        "--variant",
        choices=RGB_VARIANTS,
        help="Mitsuba variant (default llvm_ad_rgb where LLVM 19 "
        "is found, else scalar_rgb, with a warning of the expected time); Ctrl-C stops after the "
        "current pass, writes nothing and exits 130",
    )
    r.add_argument(
        "--rank",
        type=positive_int,
        help="use the first RANK components of a model, each channel at most its own (default: each "
        "channel's own, e.g. all of a 21/1/1 model; cut a model per channel with linbtf convert --rank)",
    )
    r.add_argument("--scale", type=float, default=1.0, help="texture tiling: texel of frac(uv * SCALE) (default 1)")
    r.add_argument(
        "--cosine",
        choices=COSINE_OPTIONS,
        default="auto",
        help="whether the data includes the light's cosine (default auto: the file's cosine_in_data, else included)",
    )
    r.add_argument(
        "--method",
        choices=METHODS,
        default="interpolate",
        help="direction interpolation: interpolate (barycentric), nearest, or smooth (the continuous "
        "angular model, linbtf.render.angular) (default interpolate)",
    )
    r.add_argument(
        "--filter",
        choices=FILTERS,
        default="bilinear",
        help="texel filter: bilinear (default), "
        "nearest, or mipmap (bilinear over mip levels of the coefficient planes, by the pixel footprint)",
    )
    r.add_argument(
        "--stochastic",
        action="store_true",
        help="stochastic filtering: each sample reads one direction row and one texel, drawn by their "
        "weights, instead of all of them (3-5x faster for a model of rank 32 to 128; the same image "
        "in expectation, a little more noise per sample)",
    )
    r.add_argument(
        "--sampler",
        choices=SAMPLERS,
        default="lobes",
        help="BSDF sampling: a mixture with the model's mean-ABRDF lobes (default) or cosine-weighted alone",
    )
    r.add_argument("--max-depth", type=int, default=4, help="longest path (2: direct light only; default 4)")
    r.add_argument(
        "--exposure", type=float, help="PNG: scale before sRGB encoding (default: 99.5th percentile to white)"
    )
    r.add_argument("--seed", type=int, default=0, help="Mitsuba's sampler seed (default 0)")
    add_force(r)
    add_report_options(r, json_help="print what was written as JSON", quiet_help="no 'wrote' line on stderr")
    add_encoding_option(r, "model")
    r.set_defaults(func=_cmd_render)
