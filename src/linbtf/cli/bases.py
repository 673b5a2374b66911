"""Verbs on common bases and coefficient space: ``basis``, ``search``, ``classify``,
``experiment bases`` and ``experiment open-questions``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import LinbtfError
from ._common import read_basis, read_btf


def _cmd_basis_train(args) -> int:
    from tqdm.auto import tqdm

    from .. import io
    from ..basis import train, train_gram
    from ..io.store import is_store

    name = args.name or Path(args.output).stem
    stores = [is_store(f) for f in args.files]
    if all(stores):
        # Out of core: the stores are read a block at a time, never whole.
        from ..scale.database import train_basis

        common = dict(rank=args.rank, channel=args.channel, method=args.method, memory=args.memory, name=name)
        if args.workers or args.scheduler:
            from ..scale.distributed import cluster

            with cluster(args.scheduler, args.workers) as client:
                basis = train_basis(args.files, args.size, client=client, **common)
        else:
            basis = train_basis(args.files, args.size, progress=not args.quiet, **common)
    elif any(stores):
        raise LinbtfError("give either Zarr stores (trained out of core) or in-memory BTF files, not a mix")
    elif args.workers or args.scheduler or args.memory:
        raise LinbtfError("--workers, --scheduler and --memory need Zarr stores (linbtf convert FILE STORE.zarr)")
    else:
        from ..model import fit

        btfs = [read_btf(f) for f in tqdm(args.files, desc="read", unit="file", disable=args.quiet)]
        if args.method == "gram":
            # The channel names the colour model: the files' own, or log Y / chroma (the paper's) by default.
            own = args.channel in (btfs[0].channels or ())
            basis = train_gram(btfs, args.size, channel=args.channel,
                               color_model=btfs[0].color_model if own else "ubo2014", name=name)
        else:
            models = [fit(b, min(args.rank, b.n, b.m), channel=args.channel)
                      for b in tqdm(btfs, desc="fit", unit="material", disable=args.quiet)]
            basis = train(models, args.size, channel=args.channel, name=name)
    basis.meta["name"] = name
    io.write(args.output, basis)
    print(json.dumps({"basis": str(args.output), "name": name, "size": basis.k, "channel": basis.channel,
                      "method": basis.meta.get("method"), "materials": basis.materials}))
    return 0


def _cmd_basis_project(args) -> int:
    from .. import io

    basis = read_basis(args.basis)
    if args.size:
        basis = basis.truncate(args.size)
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
        raise LinbtfError(f"texel ({x}, {y}) outside the {w} x {h} query")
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
    kind, errors = classify(btf, bases, args.size)
    if args.json:
        print(json.dumps({"file": str(args.file), "class": kind, "projection_errors": errors}, indent=1))
    else:
        print(kind)
        for k, e in sorted(errors.items(), key=lambda kv: kv[1]):
            print(f"  {k:>12}: projection error {e:.5g}")
    return 0


def _cmd_experiment_bases(args) -> int:
    from ..experiments import bases

    btfs = bases.load_database(args.data) if args.data else None
    res = bases.run(args.out, btfs=btfs, per_kind=args.per_kind, size=args.size, sampling=args.sampling,
                    rank=args.rank, reference_rank=args.reference_rank, rounds=args.rounds,
                    max_size=args.max_size, seed=args.seed, progress=not args.quiet)
    for kind, e in res["kinds"].items():
        print(f"{kind:>8}: rank-{res['reference_rank']} error {e['reference_error']:.4g}; basis size to match: "
              f"class {e['class']['size_matching_reference']}, global {e['global']['size_matching_reference']}")
    print(f"report: {Path(args.out).resolve() / 'report.html'}")
    return 0


def _cmd_experiment_open(args) -> int:
    from ..experiments import bases, open_questions

    btfs = bases.load_database(args.data) if args.data else None
    res = open_questions.run(args.out, btfs=btfs, per_kind=args.per_kind, size=args.size, sampling=args.sampling,
                             rank=args.rank, rounds=args.rounds, seed=args.seed, progress=not args.quiet)
    print(json.dumps({"training_size": res["training_size"],
                      "cluster_purity": res["clustering"]["cluster_purity"],
                      "hand_made_error": res["clustering"]["hand_made_error"],
                      "automatic_error": res["clustering"]["automatic_error"],
                      "scale": {k: v for k, v in res["scale"].items() if k != "test_materials"}}, indent=1))
    print(f"report: {Path(args.out).resolve() / 'report.html'}")
    return 0

def register(sub) -> None:
    """Add this module's verbs to the ``linbtf`` sub-parsers."""

    b = sub.add_parser("basis", help="common bases: train one, project a BTF onto one")
    bsub = b.add_subparsers(dest="basis_verb", metavar="ACTION", required=True)
    bt = bsub.add_parser("train", help="train a class or global basis from BTF files or Zarr stores")
    bt.add_argument("files", nargs="+", help="training BTFs (Zarr stores are trained out of core)")
    bt.add_argument("--size", type=int, required=True, help="basis vectors")
    bt.add_argument("--rank", type=int, default=512, help="per-material fit rank (capped by the data)")
    bt.add_argument("--channel", default="logY")
    bt.add_argument("--method", default="merge", choices=("merge", "gram"),
                    help="merge rank-r fits in a tree (default) or the exact sum of Gram matrices")
    bt.add_argument("--name", help="basis name (default: the output's stem), e.g. the class")
    bt.add_argument("--memory", help="stores: memory budget per fit, e.g. 2G")
    bt.add_argument("--workers", type=int, help="stores: run on a local dask cluster of N workers")
    bt.add_argument("--scheduler", help="stores: run on the dask cluster at this address")
    bt.add_argument("-o", "--output", required=True)
    bt.add_argument("-q", "--quiet", action="store_true")
    bt.set_defaults(func=_cmd_basis_train)

    bp = bsub.add_parser("project", help="code a BTF over a basis; print the relative projection error")
    bp.add_argument("file", help="the BTF to project")
    bp.add_argument("--basis", required=True)
    bp.add_argument("--size", type=int, help="use the basis' first SIZE vectors")
    bp.add_argument("--rank", type=int, help="with -o: rank of the re-factorised model (default: the size)")
    bp.add_argument("-o", "--output", help="write the projection's own truncated SVD (a model)")
    bp.add_argument("--json", action="store_true")
    bp.set_defaults(func=_cmd_basis_project)

    se = sub.add_parser("search", help="nearest ABRDFs of a query texel across a database")
    se.add_argument("query", help="the BTF whose texel is searched for")
    se.add_argument("--basis", required=True)
    se.add_argument("--database", nargs="+", required=True, help="BTF files to search")
    se.add_argument("--x", type=int, help="query texel x (default: centre)")
    se.add_argument("--y", type=int, help="query texel y (default: centre)")
    se.add_argument("--top", type=int, default=5)
    se.add_argument("--dims", type=int, help="coefficients compared (default: the whole basis)")
    se.add_argument("--json", action="store_true")
    se.set_defaults(func=_cmd_search)

    c = sub.add_parser("classify", help="the class of a material by the nearest class basis")
    c.add_argument("file")
    c.add_argument("--bases", nargs="+", required=True, help="one basis per class")
    c.add_argument("--size", type=int, help="basis vectors used per class")
    c.add_argument("--json", action="store_true")
    c.set_defaults(func=_cmd_classify)


