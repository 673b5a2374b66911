"""Verbs on single materials: ``demo``, ``synth``, ``fit``, ``sampling``."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from ..errors import ArgumentError, LinbtfError
from ._common import (
    BTF_SUFFIXES,
    add_encoding_option,
    add_force,
    add_report_options,
    check_output,
    non_negative_int,
    positive_int,
    read_btf,
)


def _cmd_demo(args) -> int:
    from ..demo import run_demo

    check_output(args.out, what="the demo", folder=True, force=args.force, option="--out")
    summary = run_demo(args.out, per_kind=args.per_kind, size=args.size, sampling=args.sampling,
                       rank=args.rank, seed=args.seed, progress=not args.quiet)
    out = Path(args.out).resolve()
    if args.json:
        print(json.dumps({"output": str(out), "report": str(out / "report.html"),
                          "results": str(out / "results.json"), "materials": len(summary["materials"]),
                          "wall_seconds": summary["wall_seconds"]}))
        return 0
    print(f"report:  {out / 'report.html'}")
    print(f"results: {out / 'results.json'}")
    print(f"{len(summary['materials'])} materials, wall time {summary['wall_seconds']:.1f} s")
    return 0


def _cmd_synth(args) -> int:
    from .. import io, synth

    check_output(args.output, what="a BTF", suffixes=BTF_SUFFIXES, force=args.force)
    t0 = time.perf_counter()
    btf = synth.material(args.kind, args.size, sampling=args.sampling, rng=args.seed, progress=not args.quiet)
    rendered = time.perf_counter() - t0
    # A .btf holds a fitted model: the write is a full-rank fit (the long part), shown like the rendering.
    path = io.write(args.output, btf, progress=not args.quiet)
    seconds = time.perf_counter() - t0
    if args.json:
        print(json.dumps({"output": str(path), "kind": args.kind, "angle_pairs": btf.n, "texels": btf.m,
                          "channels": list(btf.channels), "bytes": btf.nbytes, "seconds": seconds}))
    elif not args.quiet:
        print(f"wrote {path} ({btf.n} angle pairs x {btf.m} texels x {len(btf.channels)} channels, "
              f"{btf.nbytes / 2**20:.1f} MiB, rendered in {rendered:.1f} s, written in {seconds - rendered:.1f} s)",
              file=sys.stderr)
    return 0


#: An in-memory fit holds the BTF, its copy in the fitting colour model, one channel's matrix and
#: the SVD's temporaries: about this many times the BTF's float32 size (measured peak for a
#: 3-channel ubo2014 fit: 2.2x to 2.4x).
IN_MEMORY_FACTOR = 2.5


def _fit_data(path):
    """What ``linbtf fit`` reads: ("store", BtfStore), ("btf", UboFile) or ("file", path), and its float32 bytes."""
    from ..io.store import BtfStore, is_store
    from ..io.ubo import is_ubo, open_btf

    if is_store(path):
        st = BtfStore(path)
        return "store", st, st.nbytes
    if is_ubo(path):
        f = open_btf(path)
        return "btf", f, 4 * f.C * f.n * f.m
    return "file", path, None


def _cmd_fit(args) -> int:
    """``linbtf fit``: in memory or out of core, chosen by the data's size against ``--memory``."""
    from ..scale.source import memory_budget

    if args.output:
        check_output(args.output, what="a model", suffixes=BTF_SUFFIXES, force=args.force, inputs=[args.file])
    _refuse_what_fit_cannot_read(args.file)
    kind, data, nbytes = _fit_data(args.file)
    budget = memory_budget(args.memory)
    forced = bool(args.workers or args.scheduler or args.checkpoint)
    if forced and kind == "file":
        raise ArgumentError(f"{args.file}: --workers, --scheduler and --checkpoint fit out of core, which reads a "
                          "Zarr store or a .btf file (linbtf convert FILE STORE.zarr)")
    if (args.workers or args.scheduler) and kind != "store":
        raise ArgumentError(f"{args.file}: --workers and --scheduler need a Zarr store (linbtf convert FILE STORE.zarr)")
    if forced or (nbytes is not None and IN_MEMORY_FACTOR * nbytes > budget):
        if args.color_model == "auto":
            raise ArgumentError(f"{args.file}: --color-model auto fits every candidate on held-out splits in memory; "
                              "out of core, name one (rgb, yuv, ubo2014)")
        why = ("--workers/--scheduler/--checkpoint given" if forced else
               f"{IN_MEMORY_FACTOR} x {nbytes / 2**20:.0f} MiB of data exceeds the {budget / 2**20:.0f} MiB budget")
        if args.backend != "numpy" and (args.workers or args.scheduler):
            raise ArgumentError(f"{args.file}: --backend {args.backend} runs in this process; a cluster fit "
                              "(--workers/--scheduler) runs numpy on its workers")
        return _fit_out_of_core(args, data, budget, why)
    from .. import io
    from ..model import fit

    if args.color_model == "auto" and args.channel:
        # before the read: a refusal of the options alone costs nothing
        raise ArgumentError(f"--channel {args.channel}: a channel of one colour model; with --color-model auto "
                          "the model is not known yet (name one: rgb, yuv, ubo2014)")
    btf = read_btf(args.file)
    t0 = time.perf_counter()
    choice = None
    color_model = args.color_model
    if color_model == "auto":
        from ..workflows.evaluate import choose_color_model

        choice = choose_color_model(btf, args.rank, fit_method=args.method)
        color_model = choice["chosen"]
    model = fit(btf, args.rank, channel=args.channel, color_model=color_model, method=args.method, memory=budget,
                progress=not args.quiet, backend=args.backend)
    if choice is not None:
        model.meta["color_model_choice"] = choice
    seconds = time.perf_counter() - t0
    errors = model.relative_error(btf)
    if args.output:
        io.write(args.output, model)
    return _report_fit(args, model, errors, seconds, out_of_core=False, why=(
        f"{IN_MEMORY_FACTOR} x {btf.nbytes / 2**20:.1f} MiB of data fits the {budget / 2**20:.0f} MiB budget"), memory_budget=budget,
        method=model.meta.get("method"), **({"color_model_choice": choice} if choice is not None else {}))


