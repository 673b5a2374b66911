"""Verbs on common bases and coefficient space: ``basis``, ``search``, ``classify``; the experiments on
bases (``experiment bases``, ``experiment open-questions``, ``experiment patches``) are registered from
:mod:`.bases_experiments`."""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import ArgumentError, ShapeError
from ._common import (
    BTF_SUFFIXES,
    add_encoding_option,
    add_force,
    check_output,
    non_negative_int,
    positive_float,
    positive_int,
    read_basis,
    read_btf,
    renamed_option,
)
from .bases_experiments import register_experiments  # noqa: F401 - this module's experiment entries


def _cmd_basis_train(args) -> int:
    from .. import io
    from ..workflows.training import default_name, train_basis_files

    if args.basis_size is None:
        raise ArgumentError("--basis-size is required (the number of basis vectors)")
    check_output(args.output, what="a basis", suffixes=(".npz", ".zarr"), force=args.force, inputs=args.files)
    name = args.name or default_name(args.output)
    basis = train_basis_files(
        args.files,
        args.basis_size,
        rank=args.rank,
        channel=args.channel,
        color_model=args.color_model,
        method=args.method,
        svd_method=args.svd_method,
        memory=args.memory,
        workers=args.workers,
        scheduler=args.scheduler,
        name=name,
        progress=args.progress,
    )
    io.write(args.output, basis)
    info = {
        "basis": str(args.output),
        "name": name,
        "size": basis.k,
        "channel": basis.channel,
        "color_model": basis.color_model,
        "method": basis.meta.get("method"),
        "svd_method": basis.meta.get("svd_method"),
        "materials": basis.materials,
    }
    if args.json:
        print(json.dumps(info))
    else:
        print(
            f"wrote {args.output}: basis {name!r} of {basis.k} vectors, channel {basis.channel} "
            f"({basis.color_model}), {info['method']}, from {len(basis.materials)} material(s)"
        )
    return 0


def _cmd_basis_plan(args) -> int:
    from ..scale.planning import measure_rates, plan_table
    from ..scale.source import memory_budget, parse_bytes

    if args.disk_rate is None:
        raise ArgumentError(
            "--disk-rate is required: the read rate of one machine's store, e.g. 750M (bytes/s; "
            "benchmarks/scale.py measures it with the page cache dropped)"
        )
    machines = [positive_int(x) for x in args.machines.split(",")]
    measured = args.gemm_rate is None or (args.method != "randomized" and args.update_seconds is None)
    gemm, update = args.gemm_rate, args.update_seconds
    if measured:  # what was not given, measured on this machine
        rates = measure_rates(n=args.rows, rank=args.rank)
        gemm = rates.gemm_rate if gemm is None else gemm
        update = rates.update_seconds if update is None else update
    rows = plan_table(
        machines,
        disk_rate=parse_bytes(args.disk_rate),
        read_efficiency=args.read_efficiency,
        gemm_rate=gemm,
        update_seconds=update if args.method != "randomized" else None,
        worker_memory=memory_budget(args.memory),
        workers_per_machine=args.workers_per_machine,
        n=args.rows,
        m=args.columns,
        materials=args.materials,
        channels=args.channels,
        rank=args.rank,
        k=args.basis_size,
        method=args.method,
        network_rate=None if args.network_rate is None else parse_bytes(args.network_rate),
        store_rate=None if args.store_rate is None else parse_bytes(args.store_rate),
    )
    result = {
        "rates": {
            "gemm_rate": gemm,
            "update_seconds": update,
            "measured_here": measured,
            "disk_rate": parse_bytes(args.disk_rate),
            "read_efficiency": args.read_efficiency,
        },
        "plans": [e.as_dict() for e in rows],
    }
    if args.json:
        print(json.dumps(result, indent=1))
        return 0
    src = "measured here" if measured else "given"
    print(
        f"{args.materials} materials x {args.channels} channels of {args.rows:,} x {args.columns:,}, rank "
        f"{args.rank}, a basis of {args.basis_size}; GEMM {gemm / 1e9:.0f} GFLOP/s ({src})"
    )
    for e in rows:
        print(
            f"{e.machines:>4} machine(s), {e.workers} worker(s): {e.total_seconds / 3600:8.1f} h "
            f"(fits {e.fit_seconds_total / 3600:.1f} h, merge {e.merge_seconds / 3600:.2f} h); per fit "
            f"{e.method}, {e.passes} read(s), {e.bound}-bound, {e.fit_seconds_per_material / 60:.1f} min; "
            f"{e.bytes_read_total / 1e12:.1f} TB read, {e.network_bytes / 1e12:.2f} TB over the network"
        )
    return 0


