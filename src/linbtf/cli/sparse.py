"""Verbs of sparse acquisition: ``sparse plan``, ``sparse reconstruct`` and ``experiment sparse``.

Each verb parses, calls one library function and prints: a few human lines
by default, one JSON object with ``--json``. An option that does not apply to
the chosen method is refused rather than ignored.
"""

from __future__ import annotations

import argparse

from ..errors import ArgumentError, RankError
from ._common import BTF_SUFFIXES, check_output, emit, fmt_value, read_basis, read_btf
from ._options import add_encoding_option, add_force, non_negative_int, positive_int


def _lam(text: str):
    """Tikhonov's lambda as typed: a number >= 0, ``gcv`` or ``lcurve``."""
    if text in ("gcv", "lcurve"):
        return text
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is neither a number nor gcv / lcurve") from None
    if not value >= 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number >= 0")
    return value


def _pinv_size(text: str):
    return text if text == "risk" else positive_int(text)


def _cmd_plan(args) -> int:
    from ..acquisition import sparse as sp

    if args.sweeps is not None and args.method != "nielsen":
        raise ArgumentError("--sweeps applies to --method nielsen only (the greedy method makes no swaps)")
    check_output(args.output, what="a plan", suffixes=(".json",), force=args.force, inputs=[args.basis])
    basis = read_basis(args.basis)
    if args.basis_size:
        if args.basis_size > basis.k:
            raise RankError(f"--basis-size {args.basis_size} exceeds the basis' {basis.k} vectors")
        basis = basis.truncate(args.basis_size)
    options = {
        "groups": args.groups,
        "candidates": args.candidates,
        "progress": args.progress,
        **({} if args.sweeps is None else {"sweeps": args.sweeps}),
    }
    p = sp.plan_acquisition(basis, args.budget, method=args.method, rng=args.seed, **options)
    p.save(args.output, embed_sampling=False)
    summary = {**p.summary(), "plan": str(args.output), "basis_file": str(args.basis)}
    note = f" (the first {p.k} of the basis' {basis.k} vectors: fewer images than vectors)" if p.k < basis.k else ""
    emit(
        summary,
        args.json,
        [
            f"wrote {args.output}",
            f"images: {p.chosen} of {p.sampling.n} ({p.fraction:.1%}); budget {p.budget}"
            + (f", groups by {p.groups}" if p.groups else ""),
            f"basis: {p.k} vectors{note}",
            f"kappa(M U): {fmt_value(summary['kappa'])}, noise gain: {fmt_value(summary['noise_gain'])}",
            f"sampling: {p.sampling.name!r}, by reference (load the plan with this basis)",
        ],
    )
    return 0


def _cmd_reconstruct(args) -> int:
    from .. import io
    from ..acquisition import sparse as sp
    from ..workflows.sparse import bases_by_channel, errors_against_reference, reconstruct_from_plan

    if args.lam is not None and args.method != "tikhonov":
        raise ArgumentError(f"--lam applies to --method tikhonov only, not {args.method}")
    if args.basis_size is not None and args.method != "pinv":
        raise ArgumentError(f"--basis-size applies to --method pinv only, not {args.method}")
    check_output(
        args.output,
        what="the reconstructed BTF",
        suffixes=BTF_SUFFIXES,
        force=args.force,
        inputs=[args.plan, args.measured, *args.basis],
    )
    bases = bases_by_channel([read_basis(f) for f in args.basis], labels=args.basis)
    plan = sp.Plan.load(args.plan, sampling=next(iter(bases.values())).sampling)
    res = reconstruct_from_plan(
        plan, bases, read_btf(args.measured), method=args.method, lam=args.lam, k=args.basis_size
    )
    io.write(args.output, out := res.btf)
    summary = {
        "output": str(args.output),
        "method": args.method,
        "measured": plan.chosen,
        "n": plan.sampling.n,
        "channels": list(out.channels),
    }
    lines = [
        f"wrote {args.output}: {plan.sampling.n} images from {plan.chosen} measured ({args.method}), "
        f"channels {', '.join(out.channels)}"
    ]
    if res.reference is not None:
        errs, comparison = errors_against_reference(res.reference, out)
        summary.update(relative_error=errs, comparison=comparison.to_dict(arrays=False))
        lines.append(
            "relative error against the whole BTF given: " + ", ".join(f"{ch} {v:.4g}" for ch, v in errs.items())
        )
        lines.extend(comparison.lines())
    emit(summary, args.json, lines)
    return 0