def _report_fit(args, model, errors: dict, seconds: float, *, out_of_core: bool, why: str, lines=None,
                **more) -> int:
    """What ``linbtf fit`` prints, in memory and out of core: the errors, and the model written (``-o``)."""
    summary = {"file": str(args.file), "rank": args.rank, "color_model": model.color_model,
               "relative_error": errors, "fit_seconds": seconds, "out_of_core": out_of_core, "why": why,
               "output": str(args.output) if args.output else None, **more}
    if args.json:
        print(json.dumps(summary, indent=1))
        return 0
    choice = more.get("color_model_choice")
    if choice is not None:
        cands = ", ".join(f"{k} {v:.4g}" if v is not None else f"{k} -" for k, v in choice["candidates"].items())
        print(f"colour model: {model.color_model} (held-out relative error in linear RGB, {choice['holdout']}, "
              f"rank {choice['rank']}: {cands})")
    for line in lines or (f"{ch:>6}: relative error {e:.6g} at rank {args.rank}" for ch, e in errors.items()):
        print(line)
    if args.output:
        print(f"wrote {args.output}")
    return 0


def _refuse_what_fit_cannot_read(path) -> None:
    """The inputs ``fit`` cannot take, with the verb that leads on: photographs, models."""
    from ..io.photographs import detect_layout
    from ..io.store import is_store

    path = Path(path)
    if path.is_dir() and not is_store(path):
        try:
            layout = detect_layout(path)
        except LinbtfError:
            return  # not photographs either: io.read's own message names what the folder is
        name = f"{path.resolve().name or 'photos'}.npz"
        which = " --object NAME" if layout == "psm" else ""
        raise ArgumentError(f"{path}: a folder of photographs; import them first: linbtf import {path}{which} -o "
                            f"{name}, then linbtf fit {name}")
    header = _npz_header(path) if path.is_file() else {}
    if header.get("kind") == "model":
        raise ArgumentError(f"{path}: a model already (channels {', '.join(header.get('channels', []))}), not a "
                            f"BTF; fit reads a BTF (linbtf info {path} describes the model)")


def _npz_header(path) -> dict:
    """The linbtf header of a ``.npz`` without reading its arrays; {} for anything else (or a damaged file,
    which the verb reads again and reports itself)."""
    from ..io.npz import read_header

    try:
        return read_header(path)
    except (LinbtfError, OSError):
        return {}


def _fit_out_of_core(args, data, budget: int, why: str) -> int:
    """``linbtf fit`` out of core within ``--memory`` (a store or a .btf), or on a cluster (a store)."""
    from .. import io
    from ..scale.database import fit_store

    channels = [args.channel] if args.channel else None
    t0 = time.perf_counter()
    if args.workers or args.scheduler:
        from ..scale.distributed import cluster

        with cluster(scheduler=args.scheduler, workers=args.workers) as client:
            model = fit_store(data, args.rank, channels=channels, memory=budget, client=client,
                              method=args.method, color_model=args.color_model)
    else:
        model = fit_store(data, args.rank, channels=channels, memory=budget, method=args.method,
                          color_model=args.color_model,
                          checkpoint=args.checkpoint, checkpoint_seconds=args.checkpoint_every,
                          progress=not args.quiet, backend=args.backend)
    seconds = time.perf_counter() - t0
    infos = model.infos
    if args.output:
        io.write(args.output, model)
    errors = {ch: info.error_estimate for ch, info in infos.items()}
    lines = [f"{ch:>6}: relative error {e:.6g} at rank {args.rank} ({infos[ch].method}, {infos[ch].passes} passes, "
             f"{infos[ch].read_throughput / 2**20:.0f} MiB/s)" for ch, e in errors.items()]
    return _report_fit(args, model, errors, seconds, out_of_core=True, why=why, lines=lines,
                       memory_budget=budget, workers=args.workers, scheduler=args.scheduler,
                       method={ch: i.method for ch, i in infos.items()},
                       passes={ch: i.passes for ch, i in infos.items()},
                       block_columns={ch: i.block_columns for ch, i in infos.items()},
                       bytes_read=sum(i.bytes_read for i in infos.values()),
                       read_throughput={ch: i.read_throughput for ch, i in infos.items()})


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
    info = {"name": s.name, "pairs": s.n, "grid": s.grid,
            "unique_lights": int(len({tuple(v) for v in s.light.round(9)})),
            "unique_views": int(len({tuple(v) for v in s.view.round(9)}))}
    if args.json:
        print(json.dumps(info))
    else:
        grid = f", a {s.grid[0]} x {s.grid[1]} tensor product" if s.grid else ""
        print(f"{s.name}: {s.n} angle pairs{grid}; {info['unique_lights']} distinct lights, "
              f"{info['unique_views']} distinct views")
    return 0