def register_experiments(experiments) -> None:
    """Add this module's ``linbtf experiment`` entries."""
    from ..sampling import PRESETS

    eb = experiments.add_parser("bases", help="class vs global bases against basis size (the paper's Figure 3)")
    eb.add_argument("--out", default="experiment-bases")
    eb.add_argument("--data", help="a folder of BTF files (kind from meta or file name); default synthetic")
    eb.add_argument("--per-kind", type=int, default=8)
    eb.add_argument("--size", type=int, default=32, help="texels per side of the synthetic materials")
    eb.add_argument("--sampling", default="dome2", choices=sorted(PRESETS))
    eb.add_argument("--rank", type=int, default=512, help="per-material fit rank")
    eb.add_argument("--reference-rank", type=int, default=128)
    eb.add_argument("--rounds", type=int, default=4)
    eb.add_argument("--max-size", type=int, default=2048, help="largest basis size")
    eb.add_argument("--seed", type=int, default=0)
    eb.add_argument("-q", "--quiet", action="store_true")
    eb.set_defaults(func=_cmd_experiment_bases)

    eo = experiments.add_parser("open-questions", help="training-set size, automatic clustering, spatial scale")
    eo.add_argument("--out", default="experiment-open-questions")
    eo.add_argument("--data", help="a folder of BTF files (kind from meta or file name); default synthetic")
    eo.add_argument("--per-kind", type=int, default=8)
    eo.add_argument("--size", type=int, default=32)
    eo.add_argument("--sampling", default="dome2", choices=sorted(PRESETS))
    eo.add_argument("--rank", type=int, default=256)
    eo.add_argument("--rounds", type=int, default=4)
    eo.add_argument("--seed", type=int, default=0)
    eo.add_argument("-q", "--quiet", action="store_true")
    eo.set_defaults(func=_cmd_experiment_open)
