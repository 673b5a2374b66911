"""``linbtf experiment patches``: sparse acquisition by patches."""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import ArgumentError
from ._common import check_output
from ._options import add_force, non_negative_int, positive_int


def _cmd_experiment_patches(args) -> int:
    from ..experiments import patches

    bad = [f for f in args.fractions if not 0 < f <= 1]
    if bad:
        raise ArgumentError(f"--fractions must lie in (0, 1], got {bad[0]}")
    check_output(args.out, what="the experiment", folder=True, force=args.force, option="--out")
    res = patches.run(
        args.out,
        kinds=args.kinds,
        train_per_kind=args.train_per_kind,
        validation_per_kind=args.validation_per_kind,
        tests_per_kind=args.tests_per_kind,
        size=args.size,
        sampling=args.sampling,
        k=args.basis_size,
        fractions=args.fractions,
        clusters=args.clusters,
        patch_q=args.patch_q,
        rng=args.seed,
        progress=args.progress,
    )
    if args.json:
        print(json.dumps({"kinds": res["kinds"], "report": str(Path(args.out).resolve() / "report.html")}, default=str))
        return 0
    for kind, e in res["kinds"].items():
        for r in e["results"]:
            print(
                f"{kind:>8} {100 * r['fraction']:5.1f} %: class basis (MAP) {r['map']:.4f}, apparent BTF "
                f"{r['patch']:.4f} ({r['chosen_clusters']} clusters) -> {r['winner']}"
            )
    print(f"report: {Path(args.out).resolve() / 'report.html'}")
    return 0


def register_experiments(experiments) -> None:
    """Add ``experiment patches``."""
    from ..sampling import PRESET_ALIASES, PRESETS
    from ..synth import KINDS

    ep = experiments.add_parser(
        "patches",
        help="apparent BTFs (patch clusters chosen by held-out error) against the class basis, by kind and budget",
    )
    ep.add_argument("--out", default="experiment-patches", help="output folder")
    ep.add_argument(
        "--kinds",
        nargs="+",
        default=sorted(KINDS),
        choices=sorted(KINDS),
        metavar="KIND",
        help="synthetic kinds (default: all)",
    )
    ep.add_argument("--train-per-kind", type=positive_int, default=8, help="training materials per kind")
    ep.add_argument(
        "--validation-per-kind", type=positive_int, default=2, help="materials per kind that choose the cluster count"
    )
    ep.add_argument("--tests-per-kind", type=positive_int, default=2, help="held-out test materials per kind")
    ep.add_argument("--size", type=positive_int, default=16, help="texels per side")
    ep.add_argument(
        "--sampling", default="ubo2003", choices=sorted(PRESETS) + sorted(PRESET_ALIASES), help="sampling preset"
    )
    ep.add_argument("--basis-size", type=positive_int, default=128, help="class basis size")
    ep.add_argument(
        "--fractions", type=float, nargs="+", default=[0.02, 0.04, 0.06, 0.10], help="fractions of the images measured"
    )
    ep.add_argument(
        "--clusters", type=positive_int, nargs="+", default=[1, 2, 4, 8], help="candidate patch cluster counts"
    )
    ep.add_argument("--patch-q", type=positive_int, default=64, help="dimension of each cluster's model")
    ep.add_argument("--seed", type=non_negative_int, default=0, help="random seed")
    ep.add_argument("--json", action="store_true", help="print the summary as JSON")
    ep.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    add_force(ep)
    ep.set_defaults(func=_cmd_experiment_patches)
