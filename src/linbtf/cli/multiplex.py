"""``linbtf multiplex simulate|demux`` (and the group, with :mod:`.multiplex_pattern` for ``pattern``).

``linbtf multiplex pattern 198 -o dome.npy`` writes the illumination patterns
for 198 lights (S-matrix blocks 191 + 7); ``linbtf multiplex simulate
btf.npz -o captures.npz`` captures every view of a BTF under those patterns
with the camera model; ``linbtf multiplex demux captures.npz -o out.npz
[--basis basis.npz]`` recovers the single-light images and denoises them
with a basis (``--denoise auto`` by default).
"""

from __future__ import annotations

from ..errors import ArgumentError, SamplingError
from ._common import check_output, emit, read_basis, read_btf
from ._options import add_encoding_option, add_force, non_negative_int, positive_float, positive_int


def _cmd_simulate(args) -> int:
    from ..acquisition import multiplex as mx
    from ..io import captures as cf
    from ..workflows.multiplex import simulate_captures

    check_output(args.output, what="a capture file", suffixes=(".npz",), force=args.force, inputs=[args.file])
    btf = read_btf(args.file)
    if btf.sampling.grid is None:
        raise SamplingError(f"{args.file}: the sampling has no lights x views grid to multiplex over")
    cam = mx.Camera(full_well=args.full_well, read_noise=args.read_noise, bits=args.bits, flux=args.flux)
    c = simulate_captures(
        btf,
        channel=args.channel,
        single=args.single,
        camera=cam,
        scale=args.scale,
        rng=args.seed,
        progress=args.progress,
    )
    cf.write(args.output, c)
    patterns = "single lights" if args.single else mx.block_orders(c.lights)
    info = {
        "output": str(args.output),
        "lights": c.lights,
        "views": c.views,
        "texels": btf.m,
        "channel": args.channel,
        "patterns": patterns,
        "exposure_seconds": c.exposure_seconds,
        "saturated": int(c.saturated.sum()),
    }
    what = patterns if args.single else f"patterns (blocks {' + '.join(map(str, patterns))})"
    emit(
        info,
        args.json,
        [
            f"wrote {args.output}: {c.views} views x {c.lights} {what}, {btf.m} texels, linear {args.channel}",
            f"exposure {info['exposure_seconds']:.4g} s in all; {info['saturated']} values saturated",
        ],
    )
    return 0


def _cmd_demux(args) -> int:
    from ..io import captures as cf
    from ..workflows.multiplex import demultiplex_captures

    if args.denoise is not None and not args.basis:
        raise ArgumentError("--denoise needs --basis (the basis that denoises)")
    if args.block is not None and (args.denoise or "auto") != "auto":
        raise ArgumentError(f"--block applies to --denoise auto only, not {args.denoise}")
    check_output(args.output, what="the images", suffixes=(".npz",), force=args.force, inputs=[args.file, args.basis])
    captures = cf.read(args.file, kind="captures")
    basis = read_basis(args.basis) if args.basis else None
    res = demultiplex_captures(
        captures,
        basis=basis,
        denoise=args.denoise,
        block=args.block,
        on_saturated=args.on_saturated,
        basis_label=str(args.basis),
    )
    L, V = captures.lights, captures.views
    result = {"output": str(args.output), "lights": L, "views": V}
    lines = [f"wrote {args.output}: {V * L} demultiplexed images ({V} views x {L} lights)"]
    if basis is not None:
        info = res.denoised
        result["denoised"] = {"basis": str(args.basis), **info}
        lines.append(
            f"denoised ({info['method']}) with {args.basis} ({basis.k} vectors of {basis.channel})"
            + (
                f"; kept on average {info['mean_kept']:.0%} of what lies outside the basis"
                if "mean_kept" in info
                else ""
            )
        )
    if res.against_truth:
        name = captures.channel
        result["against_truth"] = res.against_truth
        result["relative_error"] = res.against_truth[list(res.against_truth)[-1]]["relative_error"]
        lines.append(
            f"against the noise-free images ({name}): relative error, PSNR of {name} (dB), "
            f"RMSE and PSNR (dB) of log {name}"
        )
        for stage, e in res.against_truth.items():
            label = f"denoised ({info['method']})" if stage == "denoised" else stage
            lines.append(
                f"  {label:<18} {e['relative_error']:.4g}  {e['psnr_db']:.2f}  {e['rmse_log']:.4g}  "
                f"{e['psnr_log_db']:.2f}"
            )
    cf.write(args.output, res.images)
    emit(result, args.json, lines)
    return 0


def register(sub) -> None:
    """Add the ``multiplex`` verb and its sub-verbs."""
    p = sub.add_parser("multiplex", help="S-matrix illumination patterns, capture simulation, demultiplexing")
    verbs = p.add_subparsers(dest="multiplex_verb", metavar="ACTION", required=True)
    from .multiplex_pattern import register as register_pattern

    register_pattern(verbs)

    si = verbs.add_parser("simulate", help="capture every view of a BTF under the patterns with a camera model")
    si.add_argument("file", help="a BTF file on a lights x views sampling")
    si.add_argument("-o", "--output", required=True, help="capture file (.npz; the format of linbtf.io.captures)")
    si.add_argument("--channel", default="Y", choices=("B", "G", "R", "Y"), help="linear channel captured")
    si.add_argument("--single", action="store_true", help="single lights instead of multiplexed patterns")
    si.add_argument(
        "--scale",
        type=positive_float,
        default=1.0,
        help="time factor: up to 1 a factor on the auto exposures (< 1: faster, noisier), above 1 "
        "whole numbers of averaged frames",
    )
    si.add_argument("--full-well", type=positive_float, default=20000.0, help="electrons")
    si.add_argument("--read-noise", type=float, default=10.0, help="electrons rms")
    si.add_argument("--bits", type=positive_int, default=12, help="ADC resolution")
    si.add_argument("--flux", type=positive_float, default=1e5, help="electrons per second from unit radiance")
    si.add_argument("--seed", type=non_negative_int, default=0, help="random seed")
    si.add_argument("--json", action="store_true", help="print the summary as JSON")
    si.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    add_force(si)
    add_encoding_option(si, "file")
    si.set_defaults(func=_cmd_simulate)

    de = verbs.add_parser("demux", help="single-light images from captures, optionally denoised by a basis")
    de.add_argument("file", help="capture file of 'multiplex simulate'")
    de.add_argument(
        "-o",
        "--output",
        required=True,
        help="the demultiplexed images (.npz, a linbtf file every verb reads: key 'images', rows light + "
        "lights*view; see linbtf.io.captures)",
    )
    de.add_argument("--basis", help="a basis (.npz) on the same sampling and linear channel")
    de.add_argument(
        "--denoise",
        choices=("auto", "project", "shrink", "wiener"),
        help="with --basis: the denoising (default auto: shrinkage where the basis fits, the "
        "demultiplexed values where it does not)",
    )
    de.add_argument("--block", type=positive_int, help="auto: texels per decision (default 16)")
    de.add_argument(
        "--on-saturated",
        default="raise",
        choices=("raise", "nan", "ignore"),
        help="saturated captures: an error, NaN where they reach, or used as they are",
    )
    de.add_argument("--json", action="store_true", help="print the summary as JSON")
    de.add_argument("-q", "--quiet", action="store_true", help="accepted for scripts; demux shows no progress")
    add_force(de)
    de.set_defaults(func=_cmd_demux)
