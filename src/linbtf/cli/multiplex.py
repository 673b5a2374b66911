"""Verbs on multiplexed acquisition: ``multiplex pattern|simulate|demux`` and ``experiment multiplex``.

``linbtf multiplex pattern 198 -o dome.npy`` writes the illumination patterns
for 198 lights (S-matrix blocks 191 + 7); ``linbtf multiplex simulate
btf.npz -o captures.npz`` captures every view of a BTF under those patterns
with the camera model; ``linbtf multiplex demux captures.npz -o out.npz
[--basis basis.npz --denoise shrink]`` recovers the single-light images and
denoises them with a basis.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from ..errors import LinbtfError
from ._common import read_basis, read_btf

_CHANNELS = {"Y": "yuv", "R": "rgb", "G": "rgb", "B": "rgb"}


def _save_npz(path, **arrays) -> None:
    from .._atomic import atomic_write

    with atomic_write(path) as fh:
        np.savez_compressed(fh, **arrays)


def _cmd_pattern(args) -> int:
    from ..acquisition import multiplex as mx

    M = mx.pattern_matrix(args.lights, remainder=args.remainder)
    blocks = mx.block_orders(args.lights) if args.remainder == "blocks" else \
        [mx.best_order(args.lights)] + [1] * (args.lights - mx.best_order(args.lights))
    info = {"lights": args.lights, "best_order": mx.best_order(args.lights), "blocks": blocks,
            "construction": [(mx.constructions(b) or ("-",))[0] for b in sorted(set(blocks), reverse=True)],
            "predicted_gain_per_block": {str(b): mx.predicted_gain(b) for b in sorted(set(blocks), reverse=True)}}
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
        print(json.dumps(info))
    else:
        print(json.dumps(info), file=sys.stderr)
        np.savetxt(sys.stdout, M, fmt="%d")
    return 0


def _linear_matrix(btf, channel: str) -> np.ndarray:
    if channel not in _CHANNELS:
        raise LinbtfError(f"channel must be one of {sorted(_CHANNELS)} (linear radiance), got {channel!r}")
    return btf.to_color_model(_CHANNELS[channel]).matrix(channel)


def _cmd_simulate(args) -> int:
    from tqdm.auto import tqdm

    from ..acquisition import multiplex as mx

    btf = read_btf(args.file)
    if btf.sampling.grid is None:
        raise LinbtfError(f"{args.file}: the sampling has no lights x views grid to multiplex over")
    lights, views = btf.sampling.grid
    B = _linear_matrix(btf, args.channel)
    Bv = B.reshape(views, lights, btf.m)
    M = np.eye(lights, dtype=np.uint8) if args.single else mx.pattern_matrix(lights)
    cam = mx.Camera(full_well=args.full_well, read_noise=args.read_noise, bits=args.bits, flux=args.flux)
    gen = np.random.default_rng(args.seed)
    captured = np.empty((lights, views, btf.m), np.float32)
    saturated = np.empty(captured.shape, bool)
    variance = np.empty(captured.shape, np.float32)
    exposure = np.empty((lights, views))
    for v in tqdm(range(views), desc="capture", unit="view", disable=args.quiet):
        cap = mx.acquire(cam, Bv[v], M, scale=args.scale, rng=gen)
        captured[:, v], saturated[:, v], variance[:, v], exposure[:, v] = (cap.values, cap.saturated,
                                                                           cap.variance, cap.exposure)
    _save_npz(args.output, patterns=M, captured=captured, saturated=saturated, variance=variance,
              exposure=exposure, truth=Bv.transpose(1, 0, 2), shape=np.array(btf.shape))
    print(json.dumps({"output": str(args.output), "lights": lights, "views": views, "texels": btf.m,
                      "patterns": "single lights" if args.single else mx.block_orders(lights),
                      "exposure_seconds": float(exposure.sum()), "saturated": int(saturated.sum())}))
    return 0


def _cmd_demux(args) -> int:
    from ..acquisition import multiplex as mx

    try:
        f = np.load(args.file)
        M, C, sat, var = f["patterns"], f["captured"], f["saturated"], f["variance"]
        truth = f["truth"] if "truth" in f.files else None
    except (OSError, KeyError, ValueError) as exc:
        raise LinbtfError(f"{args.file}: not a capture file of 'linbtf multiplex simulate' ({exc})") from None
    X = mx.demultiplex(M, C, saturated=sat, on_saturated=args.on_saturated)  # (lights, views, m)
    lights, views, m = X.shape
    rows = lambda A: A.transpose(1, 0, 2).reshape(views * lights, m)  # noqa: E731  row = light + lights * view
    result = {"output": str(args.output), "lights": lights, "views": views}
    D = rows(X)
    if args.basis:
        basis = read_basis(args.basis)
        if args.on_saturated == "nan" and np.isnan(D).any():
            raise LinbtfError("saturated values were set to NaN; denoise needs --on-saturated ignore or none saturated")
        V = rows(mx.demultiplexed_variance(M, var))
        D = mx.denoise(basis, D, args.denoise, noise_var=V)
        result["denoised"] = {"basis": str(args.basis), "k": basis.k, "method": args.denoise}
    if truth is not None:
        T = rows(np.asarray(truth, dtype=np.float64))
        result["relative_error"] = float(np.linalg.norm(np.nan_to_num(D) - T) / np.linalg.norm(T))
    _save_npz(args.output, images=D)
    print(json.dumps(result))
    return 0


def _cmd_experiment(args) -> int:
    from ..experiments import multiplex

    res = multiplex.run(args.out, per_kind=args.per_kind, size=args.size, turns=args.turns, rank=args.rank,
                        k=args.k, tolerance=args.tolerance, psm=args.psm, seed=args.seed, progress=not args.quiet)
    print(json.dumps({"noise_gain": {n: round(e["measured"], 4) for n, e in
                                     res["noise_gain"]["signal_independent"].items()},
                      "summary": {k: {kk: vv for kk, vv in v.items() if kk != "saving_range"}
                                  for k, v in res["summary"].items() if k in ("multiplexed+project",
                                                                              "multiplexed+shrink",
                                                                              "multiplexed+auto")}}, indent=1))
    print(f"report: {Path(args.out).resolve() / 'report.html'}")
    return 0


def register(sub) -> None:
    """Add the ``multiplex`` verb and its sub-verbs."""
    p = sub.add_parser("multiplex", help="S-matrix illumination patterns, capture simulation, demultiplexing")
    verbs = p.add_subparsers(dest="multiplex_verb", metavar="ACTION", required=True)

    pa = verbs.add_parser("pattern", help="illumination patterns for N lights (S-matrix blocks)")
    pa.add_argument("lights", type=int, help="number of light sources, e.g. 198")
    pa.add_argument("--remainder", choices=("blocks", "single"), default="blocks",
                    help="lights beyond the largest S-matrix order: further S-matrix blocks or one at a time")
    pa.add_argument("-o", "--output", help=".npy, or a text file of 0/1 rows (default: rows on stdout)")
    pa.set_defaults(func=_cmd_pattern)

    si = verbs.add_parser("simulate", help="capture every view of a BTF under the patterns with a camera model")
    si.add_argument("file", help="a BTF file on a lights x views sampling")
    si.add_argument("-o", "--output", required=True, help="capture file (.npz)")
    si.add_argument("--channel", default="Y", choices=sorted(_CHANNELS), help="linear channel captured")
    si.add_argument("--single", action="store_true", help="single lights instead of multiplexed patterns")
    si.add_argument("--scale", type=float, default=1.0, help="factor on the auto exposures (< 1: faster, noisier)")
    si.add_argument("--full-well", type=float, default=20000.0, help="electrons")
    si.add_argument("--read-noise", type=float, default=10.0, help="electrons rms")
    si.add_argument("--bits", type=int, default=12)
    si.add_argument("--flux", type=float, default=1e5, help="electrons per second from unit radiance")
    si.add_argument("--seed", type=int, default=0)
    si.add_argument("-q", "--quiet", action="store_true")
    si.set_defaults(func=_cmd_simulate)

    de = verbs.add_parser("demux", help="single-light images from captures, optionally denoised by a basis")
    de.add_argument("file", help="capture file of 'multiplex simulate'")
    de.add_argument("-o", "--output", required=True, help="images (.npz, key 'images', rows light + lights*view)")
    de.add_argument("--basis", help="a basis (.npz) on the same sampling and linear channel")
    de.add_argument("--denoise", default="shrink", choices=("project", "shrink", "wiener"))
    de.add_argument("--on-saturated", default="raise", choices=("raise", "nan", "ignore"))
    de.set_defaults(func=_cmd_demux)


def register_experiments(experiments) -> None:
    """Add ``linbtf experiment multiplex``."""
    e = experiments.add_parser("multiplex", help="S-matrix noise gain, acquisition time at equal error, psm photos")
    e.add_argument("--out", default="experiment-multiplex")
    e.add_argument("--per-kind", type=int, default=4)
    e.add_argument("--size", type=int, default=24)
    e.add_argument("--turns", type=int, default=3, help="Dome II sample turns (the paper: 12)")
    e.add_argument("--rank", type=int, default=128, help="per-material linear-Y fit rank")
    e.add_argument("--k", type=int, default=256, help="basis size")
    e.add_argument("--tolerance", type=float, default=0.1, help="equal error: within this fraction of the reference")
    e.add_argument("--psm", help="the psm photographs (default ../shared/data/psm if present)")
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("-q", "--quiet", action="store_true")
    e.set_defaults(func=_cmd_experiment)
