"""Verbs on single materials: ``demo``, ``synth``, ``fit``, ``sampling``."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from ..errors import LinbtfError


def _cmd_demo(args) -> int:
    from ..demo import run_demo

    summary = run_demo(args.out, per_kind=args.per_kind, size=args.size, sampling=args.sampling,
                       rank=args.rank, seed=args.seed, progress=not args.quiet)
    out = Path(args.out).resolve()
    print(f"report:  {out / 'report.html'}")
    print(f"results: {out / 'results.json'}")
    print(f"{len(summary['materials'])} materials, wall time {summary['wall_seconds']:.1f} s")
    return 0


def _cmd_synth(args) -> int:
    from .. import io, synth

    t0 = time.perf_counter()
    btf = synth.material(args.kind, args.size, args.sampling, rng=args.seed, progress=not args.quiet)
    path = io.write(args.output, btf)
    print(f"wrote {path} ({btf.n} angle pairs x {btf.m} texels x {len(btf.channels)} channels, "
          f"{btf.nbytes / 2**20:.1f} MiB, rendered in {time.perf_counter() - t0:.1f} s)", file=sys.stderr)
    return 0


def _cmd_fit(args) -> int:
    from . import _common
    from ..io.store import is_store

    if is_store(args.file):
        return _fit_store(args)
    if args.workers or args.scheduler or args.checkpoint:
        raise LinbtfError(f"{args.file}: --workers, --scheduler and --checkpoint need a Zarr store "
                          "(linbtf convert FILE STORE.zarr)")
    from .. import io
    from ..model import fit

    btf = _common.read_btf(args.file)
    t0 = time.perf_counter()
    model = fit(btf, args.rank, channel=args.channel, progress=not args.quiet)
    seconds = time.perf_counter() - t0
    errors = model.relative_error(btf)
    if args.output:
        io.write(args.output, model)
    if args.json:
        print(json.dumps({"file": str(args.file), "rank": args.rank, "color_model": model.color_model,
                          "relative_error": errors, "fit_seconds": seconds, "out_of_core": False}, indent=1))
    else:
        for ch, e in errors.items():
            print(f"{ch:>6}: relative error {e:.6g} at rank {args.rank}")
    return 0


def _fit_store(args) -> int:
    """``linbtf fit STORE``: out of core within ``--memory``, or on a cluster."""
    from .. import io
    from ..scale.database import fit_store
    from ..scale.source import memory_budget

    channels = [args.channel] if args.channel else None
    budget = memory_budget(args.memory)
    t0 = time.perf_counter()
    if args.workers or args.scheduler:
        from ..scale.distributed import cluster

        with cluster(args.scheduler, args.workers) as client:
            model, infos = fit_store(args.file, args.rank, channels=channels, memory=budget, client=client,
                                     method=args.method)
    else:
        model, infos = fit_store(args.file, args.rank, channels=channels, memory=budget, method=args.method,
                                 checkpoint=args.checkpoint, checkpoint_seconds=args.checkpoint_every,
                                 progress=not args.quiet)
    seconds = time.perf_counter() - t0
    if args.output:
        io.write(args.output, model)
    errors = {ch: info.error_estimate for ch, info in infos.items()}
    if args.json:
        print(json.dumps({"file": str(args.file), "rank": args.rank, "color_model": model.color_model,
                          "relative_error": errors, "fit_seconds": seconds, "out_of_core": True,
                          "memory_budget": budget, "workers": args.workers, "scheduler": args.scheduler,
                          "method": {ch: i.method for ch, i in infos.items()},
                          "passes": {ch: i.passes for ch, i in infos.items()},
                          "block_columns": {ch: i.block_columns for ch, i in infos.items()},
                          "bytes_read": sum(i.bytes_read for i in infos.values()),
                          "read_throughput": {ch: i.read_throughput for ch, i in infos.items()}}, indent=1))
    else:
        for ch, e in errors.items():
            i = infos[ch]
            print(f"{ch:>6}: relative error {e:.6g} at rank {args.rank} ({i.method}, {i.passes} passes, "
                  f"{i.read_throughput / 2**20:.0f} MiB/s)")
    return 0


def _cmd_sampling(args) -> int:
    from .. import sampling

    s = sampling.load(args.name)
    if args.output:
        sampling.save(s, args.output)
        print(f"wrote {args.output}", file=sys.stderr)
    info = {"name": s.name, "pairs": s.n, "grid": s.grid,
            "unique_lights": int(len({tuple(v) for v in s.light.round(9)})),
            "unique_views": int(len({tuple(v) for v in s.view.round(9)}))}
    print(json.dumps(info))
    return 0

def register(sub) -> None:
    """Add this module's verbs to the ``linbtf`` sub-parsers."""
    from ..sampling import PRESET_ALIASES, PRESETS
    from ..synth import KINDS

    d = sub.add_parser("demo", help="the main job: synthetic database, models, HTML report")
    d.add_argument("--out", default="demo-out", help="output folder (default: demo-out)")
    d.add_argument("--per-kind", type=int, default=3, help="materials per kind (default 3)")
    d.add_argument("--size", type=int, default=32, help="texels per side (default 32)")
    d.add_argument("--sampling", default="dome1", choices=sorted(PRESETS) + sorted(PRESET_ALIASES))
    d.add_argument("--rank", type=int, default=128, help="rank of the stored models (default 128)")
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    d.set_defaults(func=_cmd_demo)

    s = sub.add_parser("synth", help="render a synthetic material to a .npz BTF")
    s.add_argument("kind", choices=sorted(KINDS))
    s.add_argument("--size", type=int, default=64, help="texels per side (default 64)")
    s.add_argument("--sampling", default="dome1", choices=sorted(PRESETS) + sorted(PRESET_ALIASES))
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("-o", "--output", required=True, help="output file (.npz)")
    s.add_argument("-q", "--quiet", action="store_true")
    s.set_defaults(func=_cmd_synth)

    f = sub.add_parser("fit", help="fit a truncated SVD per channel and report its error")
    f.add_argument("file", help="a BTF file; a Zarr store (.zarr) is fitted out of core")
    f.add_argument("--rank", type=int, required=True)
    f.add_argument("--channel", default=None, help="fit one channel only, e.g. logY")
    f.add_argument("--json", action="store_true", help="print the result as JSON")
    f.add_argument("-o", "--output", help="also write the model (.npz, .zarr, ...)")
    f.add_argument("--memory", help="store: memory budget, e.g. 2G (default: half the available memory)")
    f.add_argument("--method", default="auto", choices=("auto", "gram", "randomized"),
                   help="store: out-of-core SVD backend (default auto)")
    f.add_argument("--workers", type=int, help="store: run on a local dask cluster of N workers")
    f.add_argument("--scheduler", help="store: run on the dask cluster at this address")
    f.add_argument("--checkpoint", help="store: folder for resumable state (local runs)")
    f.add_argument("--checkpoint-every", type=float, default=30.0, metavar="SECONDS",
                   help="store: least time between checkpoint writes (default 30)")
    f.add_argument("-q", "--quiet", action="store_true")
    f.set_defaults(func=_cmd_fit)

    g = sub.add_parser("sampling", help="describe a sampling preset or JSON file; export it")
    g.add_argument("name", help=f"a preset ({', '.join(sorted(PRESETS))}) or a sampling JSON")
    g.add_argument("-o", "--output", help="write it as JSON")
    g.set_defaults(func=_cmd_sampling)
