"""``linbtf experiment sparse``: error against the fraction of images measured (the paper's sparse acquisition)."""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import ArgumentError
from ._common import check_output, fmt_value
from ._options import add_force, non_negative_int, positive_int


def _cmd_experiment(args) -> int:
    from ..experiments import sparse

    check_output(args.out, what="the experiment", folder=True, force=args.force, option="--out")
    for name in ("psm", "rti"):
        if getattr(args, f"no_{name}") and getattr(args, name):
            raise ArgumentError(f"--{name} and --no-{name} contradict each other")
    psm = None if args.no_psm else (args.psm or "auto")
    rti = None if args.no_rti else (args.rti or "auto")
    kinds = {} if args.kinds is None else {"kinds": tuple(args.kinds)}
    res = sparse.run(
        args.out,
        **kinds,
        train_per_kind=args.train_per_kind,
        size=args.size,
        sampling=args.sampling,
        k=args.basis_size,
        candidates=args.candidates,
        clusters=args.clusters,
        patch_q=args.patch_q,
        psm=psm,
        rti=rti,
        rng=args.seed,
        workers=args.workers,
        progress=args.progress,
    )
    f, report = res["at_figure_fraction"], Path(args.out).resolve() / "report.html"
    if args.json:
        print(
            json.dumps(
                {
                    "at_figure_fraction": f,
                    "single_view_table": res["single_view_table"],
                    "report": str(report),
                    "seconds": res["seconds"],
                }
            )
        )
        return 0
    for kind, errs in f["relative_error"].items():
        print(f"{kind:>9} at {f['fraction']:.0%}: " + ", ".join(f"{m} {fmt_value(v)}" for m, v in errs.items()))
    for name, table in res["single_view_table"].items():
        for b, row in table.items():
            print(f"{name:>9} at {b} lights: " + ", ".join(f"{m} {fmt_value(v)}" for m, v in row.items()))
    print(f"report: {report} ({res['seconds']:.0f} s)")
    return 0


def register_experiments(experiments) -> None:
    """Add ``linbtf experiment sparse``."""
    from ..sampling import PRESET_ALIASES, PRESETS

    e = experiments.add_parser("sparse", help="sparse acquisition: error against the fraction of images measured")
    e.add_argument("--out", default="experiment-sparse", help="output folder")
    e.add_argument("--kinds", nargs="+", help="synthetic kinds (default: every kind of linbtf.synth.KINDS)")
    e.add_argument(
        "--train-per-kind", type=positive_int, default=3, help="training materials per kind (one more is held out)"
    )
    e.add_argument("--size", type=positive_int, default=24, help="texels per side of the synthetic materials")
    e.add_argument(
        "--sampling",
        default="ubo2003",
        choices=sorted(PRESETS) + sorted(PRESET_ALIASES),
        help="sampling preset of the synthetic materials",
    )
    e.add_argument(
        "--basis-size", type=positive_int, default=256, help="class basis size (capped by the training data)"
    )
    e.add_argument(
        "--candidates", type=positive_int, default=128, help="random candidates the greedy selection scores a step"
    )
    e.add_argument("--clusters", type=positive_int, default=4, help="apparent BTF: patch clusters")
    e.add_argument("--patch-q", type=positive_int, default=128, help="apparent BTF: model dimension per cluster")
    e.add_argument("--psm", help="the psm folder (default: psm in the folder $LINBTF_DATA names, if set)")
    e.add_argument("--no-psm", action="store_true", help="skip the real photographs")
    e.add_argument("--rti", help="an RTI .lp folder (default: rti-lion in $LINBTF_DATA, if set)")
    e.add_argument("--no-rti", action="store_true", help="skip the RTI capture")
    e.add_argument("--seed", type=non_negative_int, default=0, help="random seed")
    e.add_argument(
        "--workers",
        type=positive_int,
        default=1,
        help="processes for the independent parts (each kind, psm, rti-lion); the same results",
    )
    e.add_argument("--json", action="store_true", help="print the summary as JSON")
    e.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    add_force(e)
    e.set_defaults(func=_cmd_experiment)
