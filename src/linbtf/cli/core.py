"""Verbs on single materials: ``demo``, ``synth``, ``fit``, ``sampling``."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from ..errors import ArgumentError
from ._common import BTF_SUFFIXES, check_output
from ._options import add_force, add_report_options, non_negative_int, positive_int


def _cmd_demo(args) -> int:
    from ..demo import run_demo

    check_output(args.out, what="the demo", folder=True, force=args.force, option="--out")
    if args.data is not None and not Path(args.data).is_dir():
        raise ArgumentError(f"--data {args.data}: no such folder")
    summary = run_demo(
        args.out,
        per_kind=args.per_kind,
        size=args.size,
        sampling=args.sampling,
        rank=args.rank,
        rng=args.seed,
        data=args.data,
        progress=args.progress,
    )
    out = Path(args.out).resolve()
    if args.json:
        print(
            json.dumps(
                {
                    "output": str(out),
                    "report": str(out / "report.html"),
                    "results": str(out / "results.json"),
                    "materials": len(summary["materials"]),
                    "wall_seconds": summary["wall_seconds"],
                }
            )
        )
        return 0
    print(f"report:  {out / 'report.html'}")
    print(f"results: {out / 'results.json'}")
    print(f"{len(summary['materials'])} materials, wall time {summary['wall_seconds']:.1f} s")
    return 0


def _cmd_synth(args) -> int:
    from .. import io, synth

    check_output(args.output, what="a BTF", suffixes=BTF_SUFFIXES, force=args.force)
    if Path(args.output).suffix.lower() == ".btf":
        # A .btf holds a full-rank fit of what is rendered: refused before the render where it cannot be one.
        from ..io.files import FULL_RANK_LIMIT
        from ..sampling import preset

        full = min(preset(args.sampling).n, args.size * args.size)
        if full > FULL_RANK_LIMIT:
            raise ArgumentError(
                f"-o {args.output}: a .btf of synth holds a full-rank fit, at most {FULL_RANK_LIMIT} "
                f"components ({args.size} x {args.size} texels on {args.sampling} need {full}); use "
                f"a smaller --size, or write .npz and linbtf convert it to .btf --rank K"
            )
    t0 = time.perf_counter()
    btf = synth.material(args.kind, args.size, sampling=args.sampling, rng=args.seed, progress=args.progress)
    rendered = time.perf_counter() - t0
    # A .btf holds a fitted model: the write is a full-rank fit (the long part), shown like the rendering.
    path = io.write(args.output, btf, progress=args.progress)
    seconds = time.perf_counter() - t0
    if args.json:
        print(
            json.dumps(
                {
                    "output": str(path),
                    "kind": args.kind,
                    "angle_pairs": btf.n,
                    "texels": btf.m,
                    "channels": list(btf.channels),
                    "bytes": btf.nbytes,
                    "seconds": seconds,
                }
            )
        )
    elif not args.quiet:
        print(
            f"wrote {path} ({btf.n} angle pairs x {btf.m} texels x {len(btf.channels)} channels, "
            f"{btf.nbytes / 2**20:.1f} MiB, rendered in {rendered:.1f} s, written in {seconds - rendered:.1f} s)",
            file=sys.stderr,
        )
    return 0


def _cmd_sampling(args) -> int:
    from .. import io, sampling

    if args.output:
        check_output(args.output, what="a sampling", suffixes=(".json",), force=args.force, inputs=[args.name])
    if Path(args.name).exists() and not str(args.name).lower().endswith(".json"):
        s = io.read_sampling(args.name)  # the sampling of a BTF, model or basis file
    else:
        s = sampling.load(args.name)
    if args.output:
        sampling.save(s, args.output)
        if not args.quiet:
            print(f"wrote {args.output}", file=sys.stderr)
    info = {
        "name": s.name,
        "pairs": s.n,
        "grid": s.grid,
        "unique_lights": int(len({tuple(v) for v in s.light.round(9)})),
        "unique_views": int(len({tuple(v) for v in s.view.round(9)})),
    }
    if args.json:
        print(json.dumps(info))
    else:
        grid = f", a {s.grid[0]} x {s.grid[1]} tensor product" if s.grid else ""
        print(
            f"{s.name}: {s.n} angle pairs{grid}; {info['unique_lights']} distinct lights, "
            f"{info['unique_views']} distinct views"
        )
    return 0


def register(sub) -> None:
    """Add this module's verbs to the ``linbtf`` sub-parsers."""
    from ..sampling import PRESET_ALIASES, PRESETS
    from ..synth import KINDS

    d = sub.add_parser("demo", help="the main job: synthetic database, models, HTML report")
    d.add_argument("--out", default="demo-out", help="output folder (its parent must exist)")
    d.add_argument("--per-kind", type=positive_int, default=3, help="materials per kind")
    d.add_argument("--size", type=positive_int, default=32, help="texels per side")
    d.add_argument(
        "--sampling",
        default="dome1",
        choices=sorted(PRESETS) + sorted(PRESET_ALIASES),
        help="sampling preset of the synthetic database",
    )
    d.add_argument("--rank", type=positive_int, default=128, help="rank of the stored models")
    d.add_argument("--seed", type=non_negative_int, default=0, help="random seed")
    d.add_argument(
        "--data",
        help="folder of the real captures (psm/, rti-lion/) for the photograph sections "
        "(default: $LINBTF_DATA; with neither, those sections are left out and the report says so)",
    )
    add_force(d)
    add_report_options(d, json_help="print where the report and results are as JSON", quiet_help="no progress bars")
    d.set_defaults(func=_cmd_demo)

    s = sub.add_parser("synth", help="render a synthetic material to a .npz BTF")
    s.add_argument("kind", choices=sorted(KINDS), help="material kind")
    s.add_argument("--size", type=positive_int, default=64, help="texels per side")
    s.add_argument(
        "--sampling", default="dome1", choices=sorted(PRESETS) + sorted(PRESET_ALIASES), help="sampling preset"
    )
    s.add_argument("--seed", type=non_negative_int, default=0, help="random seed")
    s.add_argument("-o", "--output", required=True, help="output file (.npz, .zarr or .btf)")
    add_force(s)
    add_report_options(s, json_help="print what was written as JSON", quiet_help="no progress bar and no 'wrote' line")
    s.set_defaults(func=_cmd_synth)

    g = sub.add_parser("sampling", help="describe a sampling preset, JSON file or a file's sampling; export it")
    g.add_argument(
        "name", help=f"a preset ({', '.join(sorted(PRESETS))}), a sampling JSON, or any BTF, model or basis file"
    )
    g.add_argument("-o", "--output", help="write it as a sampling JSON file (.json; default: none)")
    add_force(g)
    add_report_options(g, json_help="print the description as JSON", quiet_help="no 'wrote' line on stderr")
    g.set_defaults(func=_cmd_sampling)
