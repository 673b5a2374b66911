"""Verbs on multiplexed acquisition: ``multiplex pattern|simulate|demux`` and ``experiment multiplex``.

``linbtf multiplex pattern 198 -o dome.npy`` writes the illumination patterns
for 198 lights (S-matrix blocks 191 + 7); ``linbtf multiplex simulate
btf.npz -o captures.npz`` captures every view of a BTF under those patterns
with the camera model; ``linbtf multiplex demux captures.npz -o out.npz
[--basis basis.npz]`` recovers the single-light images and denoises them
with a basis (``--denoise auto`` by default).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from ..errors import ArgumentError, ColorError, FormatError, SamplingError, ShapeError
from ._common import (
    add_encoding_option,
    add_force,
    check_output,
    emit,
    non_negative_int,
    positive_float,
    positive_int,
    read_basis,
    read_btf,
)

_CHANNELS = {"Y": "yuv", "R": "rgb", "G": "rgb", "B": "rgb"}


def _save_npz(path, **arrays) -> None:
    from .._atomic import atomic_write

    with atomic_write(path) as fh:
        np.savez_compressed(fh, **arrays)


def _cmd_pattern(args) -> int:
    from ..acquisition import multiplex as mx

    if args.output:
        # .npy is binary; any other name is the text form (rows of 0/1), as the help says
        check_output(args.output, what="the patterns", force=args.force)
    M = mx.pattern_matrix(args.lights, remainder=args.remainder)
    blocks = mx.block_orders(args.lights) if args.remainder == "blocks" else \
        [mx.best_order(args.lights)] + [1] * (args.lights - mx.best_order(args.lights))
    orders = sorted(set(blocks), reverse=True)
    info = {"lights": args.lights, "best_order": mx.best_order(args.lights), "blocks": blocks,
            "construction": [(mx.constructions(b) or ("-",))[0] for b in orders],
            "predicted_gain_per_block": {str(b): mx.predicted_gain(b) for b in orders}}
    lines = [f"{args.lights} lights: S-matrix blocks {' + '.join(map(str, blocks))}",
             *(f"  order {b} ({(mx.constructions(b) or ('-',))[0]}): predicted gain {mx.predicted_gain(b):.3f} "
               "(signal-independent noise)" for b in orders)]
    if args.output:
        from .._atomic import atomic_write

        out = Path(args.output)
        if out.suffix == ".npy":
            with atomic_write(out) as fh:
                np.save(fh, M)
        else:
            with atomic_write(out, "w") as fh:
                np.savetxt(fh, M, fmt="%d")
        info["output"] = str(out)
        emit(info, args.json, lines + [f"wrote {out}"])
    else:
        emit(info, args.json, lines, file=sys.stderr)
        np.savetxt(sys.stdout, M, fmt="%d")
    return 0


def _linear_matrix(btf, channel: str) -> np.ndarray:
    if channel not in _CHANNELS:
        raise ArgumentError(f"channel must be one of {sorted(_CHANNELS)} (linear radiance), got {channel!r}")
    return btf.to_color_model(_CHANNELS[channel]).matrix(channel)


def _errors_against(T: np.ndarray, A: np.ndarray) -> dict:
    """Errors of images A against the noise-free T (both (n, m), linear): relative, PSNR, and of the log.

    PSNR's peak is the range of T (of log T for the log), as ``linbtf compare`` has it; the log is
    ``log(max(x, 0) + eps)`` (:data:`linbtf.color.EPS`), so a noisy negative value counts as black.
    NaN (saturated, with ``--on-saturated nan``) counts as 0.
    """
    from ..color import EPS
    from ..linalg import psnr

    A = np.nan_to_num(np.asarray(A, dtype=np.float64))
    d = A - T
    mse = float(np.mean(d**2))
    lt, la = np.log(np.maximum(T, 0.0) + EPS), np.log(np.maximum(A, 0.0) + EPS)
    mse_log = float(np.mean((la - lt) ** 2))
    return {"relative_error": float(np.linalg.norm(d) / np.linalg.norm(T)),
            "psnr_db": float(psnr(mse, float(T.max() - T.min()))),
            "rmse_log": float(np.sqrt(mse_log)), "psnr_log_db": float(psnr(mse_log, float(lt.max() - lt.min())))}


def _cmd_simulate(args) -> int:
    from ..acquisition import multiplex as mx

    check_output(args.output, what="a capture file", suffixes=(".npz",), force=args.force, inputs=[args.file])
    btf = read_btf(args.file)
    if btf.sampling.grid is None:
        raise SamplingError(f"{args.file}: the sampling has no lights x views grid to multiplex over")
    lights, views = btf.sampling.grid
    B = _linear_matrix(btf, args.channel)
    Bv = B.reshape(views, lights, btf.m)
    M = np.eye(lights, dtype=np.uint8) if args.single else mx.pattern_matrix(lights)
    cam = mx.Camera(full_well=args.full_well, read_noise=args.read_noise, bits=args.bits, flux=args.flux)
    captured, variance, saturated, exposure, total = mx.capture_views(cam, Bv, M=M, scale=args.scale, demux=False,
                                                                      rng=args.seed, progress=not args.quiet)
    # stored (lights, views, m): one row per pattern, as demultiplex takes them
    _save_npz(args.output, patterns=M, captured=captured.transpose(1, 0, 2),
              saturated=saturated.transpose(1, 0, 2), variance=variance.transpose(1, 0, 2),
              exposure=exposure.T, truth=Bv.transpose(1, 0, 2), shape=np.array(btf.shape),
              channel=np.array(args.channel))
    info = {"output": str(args.output), "lights": lights, "views": views, "texels": btf.m,
            "channel": args.channel, "patterns": "single lights" if args.single else mx.block_orders(lights),
            "exposure_seconds": float(total), "saturated": int(saturated.sum())}
    emit(info, args.json, [
        f"wrote {args.output}: {views} views x {lights} "
        + ("single lights" if args.single else f"patterns (blocks {' + '.join(map(str, mx.block_orders(lights)))})")
        + f", {btf.m} texels, linear {args.channel}",
        f"exposure {total:.4g} s in all; {int(saturated.sum())} values saturated"])
    return 0


def _cmd_demux(args) -> int:
    from ..acquisition import multiplex as mx
    from ..acquisition.checks import transform_of

    if args.denoise is not None and not args.basis:
        raise ArgumentError("--denoise needs --basis (the basis that denoises)")
    if args.block is not None and (args.denoise or "auto") != "auto":
        raise ArgumentError(f"--block applies to --denoise auto only, not {args.denoise}")
    check_output(args.output, what="the images", suffixes=(".npz",), force=args.force,
                 inputs=[args.file, args.basis])
    try:
        f = np.load(args.file)
        M, C, sat, var = f["patterns"], f["captured"], f["saturated"], f["variance"]
        truth = f["truth"] if "truth" in f.files else None
        channel = str(f["channel"]) if "channel" in f.files else None
    except (OSError, KeyError, ValueError) as exc:
        raise FormatError(f"{args.file}: not a capture file of 'linbtf multiplex simulate' ({exc})") from None
    X = mx.demultiplex(M, C, saturated=sat, on_saturated=args.on_saturated)  # (lights, views, m)
    lights, views, m = X.shape
    rows = lambda A: A.transpose(1, 0, 2).reshape(views * lights, m)  # noqa: E731 - a one-line reshape beside its use; row = light + lights * view
    result = {"output": str(args.output), "lights": lights, "views": views}
    lines = [f"wrote {args.output}: {views * lights} demultiplexed images ({views} views x {lights} lights)"]
    D = rows(X)
    demuxed = D
    if args.basis:
        basis = read_basis(args.basis)
        if transform_of(basis.channel) != "linear":
            raise ColorError(f"{args.basis} codes {basis.channel!r} ({transform_of(basis.channel)}, colour model "
                              f"{basis.color_model!r}); the captures are linear radiance"
                              + (f" ({channel})" if channel else "") + ": train the basis on linear "
                              + (channel or "Y") + " (colour model yuv or rgb)")
        if basis.U.shape[0] != D.shape[0]:
            raise ShapeError(f"{args.basis} has {basis.U.shape[0]} rows, the captures {D.shape[0]} "
                              "(light x view) images: a basis of another sampling")
        if args.on_saturated == "nan" and np.isnan(D).any():
            raise ArgumentError("saturated values were set to NaN; denoise needs --on-saturated ignore or none saturated")
        V = rows(mx.demultiplexed_variance(M, var))
        method = args.denoise or "auto"
        options = {"block": args.block} if args.block is not None else {}
        D, info = mx.denoise(basis, D, method=method, noise_var=V, channel=channel, return_info=True, **options)
        result["denoised"] = {"basis": str(args.basis), "k": basis.k, "method": method,
                              **{k: v for k, v in info.items() if k not in ("method", "k")}}
        lines.append(f"denoised ({method}) with {args.basis} ({basis.k} vectors of {basis.channel})"
                     + (f"; kept on average {info['mean_kept']:.0%} of what lies outside the basis"
                        if "mean_kept" in info else ""))
    if truth is not None:
        T = rows(np.asarray(truth, dtype=np.float64))
        name = channel or "Y"
        stages = [("demultiplexed", demuxed)] + ([(f"denoised ({result['denoised']['method']})", D)]
                                                 if args.basis else [])
        result["against_truth"] = {label.split(" ")[0]: _errors_against(T, A) for label, A in stages}
        result["relative_error"] = result["against_truth"][stages[-1][0].split(" ")[0]]["relative_error"]
        lines.append(f"against the noise-free images ({name}): relative error, PSNR of {name} (dB), "
                     f"RMSE and PSNR (dB) of log {name}")
        for label, _ in stages:
            e = result["against_truth"][label.split(" ")[0]]
            lines.append(f"  {label:<18} {e['relative_error']:.4g}  {e['psnr_db']:.2f}  {e['rmse_log']:.4g}  "
                         f"{e['psnr_log_db']:.2f}")
    _save_npz(args.output, images=D)
    emit(result, args.json, lines)
    return 0


def _cmd_experiment(args) -> int:
    from ..experiments import multiplex

    check_output(args.out, what="the experiment", folder=True, force=args.force, option="--out")
    res = multiplex.run(args.out, per_kind=args.per_kind, size=args.size, turns=args.turns, rank=args.rank,
                        k=args.basis_size, tolerance=args.tolerance, psm=args.psm, rng=args.seed,
                        progress=not args.quiet)
    gains = {n: round(e["measured"], 4) for n, e in res["noise_gain"]["signal_independent"].items()}
    keep = ("multiplexed+project", "multiplexed+shrink", "multiplexed+auto")
    summary = {k: {kk: vv for kk, vv in v.items() if kk != "saving_range"}
               for k, v in res["summary"].items() if k in keep}
    if args.json:
        print(json.dumps({"noise_gain": gains, "summary": summary,
                          "report": str(Path(args.out).resolve() / "report.html")}))
        return 0
    print("S-matrix gain, measured: " + ", ".join(f"n = {n}: {g}" for n, g in gains.items()))
    for meth, v in summary.items():
        med = v["median_saving"]
        print(f"{meth}: median time saved {'-' if med is None else f'{med:.1%}'}; fails: {', '.join(v['fails']) or 'none'}")
    print(f"report: {Path(args.out).resolve() / 'report.html'}")
    return 0


def register(sub) -> None:
    """Add the ``multiplex`` verb and its sub-verbs."""
    p = sub.add_parser("multiplex", help="S-matrix illumination patterns, capture simulation, demultiplexing")
    verbs = p.add_subparsers(dest="multiplex_verb", metavar="ACTION", required=True)

    pa = verbs.add_parser("pattern", help="illumination patterns for N lights (S-matrix blocks)")
    pa.add_argument("lights", type=positive_int, help="number of light sources, e.g. 198")
    pa.add_argument("--remainder", choices=("blocks", "single"), default="blocks",
                    help="lights beyond the largest S-matrix order: further S-matrix blocks or one at a time")
    pa.add_argument("-o", "--output", help=".npy, or a text file of 0/1 rows (default: rows on stdout)")
    pa.add_argument("--json", action="store_true", help="print the summary as JSON")
    pa.add_argument("-q", "--quiet", action="store_true", help="accepted for scripts; pattern shows no progress")
    add_force(pa)
    pa.set_defaults(func=_cmd_pattern)

    si = verbs.add_parser("simulate", help="capture every view of a BTF under the patterns with a camera model")
    si.add_argument("file", help="a BTF file on a lights x views sampling")
    si.add_argument("-o", "--output", required=True, help="capture file (.npz)")
    si.add_argument("--channel", default="Y", choices=sorted(_CHANNELS), help="linear channel captured")
    si.add_argument("--single", action="store_true", help="single lights instead of multiplexed patterns")
    si.add_argument("--scale", type=positive_float, default=1.0,
                    help="time factor: up to 1 a factor on the auto exposures (< 1: faster, noisier), above 1 "
                         "whole numbers of averaged frames")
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
    de.add_argument("-o", "--output", required=True, help="images (.npz, key 'images', rows light + lights*view)")
    de.add_argument("--basis", help="a basis (.npz) on the same sampling and linear channel")
    de.add_argument("--denoise", choices=("auto", "project", "shrink", "wiener"),
                    help="with --basis: the denoising (default auto: shrinkage where the basis fits, the "
                         "demultiplexed values where it does not)")
    de.add_argument("--block", type=positive_int, help="auto: texels per decision (default 16)")
    de.add_argument("--on-saturated", default="raise", choices=("raise", "nan", "ignore"),
                    help="saturated captures: an error, NaN where they reach, or used as they are")
    de.add_argument("--json", action="store_true", help="print the summary as JSON")
    de.add_argument("-q", "--quiet", action="store_true", help="accepted for scripts; demux shows no progress")
    add_force(de)
    de.set_defaults(func=_cmd_demux)


def register_experiments(experiments) -> None:
    """Add ``linbtf experiment multiplex``."""
    e = experiments.add_parser("multiplex", help="S-matrix noise gain, acquisition time at equal error, psm photos")
    e.add_argument("--out", default="experiment-multiplex", help="output folder")
    e.add_argument("--per-kind", type=positive_int, default=4, help="synthetic materials per kind")
    e.add_argument("--size", type=positive_int, default=24, help="texels per side of the synthetic materials")
    e.add_argument("--turns", type=positive_int, default=3, help="Dome II sample turns (the paper: 12)")
    e.add_argument("--rank", type=positive_int, default=128, help="per-material linear-Y fit rank")
    e.add_argument("--basis-size", type=positive_int, default=256, help="basis size")
    e.add_argument("--tolerance", type=positive_float, default=0.1,
                   help="equal error: within this fraction of the reference")
    e.add_argument("--psm", help="the psm photographs (default shared/data/psm if present)")
    e.add_argument("--seed", type=non_negative_int, default=0, help="random seed")
    e.add_argument("--json", action="store_true", help="print the summary as JSON")
    e.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    add_force(e)
    e.set_defaults(func=_cmd_experiment)
