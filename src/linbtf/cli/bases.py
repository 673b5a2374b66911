"""Verbs on common bases and coefficient space: ``basis``, ``search``, ``classify``; the experiments on
bases (``experiment bases``, ``experiment open-questions``, ``experiment patches``) are registered from
:mod:`.bases_experiments`."""

from __future__ import annotations

import json

from ..errors import ArgumentError
from ._common import BTF_SUFFIXES, check_output, read_basis, read_btf
from ._options import add_encoding_option, add_force, positive_int, renamed_option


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
    from .basis_plan import register as register_plan

    register_plan(bsub)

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
