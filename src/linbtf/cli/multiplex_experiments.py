"""``linbtf experiment multiplex``: S-matrix noise gain, acquisition time at equal error, psm denoising."""

from __future__ import annotations

import json
from pathlib import Path

from ._common import check_output
from ._options import add_force, non_negative_int, positive_float, positive_int


def _cmd_experiment(args) -> int:
    from ..experiments import multiplex

    check_output(args.out, what="the experiment", folder=True, force=args.force, option="--out")
    res = multiplex.run(
        args.out,
        per_kind=args.per_kind,
        size=args.size,
        turns=args.turns,
        rank=args.rank,
        k=args.basis_size,
        tolerance=args.tolerance,
        psm=args.psm,
        rng=args.seed,
        progress=args.progress,
    )
    gains = {n: round(e["measured"], 4) for n, e in res["noise_gain"]["signal_independent"].items()}
    keep = ("multiplexed+project", "multiplexed+shrink", "multiplexed+auto")
    summary = {
        k: {kk: vv for kk, vv in v.items() if kk != "saving_range"} for k, v in res["summary"].items() if k in keep
    }
    if args.json:
        print(
            json.dumps(
                {"noise_gain": gains, "summary": summary, "report": str(Path(args.out).resolve() / "report.html")}
            )
        )
        return 0
    print("S-matrix gain, measured: " + ", ".join(f"n = {n}: {g}" for n, g in gains.items()))
    for meth, v in summary.items():
        med = v["median_saving"]
        print(
            f"{meth}: median time saved {'-' if med is None else f'{med:.1%}'}; fails: {', '.join(v['fails']) or 'none'}"
        )
    print(f"report: {Path(args.out).resolve() / 'report.html'}")
    return 0


def register_experiments(experiments) -> None:
    """Add ``linbtf experiment multiplex``."""
    e = experiments.add_parser("multiplex", help="S-matrix noise gain, acquisition time at equal error, psm photos")
    e.add_argument("--out", default="experiment-multiplex", help="output folder")
    e.add_argument("--per-kind", type=positive_int, default=4, help="synthetic materials per kind")
    e.add_argument("--size", type=positive_int, default=24, help="texels per side of the synthetic materials")
    e.add_argument("--turns", type=positive_int, default=3, help="Dome II sample turns (the paper: 12)")
    e.add_argument("--rank", type=positive_int, default=128, help="per-material linear-Y fit rank")
    e.add_argument("--basis-size", type=positive_int, default=256, help="basis size")
    e.add_argument(
        "--tolerance", type=positive_float, default=0.1, help="equal error: within this fraction of the reference"
    )
    e.add_argument("--psm", help="the psm photographs (default: psm in the folder $LINBTF_DATA names, if set)")
    e.add_argument("--seed", type=non_negative_int, default=0, help="random seed")
    e.add_argument("--json", action="store_true", help="print the summary as JSON")
    e.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    add_force(e)
    e.set_defaults(func=_cmd_experiment)
