"""``linbtf experiment bases`` and ``experiment open-questions``: the experiments on common bases
(:mod:`linbtf.experiments.bases`, :mod:`~linbtf.experiments.open_questions`), registered by :mod:`linbtf.cli` (``EXPERIMENT_MODULES``)."""

from __future__ import annotations

import json
from pathlib import Path

from ._common import check_output
from ._options import add_force, non_negative_int, positive_int


def _cmd_experiment_bases(args) -> int:
    from ..experiments import bases

    # A folder it resumes in (--resume) is accepted as it is; otherwise the one rule.
    check_output(args.out, what="the experiment", folder=True, force=args.force or args.resume, option="--out")
    btfs = bases.load_database(args.data) if args.data else None
    res = bases.run(
        args.out,
        btfs=btfs,
        kinds=args.kinds,
        per_kind=args.per_kind,
        size=args.size,
        sampling=args.sampling,
        rank=args.rank,
        reference_rank=args.reference_rank,
        rounds=args.rounds,
        k_max=args.max_size,
        rng=args.seed,
        progress=args.progress,
        resume=args.resume,
    )
    if args.json:
        print(
            json.dumps(
                {
                    "kinds": res["kinds"],
                    "reference_rank": res["reference_rank"],
                    "report": str(Path(args.out).resolve() / "report.html"),
                },
                default=str,
            )
        )
        return 0
    for kind, e in res["kinds"].items():
        print(
            f"{kind:>8}: rank-{res['reference_rank']} error {e['reference_error']:.4g}; basis size to match: "
            f"class {e['class']['size_matching_reference']}, global {e['global']['size_matching_reference']}"
        )
    print(f"report: {Path(args.out).resolve() / 'report.html'}")
    return 0


def _cmd_experiment_open(args) -> int:
    from ..experiments import bases, open_questions

    # Its folder is where it resumes (or, --restart, starts again): an existing one is what it expects.
    check_output(args.out, what="the experiment", folder=True, force=True, option="--out")
    btfs = bases.load_database(args.data) if args.data else None
    res = open_questions.run(
        args.out,
        btfs=btfs,
        kinds=args.kinds,
        per_kind=args.per_kind,
        size=args.size,
        sampling=args.sampling,
        rank=args.rank,
        rounds=args.rounds,
        rng=args.seed,
        progress=args.progress,
        resume=not args.restart,
    )
    summary = {
        "training_size": res["training_size"],
        "cluster_purity": res["clustering"]["cluster_purity"],
        "hand_made_error": res["clustering"]["hand_made_error"],
        "automatic_error": res["clustering"]["automatic_error"],
        "scale": {k: v for k, v in res["scale"].items() if k != "test_materials"},
    }
    report = Path(args.out).resolve() / "report.html"
    if args.json:
        print(json.dumps({**summary, "report": str(report)}, default=str))
        return 0
    # the human form has been this JSON (indented) and the report's path, since before --json existed
    print(json.dumps(summary, indent=1, default=str))
    print(f"report: {report}")
    return 0


def register_experiments(experiments) -> None:
    """Add this module's ``linbtf experiment`` entries."""
    from ..sampling import PRESET_ALIASES, PRESETS
    from ..synth import KINDS, PAPER_KINDS

    def database_options(parser, out: str, rank: int) -> None:
        """The options both experiments share: where the materials come from and how they are fitted."""
        parser.add_argument("--out", default=out, help="output folder")
        parser.add_argument("--data", help="a folder of BTF files (kind from meta or file name); default synthetic")
        parser.add_argument(
            "--kinds",
            nargs="+",
            default=list(PAPER_KINDS),
            choices=sorted(KINDS),
            metavar="KIND",
            help=f"synthetic kinds (default: the paper's {' '.join(PAPER_KINDS)}; any of {', '.join(sorted(KINDS))})",
        )
        parser.add_argument("--per-kind", type=positive_int, default=8, help="synthetic materials per kind")
        parser.add_argument("--size", type=positive_int, default=32, help="texels per side of the synthetic materials")
        parser.add_argument(
            "--sampling", default="dome2", choices=sorted(PRESETS) + sorted(PRESET_ALIASES), help="sampling preset"
        )
        parser.add_argument("--rank", type=positive_int, default=rank, help="per-material fit rank")

    eb = experiments.add_parser("bases", help="class vs global bases against basis size (the paper's Figure 3)")
    database_options(eb, "experiment-bases", 512)
    eb.add_argument("--reference-rank", type=positive_int, default=128, help="rank of the per-material reference fit")
    eb.add_argument("--rounds", type=positive_int, default=4, help="cross-validation rounds")
    eb.add_argument("--max-size", type=positive_int, default=2048, help="largest basis size")
    eb.add_argument("--seed", type=non_negative_int, default=0, help="random seed")
    eb.add_argument(
        "--resume",
        action="store_true",
        help="keep each finished fit and round in OUT/parts and reuse them when run again "
        "(an existing OUT is then accepted without --force)",
    )
    eb.add_argument("--json", action="store_true", help="print the summary as JSON")
    eb.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    add_force(eb)
    eb.set_defaults(func=_cmd_experiment_bases)

    eo = experiments.add_parser("open-questions", help="training-set size, automatic clustering, spatial scale")
    database_options(eo, "experiment-open-questions", 256)
    eo.add_argument("--rounds", type=positive_int, default=4, help="cross-validation rounds")
    eo.add_argument("--seed", type=non_negative_int, default=0, help="random seed")
    eo.add_argument(
        "--restart",
        action="store_true",
        help="discard the finished parts in OUT/parts (by default a rerun resumes from them; either "
        "way an existing OUT is accepted, so this experiment has no --force)",
    )
    eo.add_argument("--json", action="store_true", help="print the summary as JSON (one line)")
    eo.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    eo.set_defaults(func=_cmd_experiment_open)