def register(sub) -> None:
    """Add this module's verbs to the ``linbtf`` sub-parsers."""
    from ..sampling import PRESET_ALIASES, PRESETS
    from ..synth import KINDS

    d = sub.add_parser("demo", help="the main job: synthetic database, models, HTML report")
    d.add_argument("--out", default="demo-out", help="output folder (its parent must exist)")
    d.add_argument("--per-kind", type=positive_int, default=3, help="materials per kind")
    d.add_argument("--size", type=positive_int, default=32, help="texels per side")
    d.add_argument("--sampling", default="dome1", choices=sorted(PRESETS) + sorted(PRESET_ALIASES), help="sampling preset of the synthetic database")
    d.add_argument("--rank", type=positive_int, default=128, help="rank of the stored models")
    d.add_argument("--seed", type=non_negative_int, default=0, help="random seed")
    add_force(d)
    add_report_options(d, json_help="print where the report and results are as JSON", quiet_help="no progress bars")
    d.set_defaults(func=_cmd_demo)

    s = sub.add_parser("synth", help="render a synthetic material to a .npz BTF")
    s.add_argument("kind", choices=sorted(KINDS), help="material kind")
    s.add_argument("--size", type=positive_int, default=64, help="texels per side")
    s.add_argument("--sampling", default="dome1", choices=sorted(PRESETS) + sorted(PRESET_ALIASES), help="sampling preset")
    s.add_argument("--seed", type=non_negative_int, default=0, help="random seed")
    s.add_argument("-o", "--output", required=True, help="output file (.npz, .zarr or .btf)")
    add_force(s)
    add_report_options(s, json_help="print what was written as JSON",
                       quiet_help="no progress bar and no 'wrote' line")
    s.set_defaults(func=_cmd_synth)

    f = sub.add_parser("fit", help="fit a truncated SVD per channel and report its error")
    f.add_argument("file", help="a BTF file or Zarr store; fitted in memory when it fits --memory, "
                                "else out of core (a store or .btf)")
    f.add_argument("--rank", type=int, required=True, help="components per channel")
    f.add_argument("--channel", default=None, help="fit one channel only, e.g. logY")
    f.add_argument("--color-model", default="ubo2014", choices=("rgb", "yuv", "ubo2014", "auto"),
                   help="colour model of the fit (default: ubo2014, log Y and chroma); auto: the one whose fit "
                        "predicts held-out directions best (mean relative error in linear RGB; every 5th row held "
                        "out, each row in turn below 20 rows), recorded in the model's meta")
    f.add_argument("--json", action="store_true", help="print the result as JSON")
    f.add_argument("-o", "--output", help="also write the model: .npz, .zarr or .btf (default: none)")
    f.add_argument("--memory", help="memory budget, e.g. 2G (default: half the available memory); data over "
                                    f"{IN_MEMORY_FACTOR}x less than it is fitted in memory, larger out of core")
    f.add_argument("--method", default="auto", choices=("auto", "gram", "randomized", "krylov"),
                   help="SVD method (default auto; krylov in memory only)")
    f.add_argument("--backend", default="numpy", choices=("auto", "numpy", "torch", "torch-cuda"),
                   help="array backend of the passes, in memory and out of core (default numpy; auto "
                        "measures; torch: pip install 'linbtf[torch]')")
    f.add_argument("--workers", type=int, help="store: run on a local dask cluster of N workers")
    f.add_argument("--scheduler", help="store: run on the dask cluster at this address")
    f.add_argument("--checkpoint", help="store: folder for resumable state (local runs)")
    f.add_argument("--checkpoint-every", type=float, default=30.0, metavar="SECONDS",
                   help="store: least time between checkpoint writes")
    f.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    add_force(f)
    add_encoding_option(f, "file")
    f.set_defaults(func=_cmd_fit)

    g = sub.add_parser("sampling", help="describe a sampling preset, JSON file or a file's sampling; export it")
    g.add_argument("name", help=f"a preset ({', '.join(sorted(PRESETS))}), a sampling JSON, or any BTF, "
                   "model or basis file")
    g.add_argument("-o", "--output", help="write it as a sampling JSON file (.json; default: none)")
    add_force(g)
    add_report_options(g, json_help="print the description as JSON", quiet_help="no 'wrote' line on stderr")
    g.set_defaults(func=_cmd_sampling)
