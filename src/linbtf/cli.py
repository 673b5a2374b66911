"""The ``linbtf`` command line.

Verbs: ``demo`` (the main job), ``synth`` (render a synthetic material),
``fit`` (a linear model of a BTF file), ``basis`` (train a common basis),
``search`` (nearest ABRDFs across a database), ``classify`` (nearest class
basis), ``experiment`` (the paper's experiments), ``sampling`` (describe or
export a sampling). ``linbtf VERB --help`` for each.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from .errors import LinbtfError

__all__ = ["main", "build_parser"]


def _cmd_demo(args) -> int:
    from .demo import run_demo

    summary = run_demo(args.out, per_kind=args.per_kind, size=args.size, sampling=args.sampling,
                       rank=args.rank, seed=args.seed, progress=not args.quiet)
    out = Path(args.out).resolve()
    print(f"report:  {out / 'report.html'}")
    print(f"results: {out / 'results.json'}")
    print(f"{len(summary['materials'])} materials, wall time {summary['wall_seconds']:.1f} s")
    return 0


def _cmd_synth(args) -> int:
    from . import io, synth

    t0 = time.perf_counter()
    btf = synth.material(args.kind, args.size, args.sampling, rng=args.seed, progress=not args.quiet)
    path = io.write(args.output, btf)
    print(f"wrote {path} ({btf.n} angle pairs x {btf.m} texels x {len(btf.channels)} channels, "
          f"{btf.nbytes / 2**20:.1f} MiB, rendered in {time.perf_counter() - t0:.1f} s)", file=sys.stderr)
    return 0


def _cmd_fit(args) -> int:
    from . import io
    from .btf import Btf
    from .model import fit

    btf = io.read(args.file)
    if not isinstance(btf, Btf):
        raise LinbtfError(f"{args.file} holds a {type(btf).__name__}, not a BTF")
    t0 = time.perf_counter()
    model = fit(btf, args.rank, channel=args.channel, progress=not args.quiet)
    seconds = time.perf_counter() - t0
    errors = model.relative_error(btf)
    if args.output:
        io.write(args.output, model)
    if args.json:
        print(json.dumps({"file": str(args.file), "rank": args.rank, "color_model": model.color_model,
                          "relative_error": errors, "fit_seconds": seconds}, indent=1))
    else:
        for ch, e in errors.items():
            print(f"{ch:>6}: relative error {e:.6g} at rank {args.rank}")
    return 0


def _cmd_sampling(args) -> int:
    from . import sampling

    s = sampling.load(args.name)
    if args.output:
        sampling.save(s, args.output)
        print(f"wrote {args.output}", file=sys.stderr)
    info = {"name": s.name, "pairs": s.n, "grid": s.grid,
            "unique_lights": int(len({tuple(v) for v in s.light.round(9)})),
            "unique_views": int(len({tuple(v) for v in s.view.round(9)}))}
    print(json.dumps(info))
    return 0


def _read_btf(path):
    from . import io
    from .btf import Btf

    obj = io.read(path)
    if not isinstance(obj, Btf):
        raise LinbtfError(f"{path} holds a {type(obj).__name__}, not a BTF")
    return obj


def _read_basis(path):
    from . import io
    from .basis import Basis

    obj = io.read(path)
    if not isinstance(obj, Basis):
        raise LinbtfError(f"{path} holds a {type(obj).__name__}, not a basis")
    return obj


def _cmd_basis(args) -> int:
    from tqdm.auto import tqdm

    from . import io
    from .basis import train
    from .model import fit

    models = []
    for f in tqdm(args.files, desc="fit", unit="material", disable=args.quiet):
        btf = _read_btf(f)
        models.append(fit(btf, min(args.rank, btf.n, btf.m), channel=args.channel))
    name = args.name or Path(args.output).stem
    basis = train(models, args.size, channel=args.channel, name=name)
    basis.meta["name"] = name
    io.write(args.output, basis)
    print(json.dumps({"basis": str(args.output), "name": name, "size": basis.k, "channel": basis.channel,
                      "materials": basis.materials}))
    return 0


def _cmd_search(args) -> int:
    from .compare import AbrdfIndex

    basis = _read_basis(args.basis)
    query = _read_btf(args.query)
    index = AbrdfIndex(basis, dims=args.dims)
    for f in args.database:
        index.add(_read_btf(f))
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
    from .compare import classify

    btf = _read_btf(args.file)
    bases = {}
    for f in args.bases:
        b = _read_basis(f)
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
    from .experiments import bases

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
    from .experiments import bases, open_questions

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


def build_parser() -> argparse.ArgumentParser:
    from . import __version__
    from .sampling import PRESETS
    from .synth import KINDS

    p = argparse.ArgumentParser(prog="linbtf", description="Linear models of material BTFs "
                                "(den Brok, Weinmann, Klein 2015).")
    p.add_argument("--version", action="version", version=f"linbtf {__version__}")
    sub = p.add_subparsers(dest="verb", metavar="VERB", required=True)

    d = sub.add_parser("demo", help="the main job: synthetic database, models, HTML report")
    d.add_argument("--out", default="demo-out", help="output folder (default: demo-out)")
    d.add_argument("--per-kind", type=int, default=3, help="materials per kind (default 3)")
    d.add_argument("--size", type=int, default=32, help="texels per side (default 32)")
    d.add_argument("--sampling", default="ubo2014", choices=sorted(PRESETS))
    d.add_argument("--rank", type=int, default=128, help="rank of the stored models (default 128)")
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    d.set_defaults(func=_cmd_demo)

    s = sub.add_parser("synth", help="render a synthetic material to a .npz BTF")
    s.add_argument("kind", choices=sorted(KINDS))
    s.add_argument("--size", type=int, default=64, help="texels per side (default 64)")
    s.add_argument("--sampling", default="ubo2014", choices=sorted(PRESETS))
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("-o", "--output", required=True, help="output file (.npz)")
    s.add_argument("-q", "--quiet", action="store_true")
    s.set_defaults(func=_cmd_synth)

    f = sub.add_parser("fit", help="fit a truncated SVD per channel and report its error")
    f.add_argument("file", help="a BTF file (.npz)")
    f.add_argument("--rank", type=int, required=True)
    f.add_argument("--channel", default=None, help="fit one channel only, e.g. logY")
    f.add_argument("--json", action="store_true", help="print the result as JSON")
    f.add_argument("-o", "--output", help="also write the model (.npz)")
    f.add_argument("-q", "--quiet", action="store_true")
    f.set_defaults(func=_cmd_fit)

    b = sub.add_parser("basis", help="train a common basis from BTF files")
    b.add_argument("files", nargs="+", help="training BTFs")
    b.add_argument("--size", type=int, required=True, help="basis vectors")
    b.add_argument("--rank", type=int, default=512, help="per-material fit rank (capped by the data)")
    b.add_argument("--channel", default="logY")
    b.add_argument("--name", help="basis name (default: the output's stem), e.g. the class")
    b.add_argument("-o", "--output", required=True)
    b.add_argument("-q", "--quiet", action="store_true")
    b.set_defaults(func=_cmd_basis)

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

    e = sub.add_parser("experiment", help="the paper's experiments")
    esub = e.add_subparsers(dest="experiment", metavar="NAME", required=True)
    eb = esub.add_parser("bases", help="class vs global bases against basis size (the paper's Figure 3)")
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

    eo = esub.add_parser("open-questions", help="training-set size, automatic clustering, spatial scale")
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

    g = sub.add_parser("sampling", help="describe a sampling preset or JSON file; export it")
    g.add_argument("name", help=f"a preset ({', '.join(sorted(PRESETS))}) or a sampling JSON")
    g.add_argument("-o", "--output", help="write it as JSON")
    g.set_defaults(func=_cmd_sampling)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (LinbtfError, FileNotFoundError) as exc:
        print(f"linbtf {args.verb}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