def _cmd_basis_project(args) -> int:
    from .. import io

    if args.output:
        check_output(
            args.output, what="a model", suffixes=BTF_SUFFIXES, force=args.force, inputs=[args.file, args.basis]
        )
    basis = read_basis(args.basis)
    if args.basis_size:
        basis = basis.truncate(args.basis_size)
    btf = read_btf(args.file)
    error = float(basis.projection_error(btf, [basis.k])[0])
    result = {
        "file": str(args.file),
        "basis": str(args.basis),
        "size": basis.k,
        "channel": basis.channel,
        "relative_error": error,
    }
    if args.output:
        # the per-material truncated SVD of the projection, without touching B again
        io.write(args.output, basis.project_model(btf, rank=args.rank, name=basis.meta.get("name", str(args.basis))))
        result["model"] = str(args.output)
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        print(f"{args.file}: relative projection error {error:.6g} on {basis.k} vectors of {args.basis}")
        if args.output:
            print(f"wrote {args.output}")
    return 0


def _cmd_basis_transfer(args) -> int:
    from .. import io
    from ..render import transfer_basis

    check_output(args.output, what="a basis", suffixes=(".npz", ".zarr"), force=args.force, inputs=[args.basis])
    basis = read_basis(args.basis)
    target = io.read_sampling(args.to)
    moved = transfer_basis(basis, target, method=args.method)
    io.write(args.output, moved)
    result = {
        "basis": str(args.basis),
        "to": str(args.to),
        "output": str(args.output),
        "method": args.method,
        "angle_pairs": target.n,
        "size": moved.k,
        "prior": "coefficient_mean" in moved.meta,
    }
    if args.json:
        print(json.dumps(result, indent=1))
    elif not args.quiet:
        prior = "with its training prior" if result["prior"] else "no training prior (none in the basis)"
        print(
            f"wrote {args.output}: {moved.k} vectors of {args.basis} at the {target.n} angle pairs of {args.to} "
            f"({args.method}), {prior}"
        )
    return 0


def _cmd_search(args) -> int:
    from ..similarity import AbrdfIndex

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
    result = {
        "query": str(args.query),
        "texel": [x, y],
        "dims": index.dims,
        "database_texels": index.size,
        "neighbours": hits,
    }
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        for hit in hits:
            print(f"{hit['material']:>20} texel {hit['texel']:>7}  distance {hit['distance']:.5g}")
    return 0


def _cmd_classify(args) -> int:
    from ..similarity import classify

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


