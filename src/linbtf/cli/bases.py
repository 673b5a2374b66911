"""Verbs on common bases and coefficient space: ``basis``, ``search``, ``classify``,
``experiment bases``, ``experiment open-questions`` and ``experiment patches``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import ArgumentError, ShapeError
from ._common import (
    BTF_SUFFIXES,
    add_encoding_option,
    add_force,
    check_output,
    non_negative_int,
    positive_int,
    read_basis,
    read_btf,
    renamed_option,
)


def _cmd_basis_train(args) -> int:
    from .. import io
    from ..workflows.training import default_name, train_basis_files

    if args.basis_size is None:
        raise ArgumentError("--basis-size is required (the number of basis vectors)")
    check_output(args.output, what="a basis", suffixes=(".npz", ".zarr"), force=args.force, inputs=args.files)
    name = args.name or default_name(args.output)
    basis = train_basis_files(args.files, args.basis_size, rank=args.rank, channel=args.channel,
                              color_model=args.color_model, method=args.method, memory=args.memory,
                              workers=args.workers, scheduler=args.scheduler, name=name, progress=not args.quiet)
    io.write(args.output, basis)
    info = {"basis": str(args.output), "name": name, "size": basis.k, "channel": basis.channel,
            "color_model": basis.color_model, "method": basis.meta.get("method"), "materials": basis.materials}
    if args.json:
        print(json.dumps(info))
    else:
        print(f"wrote {args.output}: basis {name!r} of {basis.k} vectors, channel {basis.channel} "
              f"({basis.color_model}), {info['method']}, from {len(basis.materials)} material(s)")
    return 0


def _cmd_basis_project(args) -> int:
    from .. import io

    if args.output:
        check_output(args.output, what="a model", suffixes=BTF_SUFFIXES, force=args.force,
                     inputs=[args.file, args.basis])
    basis = read_basis(args.basis)
    if args.basis_size:
        basis = basis.truncate(args.basis_size)
    btf = read_btf(args.file)
    X = basis.project(btf)
    error = float(basis.projection_error(btf, [basis.k])[0])
    result = {"file": str(args.file), "basis": str(args.basis), "size": basis.k, "channel": basis.channel,
              "relative_error": error}
    if args.output:
        # The per-material truncated SVD of the projection, without touching B again (DESIGN.md 2.3).
        from ..model import LinearModel

        norm2 = float(np.sum(basis.matrix(btf).astype(np.float64) ** 2))
        cm = basis.refactor(X, args.rank, norm2=norm2)
        model = LinearModel({basis.channel: cm}, sampling=btf.sampling, shape=btf.shape,
                            color_model=basis.color_model, name=btf.name,
                            meta={"projected_on": basis.meta.get("name", str(args.basis)), "basis_size": basis.k})
        io.write(args.output, model)
        result["model"] = str(args.output)
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        print(f"{args.file}: relative projection error {error:.6g} on {basis.k} vectors of {args.basis}")
        if args.output:
            print(f"wrote {args.output}")
    return 0


def _cmd_search(args) -> int:
    from ..compare import AbrdfIndex

    basis = read_basis(args.basis)
    query = read_btf(args.query)
    index = AbrdfIndex(basis, dims=args.dims)
    for f in args.database:
        index.add(read_btf(f))
    h, w = query.shape
    x = w // 2 if args.x is None else args.x
    y = h // 2 if args.y is None else args.y
    if not (0 <= x < w and 0 <= y < h):
        raise ShapeError(f"texel ({x}, {y}) outside the {w} x {h} query")
    col = x + w * y
    Xq = basis.truncate(index.dims).project(query)[:, [col]]
    dist, mats, texels = index.query(Xq, top=args.top)
    hits = []
    for d, mname, t in zip(dist[0], mats[0], texels[0]):
        hits.append({"material": str(mname), "texel": int(t), "distance": float(d)})
    result = {"query": str(args.query), "texel": [x, y], "dims": index.dims, "database_texels": index.size,
              "neighbours": hits}
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        for hit in hits:
            print(f"{hit['material']:>20} texel {hit['texel']:>7}  distance {hit['distance']:.5g}")
    return 0


def _cmd_classify(args) -> int:
    from ..compare import classify

    btf = read_btf(args.file)
    bases = {}
    for f in args.bases:
        b = read_basis(f)
        bases[b.meta.get("name") or Path(f).stem] = b
    kind, errors = classify(btf, bases, args.basis_size)
    if args.json:
        print(json.dumps({"file": str(args.file), "class": kind, "projection_errors": errors}, indent=1))
    else:
        print(kind)
        for k, e in sorted(errors.items(), key=lambda kv: kv[1]):
            print(f"  {k:>12}: projection error {e:.5g}")
    return 0


def _cmd_experiment_bases(args) -> int:
    from ..experiments import bases

    # A folder it resumes in (--resume) is accepted as it is; otherwise the one rule.
    check_output(args.out, what="the experiment", folder=True, force=args.force or args.resume, option="--out")
    btfs = bases.load_database(args.data) if args.data else None
    res = bases.run(args.out, btfs=btfs, kinds=args.kinds, per_kind=args.per_kind, size=args.size,
                    sampling=args.sampling, rank=args.rank, reference_rank=args.reference_rank, rounds=args.rounds,
                    max_size=args.max_size, seed=args.seed, progress=not args.quiet, resume=args.resume)
    if args.json:
        print(json.dumps({"kinds": res["kinds"], "reference_rank": res["reference_rank"],
                          "report": str(Path(args.out).resolve() / "report.html")}, default=str))
        return 0
    for kind, e in res["kinds"].items():
        print(f"{kind:>8}: rank-{res['reference_rank']} error {e['reference_error']:.4g}; basis size to match: "
              f"class {e['class']['size_matching_reference']}, global {e['global']['size_matching_reference']}")
    print(f"report: {Path(args.out).resolve() / 'report.html'}")
    return 0


def _cmd_experiment_open(args) -> int:
    from ..experiments import bases, open_questions

    # Its folder is where it resumes (or, --restart, starts again): an existing one is what it expects.
    check_output(args.out, what="the experiment", folder=True, force=True, option="--out")
    btfs = bases.load_database(args.data) if args.data else None
    res = open_questions.run(args.out, btfs=btfs, kinds=args.kinds, per_kind=args.per_kind, size=args.size,
                             sampling=args.sampling, rank=args.rank, rounds=args.rounds, seed=args.seed, progress=not args.quiet,
                             resume=not args.restart)
    summary = {"training_size": res["training_size"],
               "cluster_purity": res["clustering"]["cluster_purity"],
               "hand_made_error": res["clustering"]["hand_made_error"],
               "automatic_error": res["clustering"]["automatic_error"],
               "scale": {k: v for k, v in res["scale"].items() if k != "test_materials"}}
    report = Path(args.out).resolve() / "report.html"
    if args.json:
        print(json.dumps({**summary, "report": str(report)}, default=str))
        return 0
    # the human form has been this JSON (indented) and the report's path, since before --json existed
    print(json.dumps(summary, indent=1, default=str))
    print(f"report: {report}")
    return 0

def _cmd_experiment_patches(args) -> int:
    from ..experiments import patches

    bad = [f for f in args.fractions if not 0 < f <= 1]
    if bad:
        raise ArgumentError(f"--fractions must lie in (0, 1], got {bad[0]}")
    check_output(args.out, what="the experiment", folder=True, force=args.force, option="--out")
    res = patches.run(args.out, kinds=args.kinds, train_per_kind=args.train_per_kind,
                      validation_per_kind=args.validation_per_kind, tests_per_kind=args.tests_per_kind,
                      size=args.size, sampling=args.sampling, k=args.basis_size, fractions=args.fractions,
                      clusters=args.clusters, patch_q=args.patch_q, rng=args.seed, progress=not args.quiet)
    if args.json:
        print(json.dumps({"kinds": res["kinds"], "report": str(Path(args.out).resolve() / "report.html")},
                         default=str))
        return 0
    for kind, e in res["kinds"].items():
        for r in e["results"]:
            print(f"{kind:>8} {100 * r['fraction']:5.1f} %: class basis (MAP) {r['map']:.4f}, apparent BTF "
                  f"{r['patch']:.4f} ({r['chosen_clusters']} clusters) -> {r['winner']}")
    print(f"report: {Path(args.out).resolve() / 'report.html'}")
    return 0


def register(sub) -> None:
    """Add this module's verbs to the ``linbtf`` sub-parsers."""
    b = sub.add_parser("basis", help="common bases: train one, project a BTF onto one")
    bsub = b.add_subparsers(dest="basis_verb", metavar="ACTION", required=True)
    bt = bsub.add_parser("train", help="train a class or global basis from BTF files or Zarr stores")
    bt.add_argument("files", nargs="+", help="training BTFs (Zarr stores are trained out of core)")
    bt.add_argument("--basis-size", type=positive_int, help="basis vectors (required)")
    renamed_option(bt, "--size", "--basis-size", type=positive_int)
    bt.add_argument("--rank", type=positive_int, default=512, help="per-material fit rank (capped by the data)")
    bt.add_argument("--channel", default="logY", help="channel the basis spans")
    bt.add_argument("--color-model", choices=("ubo2014", "yuv", "rgb"), help="colour model of the fits (default: "
                    "the one the channel belongs to: logY -> ubo2014, Y -> yuv, R/G/B -> rgb)")
    bt.add_argument("--method", default="merge", choices=("merge", "gram"),
                    help="merge rank-r fits in a tree (default) or the exact sum of Gram matrices")
    bt.add_argument("--name", help="basis name (default: the output's stem), e.g. the class")
    bt.add_argument("--memory", help="stores: memory budget per fit, e.g. 2G")
    bt.add_argument("--workers", type=positive_int, help="stores: run on a local dask cluster of N workers")
    bt.add_argument("--scheduler", help="stores: run on the dask cluster at this address")
    bt.add_argument("-o", "--output", required=True, help="the basis file to write (.npz or .zarr)")
    bt.add_argument("--json", action="store_true", help="print what was written as JSON")
    bt.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    add_force(bt)
    add_encoding_option(bt, "files")
    bt.set_defaults(func=_cmd_basis_train)

    bp = bsub.add_parser("project", help="code a BTF over a basis; print the relative projection error")
    bp.add_argument("file", help="the BTF to project")
    bp.add_argument("--basis", required=True, help="the basis file")
    bp.add_argument("--basis-size", type=positive_int, help="use the basis' first BASIS_SIZE vectors (default: all)")
    renamed_option(bp, "--size", "--basis-size", type=positive_int)
    bp.add_argument("--rank", type=positive_int, help="with -o: rank of the re-factorised model (default: the basis size)")
    bp.add_argument("-o", "--output", help="write the projection's own truncated SVD, a model: .npz, .zarr or "
                    ".btf (default: none)")
    bp.add_argument("--json", action="store_true", help="print the result as JSON")
    bp.add_argument("-q", "--quiet", action="store_true", help="accepted for scripts; project shows no progress")
    add_force(bp)
    add_encoding_option(bp, "file")
    bp.set_defaults(func=_cmd_basis_project)

    se = sub.add_parser("search", help="nearest ABRDFs of a query texel across a database")
    se.add_argument("query", help="the BTF whose texel is searched for")
    se.add_argument("--basis", required=True, help="the basis that codes the ABRDFs")
    se.add_argument("--database", nargs="+", required=True, help="BTF files to search")
    se.add_argument("--x", type=non_negative_int, help="query texel x (default: centre)")
    se.add_argument("--y", type=non_negative_int, help="query texel y (default: centre)")
    se.add_argument("--top", type=positive_int, default=5, help="neighbours listed")
    se.add_argument("--dims", type=positive_int, help="coefficients compared (default: the whole basis)")
    se.add_argument("--json", action="store_true", help="print the result as JSON")
    se.add_argument("-q", "--quiet", action="store_true", help="accepted for scripts; search shows no progress")
    add_encoding_option(se, "query", "database")
    se.set_defaults(func=_cmd_search)

    c = sub.add_parser("classify", help="the class of a material by the nearest class basis")
    c.add_argument("file", help="the BTF to classify")
    c.add_argument("--bases", nargs="+", required=True, help="one basis per class")
    c.add_argument("--basis-size", type=positive_int, help="basis vectors used per class (default: all)")
    renamed_option(c, "--size", "--basis-size", type=positive_int)
    c.add_argument("--json", action="store_true", help="print the result as JSON")
    c.add_argument("-q", "--quiet", action="store_true", help="accepted for scripts; classify shows no progress")
    add_encoding_option(c, "file")
    c.set_defaults(func=_cmd_classify)


