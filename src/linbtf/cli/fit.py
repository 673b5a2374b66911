"""The ``fit`` verb: :func:`linbtf.workflows.fitting.fit_file`, its options checked and its report printed."""

from __future__ import annotations

import json
from pathlib import Path

from ..scale.entry import IN_MEMORY_FACTOR  # the help text names it
from ._common import BTF_SUFFIXES, check_output, say_floored
from ._hints import refuse_what_fit_cannot_read
from ._options import add_encoding_option, add_force, rank_list, rank_top


def _truncation_path(output, k) -> Path:
    """Where ``fit --rank ...,k,... -o output`` writes the rank-k truncation: NAME-rK.SUFFIX (21/1/1: NAME-r21-1-1)."""
    p = Path(output)
    label = "-".join(str(x) for x in k) if isinstance(k, tuple) else str(k)
    return p.with_name(f"{p.stem}-r{label}{p.suffix}")


def _cmd_fit(args) -> int:
    """``linbtf fit`` with one rank or several (one SVD at the largest, each truncation reported/written).

    A per-channel rank (``21/1/1``) is a truncation of the fit at its largest entry: alone, it is what
    ``-o`` writes.
    """
    from ..model import check_fit_ranks

    for k in args.rank:  # before the fit, not after it
        check_fit_ranks(
            k, color_model=args.color_model, channel=args.channel, option="--rank", channel_option="--channel"
        )
    ranks = args.rank
    if len(ranks) == 1 and not isinstance(ranks[0], tuple):
        args.rank = ranks[0]
        return _fit_one(args)
    if len(ranks) == 1:
        outputs = {ranks[0]: Path(args.output)} if args.output else {}
    else:
        outputs = {k: _truncation_path(args.output, k) for k in ranks} if args.output else {}
    for path in outputs.values():
        check_output(path, what="a model", suffixes=BTF_SUFFIXES, force=args.force, inputs=[args.file])
    args.rank, args.truncations, args.truncation_outputs = max(rank_top(k) for k in ranks), ranks, outputs
    final = args.output
    args.output = None  # the full-rank model is written as its truncation at the largest rank
    try:
        return _fit_one(args)
    finally:
        args.output = final


def _fit_one(args) -> int:
    """``linbtf fit``: :func:`linbtf.workflows.fitting.fit_file`, its arguments checked and its report printed."""
    from .. import io
    from ..workflows.fitting import fit_file, truncations

    if args.output:
        check_output(args.output, what="a model", suffixes=BTF_SUFFIXES, force=args.force, inputs=[args.file])
    refuse_what_fit_cannot_read(args.file)
    report = fit_file(
        args.file,
        args.rank,
        memory=args.memory,
        channel=args.channel,
        color_model=args.color_model,
        method=args.method,
        backend=args.backend,
        progress=args.progress,
        checkpoint=args.checkpoint,
        checkpoint_seconds=args.checkpoint_every,
        encoding=getattr(args, "encoding", None),
        workers=args.workers,
        scheduler=args.scheduler,
    )
    model, plan = report.model, report.plan
    say_floored(args.file, model.meta)  # read whole: the lossy input's floored values
    if args.output:
        io.write(args.output, model)
    infos = model.infos or {}
    summary = {"file": str(args.file), "rank": args.rank, "output": str(args.output) if args.output else None}
    summary.update(report.summary())
    if args.workers or args.scheduler or args.checkpoint:
        summary["why"] = "--workers/--scheduler/--checkpoint given"
    if plan.out_of_core:
        summary.update(workers=args.workers, scheduler=args.scheduler)
    cuts = {}
    for k, (cut, errors) in truncations(model, getattr(args, "truncations", None) or []).items():
        path = args.truncation_outputs.get(k)
        if path is not None:
            io.write(path, cut)
        cuts["/".join(map(str, k)) if isinstance(k, tuple) else str(k)] = {
            "relative_error": errors,
            "output": str(path) if path else None,
            "error_kind": "from the singular values and ||B||^2",
        }
    if cuts:
        summary["truncations"] = cuts
    if args.json:
        print(json.dumps(summary, indent=1))
        return 0
    _print_fit(args, summary, infos)
    return 0