def _two_floats(text: str) -> tuple[float, float]:
    """An argparse type: ``A,B``, two numbers >= 0."""
    import argparse

    try:
        a, b = (float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not two numbers A,B") from None
    if not (a >= 0 and b >= 0):
        raise argparse.ArgumentTypeError(f"{text!r}: both numbers must be >= 0")
    return a, b


def register(sub) -> None:
    """Add this module's verbs to the ``linbtf`` sub-parsers."""
    b = sub.add_parser("basis", help="common bases: train one, project a BTF onto one, bring one to other directions")
    bsub = b.add_subparsers(dest="basis_verb", metavar="ACTION", required=True)
    bt = bsub.add_parser("train", help="train a class or global basis from BTF files or Zarr stores")
    bt.add_argument("files", nargs="+", help="training BTFs (Zarr stores are trained out of core)")
    bt.add_argument("--basis-size", type=positive_int, help="basis vectors (required)")
    renamed_option(bt, "--size", "--basis-size", type=positive_int)
    bt.add_argument("--rank", type=positive_int, default=512, help="per-material fit rank (capped by the data)")
    bt.add_argument("--channel", default="logY", help="channel the basis spans")
    bt.add_argument(
        "--color-model",
        choices=("ubo2014", "yuv", "rgb"),
        help="colour model of the fits (default: "
        "the one the channel belongs to: logY -> ubo2014, Y -> yuv, R/G/B -> rgb)",
    )
    bt.add_argument(
        "--method",
        default="merge",
        choices=("merge", "gram"),
        help="merge rank-r fits in a tree (default) or the exact sum of Gram matrices",
    )
    bt.add_argument(
        "--svd-method",
        default="auto",
        choices=("auto", "randomized", "gram", "one-pass"),
        help="stores, merge: the out-of-core method of each material's fit (one-pass reads each store once: "
        "for slow disks and object stores; default auto)",
    )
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

    bpl = bsub.add_parser(
        "plan", help="the time of a database's fits and global basis on N machines, from measured rates"
    )
    bpl.add_argument("--materials", type=positive_int, default=84, help="materials (default: UBO2014's 84)")
    bpl.add_argument("--rows", type=positive_int, default=22801, help="angle pairs n per material")
    bpl.add_argument("--columns", type=positive_int, default=160000, help="texels m per material")
    bpl.add_argument("--channels", type=positive_int, default=3, help="channels fitted per material")
    bpl.add_argument("--rank", type=positive_int, default=512, help="per-material fit rank")
    bpl.add_argument("--basis-size", type=positive_int, default=2048, help="global basis vectors")
    bpl.add_argument("--machines", default="1,4,16,64", help="numbers of machines, comma-separated")
    bpl.add_argument("--workers-per-machine", type=positive_int, default=1, help="workers sharing a machine")
    bpl.add_argument("--memory", help="memory budget per worker (default: half of what is available here)")
    bpl.add_argument("--disk-rate", help="read rate of one machine's store, bytes/s, e.g. 750M (required)")
    bpl.add_argument(
        "--read-efficiency", type=positive_float, default=1.0, help="achieved share of the disk rate (measured: 0.48)"
    )
    bpl.add_argument("--network-rate", help="bytes/s of a machine's link to a shared store (default: local stores)")
    bpl.add_argument("--store-rate", help="bytes/s the shared store serves to all machines (default: unlimited)")
    bpl.add_argument(
        "--method",
        choices=("auto", "randomized", "one-pass"),
        default="auto",
        help="per-material fits (auto: the faster at these rates)",
    )
    bpl.add_argument("--gemm-rate", type=positive_float, help="float32 flop/s of one machine (default: measured here)")
    bpl.add_argument(
        "--update-seconds",
        type=_two_floats,
        help="one-pass update of 256 columns: FIXED,PER_ROW seconds (default: measured here, at --rank)",
    )
    bpl.add_argument("--json", action="store_true", help="print the rates and plans as JSON")
    bpl.add_argument("-q", "--quiet", action="store_true", help="accepted for scripts; plan shows no progress")
    bpl.set_defaults(func=_cmd_basis_plan)

    bp = bsub.add_parser("project", help="code a BTF over a basis; print the relative projection error")
    bp.add_argument("file", help="the BTF to project")
    bp.add_argument("--basis", required=True, help="the basis file")
    bp.add_argument("--basis-size", type=positive_int, help="use the basis' first BASIS_SIZE vectors (default: all)")
    renamed_option(bp, "--size", "--basis-size", type=positive_int)
    bp.add_argument(
        "--rank", type=positive_int, help="with -o: rank of the re-factorised model (default: the basis size)"
    )
    bp.add_argument(
        "-o", "--output", help="write the projection's own truncated SVD, a model: .npz, .zarr or .btf (default: none)"
    )
    bp.add_argument("--json", action="store_true", help="print the result as JSON")
    bp.add_argument("-q", "--quiet", action="store_true", help="accepted for scripts; project shows no progress")
    add_force(bp)
    add_encoding_option(bp, "file")
    bp.set_defaults(func=_cmd_basis_project)

    btr = bsub.add_parser(
        "transfer", help="bring a basis to another capture's (light, view) directions (linbtf.render.transfer_basis)"
    )
    btr.add_argument("basis", help="the basis file")
    btr.add_argument(
        "--to", required=True, help="any file linbtf reads whose directions the basis is brought to (BTF, model, ...)"
    )
    btr.add_argument(
        "--method",
        choices=("interpolate", "smooth", "nearest"),
        default="interpolate",
        help="how each vector is evaluated between and beyond the basis' directions (default: interpolate, "
        "barycentric; smooth: the continuous angular model, which extrapolates beyond the hull)",
    )
    btr.add_argument("-o", "--output", required=True, help="the transferred basis: .npz or .zarr")
    btr.add_argument("--json", action="store_true", help="print the result as JSON")
    btr.add_argument("-q", "--quiet", action="store_true", help="no report line")
    add_force(btr)
    btr.set_defaults(func=_cmd_basis_transfer)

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