def register_experiments(experiments) -> None:
    """Add this module's ``linbtf experiment`` entries."""
    from ..sampling import PRESET_ALIASES, PRESETS
    from ..synth import KINDS, PAPER_KINDS

    def database_options(parser, out: str, rank: int) -> None:
        """The options both experiments share: where the materials come from and how they are fitted."""
        parser.add_argument("--out", default=out, help="output folder")
        parser.add_argument("--data", help="a folder of BTF files (kind from meta or file name); default synthetic")
        parser.add_argument("--kinds", nargs="+", default=list(PAPER_KINDS), choices=sorted(KINDS), metavar="KIND",
                            help=f"synthetic kinds (default: the paper's {' '.join(PAPER_KINDS)}; any of "
                                 f"{', '.join(sorted(KINDS))})")
        parser.add_argument("--per-kind", type=positive_int, default=8, help="synthetic materials per kind")
        parser.add_argument("--size", type=positive_int, default=32, help="texels per side of the synthetic materials")
        parser.add_argument("--sampling", default="dome2", choices=sorted(PRESETS) + sorted(PRESET_ALIASES),
                            help="sampling preset")
        parser.add_argument("--rank", type=positive_int, default=rank, help="per-material fit rank")

    eb = experiments.add_parser("bases", help="class vs global bases against basis size (the paper's Figure 3)")
    database_options(eb, "experiment-bases", 512)
    eb.add_argument("--reference-rank", type=positive_int, default=128, help="rank of the per-material reference fit")
    eb.add_argument("--rounds", type=positive_int, default=4, help="cross-validation rounds")
    eb.add_argument("--max-size", type=positive_int, default=2048, help="largest basis size")
    eb.add_argument("--seed", type=non_negative_int, default=0, help="random seed")
    eb.add_argument("--resume", action="store_true",
                    help="keep each finished fit and round in OUT/parts and reuse them when run again "
                    "(an existing OUT is then accepted without --force)")
    eb.add_argument("--json", action="store_true", help="print the summary as JSON")
    eb.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    add_force(eb)
    eb.set_defaults(func=_cmd_experiment_bases)

    eo = experiments.add_parser("open-questions", help="training-set size, automatic clustering, spatial scale")
    database_options(eo, "experiment-open-questions", 256)
    eo.add_argument("--rounds", type=positive_int, default=4, help="cross-validation rounds")
    eo.add_argument("--seed", type=non_negative_int, default=0, help="random seed")
    eo.add_argument("--restart", action="store_true",
                    help="discard the finished parts in OUT/parts (by default a rerun resumes from them; either "
                    "way an existing OUT is accepted, so this experiment has no --force)")
    eo.add_argument("--json", action="store_true", help="print the summary as JSON (one line)")
    eo.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    eo.set_defaults(func=_cmd_experiment_open)

    ep = experiments.add_parser("patches", help="apparent BTFs (patch clusters chosen by held-out error) against "
                                                "the class basis, by kind and budget")
    ep.add_argument("--out", default="experiment-patches", help="output folder")
    ep.add_argument("--kinds", nargs="+", default=sorted(KINDS), choices=sorted(KINDS), metavar="KIND",
                    help="synthetic kinds (default: all)")
    ep.add_argument("--train-per-kind", type=positive_int, default=8, help="training materials per kind")
    ep.add_argument("--validation-per-kind", type=positive_int, default=2,
                    help="materials per kind that choose the cluster count")
    ep.add_argument("--tests-per-kind", type=positive_int, default=2, help="held-out test materials per kind")
    ep.add_argument("--size", type=positive_int, default=16, help="texels per side")
    ep.add_argument("--sampling", default="ubo2003", choices=sorted(PRESETS) + sorted(PRESET_ALIASES),
                    help="sampling preset")
    ep.add_argument("--basis-size", type=positive_int, default=128, help="class basis size")
    ep.add_argument("--fractions", type=float, nargs="+", default=[0.02, 0.04, 0.06, 0.10],
                    help="fractions of the images measured")
    ep.add_argument("--clusters", type=positive_int, nargs="+", default=[1, 2, 4, 8],
                    help="candidate patch cluster counts")
    ep.add_argument("--patch-q", type=positive_int, default=64, help="dimension of each cluster's model")
    ep.add_argument("--seed", type=non_negative_int, default=0, help="random seed")
    ep.add_argument("--json", action="store_true", help="print the summary as JSON")
    ep.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    add_force(ep)
    ep.set_defaults(func=_cmd_experiment_patches)