def _print_fit(args, summary: dict, infos: dict) -> None:
    """The human lines of ``linbtf fit``: the colour model's choice, each channel's error, the files."""
    choice = summary.get("color_model_choice")
    if choice is not None:
        cands = ", ".join(f"{k} {v:.4g}" if v is not None else f"{k} -" for k, v in choice["candidates"].items())
        print(
            f"colour model: {summary['color_model']} (held-out relative error in linear RGB, {choice['holdout']}, "
            f"rank {choice['rank']}: {cands})"
        )
    for ch, e in summary["relative_error"].items():
        if summary["out_of_core"]:
            i = infos[ch]
            print(
                f"{ch:>6}: relative error {e:.6g} (estimated) at rank {args.rank} ({i.method}, {i.passes} passes, "
                f"{i.read_throughput / 2**20:.0f} MiB/s)"
            )
        else:
            print(f"{ch:>6}: relative error {e:.6g} at rank {args.rank}")
    for k, cut in summary.get("truncations", {}).items():
        errs = ", ".join(f"{ch} {e:.6g}" for ch, e in cut["relative_error"].items())
        print(
            f"rank {k}: relative error {errs} ({cut['error_kind']})"
            + (f", wrote {cut['output']}" if cut["output"] else "")
        )
    if args.output:
        print(f"wrote {args.output}")


def register(sub) -> None:
    """Add ``fit`` to the ``linbtf`` sub-parsers."""
    f = sub.add_parser("fit", help="fit a truncated SVD per channel and report its error")
    f.add_argument(
        "file",
        help="a BTF file or Zarr store; fitted in memory when it fits --memory, else out of core (a store or .btf)",
    )
    f.add_argument(
        "--rank",
        type=rank_list,
        required=True,
        help="components per channel, or each channel its own in channel order (21/1/1: log Y at 21, "
        "each chroma channel at 1; fitted at the largest, then cut); several (8,16,32): one fit at the "
        "largest, each truncation reported, and written with -o as NAME-rK.SUFFIX (m.npz: m-r8.npz, "
        "m-r16.npz, m-r21-1-1.npz, ...)",
    )
    f.add_argument("--channel", default=None, help="fit one channel only, e.g. logY")
    f.add_argument(
        "--color-model",
        default="ubo2014",
        choices=("rgb", "yuv", "ubo2014", "auto"),
        help="colour model of the fit (default: ubo2014, log Y and chroma); auto: the one whose fit "
        "predicts held-out directions best (mean relative error in linear RGB; every 5th row held "
        "out, each row in turn below 20 rows), recorded in the model's meta",
    )
    f.add_argument("--json", action="store_true", help="print the result as JSON")
    f.add_argument("-o", "--output", help="also write the model: .npz, .zarr or .btf (default: none)")
    f.add_argument(
        "--memory",
        help="memory budget, e.g. 2G (default: half the available memory); data over "
        f"{IN_MEMORY_FACTOR}x less than it is fitted in memory, larger out of core",
    )
    f.add_argument(
        "--method",
        default="auto",
        choices=("auto", "gram", "randomized", "krylov", "one-pass"),
        help="SVD method (default auto; krylov in memory only; one-pass reads the data once, for "
        "a store on a slow disk, its error estimated)",
    )
    f.add_argument(
        "--backend",
        default="numpy",
        choices=("auto", "numpy", "torch", "torch-cuda"),
        help="array backend of the passes, in memory and out of core (default numpy; auto "
        "measures; torch: pip install 'linbtf[torch]')",
    )
    f.add_argument("--workers", type=int, help="store: run on a local dask cluster of N workers")
    f.add_argument("--scheduler", help="store: run on the dask cluster at this address")
    f.add_argument("--checkpoint", help="store: folder for resumable state (local runs)")
    f.add_argument(
        "--checkpoint-every",
        type=float,
        default=30.0,
        metavar="SECONDS",
        help="store: least time between checkpoint writes",
    )
    f.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    add_force(f)
    add_encoding_option(f, "file")
    f.set_defaults(func=_cmd_fit)