def register(sub) -> None:
    """Add ``linbtf sparse plan|reconstruct``."""
    from ..acquisition.sparse.baselines import BASELINES
    from ..acquisition.sparse.selection import SELECT_METHODS

    s = sub.add_parser("sparse", help="sparse acquisition: plan which images to measure, reconstruct the rest")
    verbs = s.add_subparsers(dest="sparse_verb", metavar="ACTION", required=True)

    p = verbs.add_parser("plan", help="choose the angle pairs to measure for a basis (a JSON plan file)")
    p.add_argument("--basis", required=True, help="a basis file (linbtf basis ... -o B.npz)")
    p.add_argument("--budget", type=positive_int, required=True, help="images to measure")
    p.add_argument(
        "--method",
        default="greedy",
        choices=SELECT_METHODS,
        help="greedy: add the pair that keeps kappa(M U) lowest, one at a time (Matusik et al. 2003); "
        "nielsen: Nielsen et al. 2015, with --sweeps swap rounds",
    )
    p.add_argument("--groups", choices=("view", "light"), help="select whole camera positions or whole lights")
    p.add_argument(
        "--basis-size",
        type=positive_int,
        help="use the basis' first BASIS_SIZE vectors (default: all, or the first BUDGET when fewer)",
    )
    p.add_argument(
        "--candidates",
        type=positive_int,
        help="random candidates scored per step (default: all for greedy, max(64, 2k) for nielsen)",
    )
    p.add_argument("--sweeps", type=positive_int, help="swap rounds of the nielsen method (default 2)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="random seed")
    p.add_argument(
        "-o",
        "--output",
        default="plan.json",
        help="the plan file, .json (its sampling by reference: the basis' sampling)",
    )
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    add_force(p)
    p.set_defaults(func=_cmd_plan)

    r = verbs.add_parser("reconstruct", help="the whole BTF from the planned images")
    r.add_argument("--plan", required=True, help="the plan file of 'linbtf sparse plan' (required)")
    r.add_argument("--basis", nargs="+", required=True, help="one basis per channel (logY, U/Y, V/Y)")
    r.add_argument(
        "--measured",
        required=True,
        help="a BTF of the planned images (or a whole BTF, whose planned rows are kept and which "
        "the result is compared with)",
    )
    # apparent BTFs (patch models) need training materials: Python API only (train_patches, reconstruct_patches)
    r.add_argument(
        "--method",
        default="map",
        choices=("pinv", "tikhonov", "map") + tuple(BASELINES),
        help="a basis method, or a baseline without one (naive: nearest measured image; ptm, hsh2, "
        "hsh3: one-view fits of the light direction)",
    )
    r.add_argument("--lam", type=_lam, help="tikhonov: lambda, a number >= 0, gcv or lcurve (default gcv)")
    r.add_argument(
        "--basis-size", type=_pinv_size, help="pinv: leading vectors used, a number or 'risk' (default: the plan's)"
    )
    r.add_argument("-o", "--output", required=True, help="the reconstructed BTF: .npz, .zarr or .btf (required)")
    r.add_argument("--json", action="store_true", help="print the summary as JSON")
    r.add_argument("-q", "--quiet", action="store_true", help="accepted for scripts; reconstruct shows no progress")
    add_force(r)
    add_encoding_option(r, "measured")
    r.set_defaults(func=_cmd_reconstruct)
