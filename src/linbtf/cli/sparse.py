"""Verbs of sparse acquisition: ``sparse plan``, ``sparse reconstruct`` and ``experiment sparse``."""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import LinbtfError
from ._common import read_basis, read_btf


def _cmd_plan(args) -> int:
    from ..acquisition import sparse as sp

    basis = read_basis(args.basis)
    if args.size:
        basis = basis.truncate(args.size)
    p = sp.plan_acquisition(basis, args.budget, args.method, args.seed, groups=args.groups, candidates=args.candidates,
                sweeps=args.sweeps, progress=not args.quiet)
    summary = {"budget": p.budget, "n": p.sampling.n, "fraction": p.fraction, "k": p.k, "kappa": p.kappa,
               "noise_gain": p.noise_gain, "method": p.method, "groups": p.groups}
    if args.output:
        p.save(args.output)
        summary["plan"] = str(args.output)
        print(json.dumps(summary))
    else:
        print(json.dumps(p.to_dict(), indent=1))
    return 0


def _cmd_reconstruct(args) -> int:
    from .. import io
    from ..acquisition import sparse as sp

    plan = sp.Plan.load(args.plan)
    bases = {}
    for f in args.basis:
        b = read_basis(f)
        if b.channel in bases:
            raise LinbtfError(f"two bases for channel {b.channel!r} ({f})")
        bases[b.channel] = b
    for ch, b in bases.items():
        if b.sampling != plan.sampling:
            raise LinbtfError(f"the basis of channel {ch!r} ({b.sampling.name!r}, {b.sampling.n} pairs) was not "
                              f"made for the plan's sampling ({plan.sampling.name!r}, {plan.sampling.n} pairs)")
    if args.method == "pinv":
        # the plain solve with the basis size the plan was made for (its kappa is the plan's)
        bases = {ch: b.truncate(min(b.k, plan.k)) for ch, b in bases.items()}
    measured = read_btf(args.measured)
    if measured.n == plan.sampling.n:
        # a whole BTF given (e.g. to simulate the acquisition): keep the planned rows only
        measured = measured.subset(plan.rows)
    options = {}
    if args.method == "tikhonov":
        options["lam"] = float(args.lam) if args.lam not in ("gcv", "lcurve") else args.lam
    if args.method == "naive":
        data = sp.nearest_fill(plan.sampling, plan.rows, measured.data)
        from ..btf import Btf

        out = Btf(data, plan.sampling, measured.shape, channels=measured.channels,
                  color_model=measured.color_model, name=f"{measured.name}[sparse-naive]", meta=dict(measured.meta))
    else:
        out = sp.reconstruct_btf(bases, plan.rows, measured, args.method, **options)
    io.write(args.output, out)
    print(json.dumps({"output": str(args.output), "method": args.method, "measured": plan.budget,
                      "n": plan.sampling.n, "channels": list(out.channels)}))
    return 0


def _cmd_experiment(args) -> int:
    from ..experiments import sparse

    psm = None if args.no_psm else (args.psm or "auto")
    rti = None if args.no_rti else (args.rti or "auto")
    res = sparse.run(args.out, train_per_kind=args.train_per_kind, size=args.size, sampling=args.sampling,
                     basis_size=args.basis_size, candidates=args.candidates, clusters=args.clusters,
                     patch_q=args.patch_q, psm=psm, rti=rti, seed=args.seed, progress=not args.quiet,
                     **({"kinds": tuple(args.kinds)} if args.kinds else {}))
    f = res["at_figure_fraction"]
    for kind, errs in f["relative_error"].items():
        print(f"{kind:>9} at {f['fraction']:.0%}: " + ", ".join(
            f"{m} {v:.4g}" if v is not None else f"{m} -" for m, v in errs.items()))
    print(f"report: {Path(args.out).resolve() / 'report.html'} ({res['seconds']:.0f} s)")
    return 0


def register(sub) -> None:
    """Add ``linbtf sparse plan|reconstruct``."""
    from ..acquisition.sparse import SELECT_METHODS

    s = sub.add_parser("sparse", help="sparse acquisition: plan which images to measure, reconstruct the rest")
    verbs = s.add_subparsers(dest="sparse_verb", metavar="ACTION", required=True)

    p = verbs.add_parser("plan", help="choose the angle pairs to measure for a basis (JSON plan)")
    p.add_argument("--basis", required=True, help="a basis file (linbtf basis ... -o B.npz)")
    p.add_argument("--budget", type=int, required=True, help="images to measure")
    p.add_argument("--method", default="greedy", choices=SELECT_METHODS)
    p.add_argument("--groups", choices=("view", "light"), help="select whole camera positions or whole lights")
    p.add_argument("--size", type=int, help="use the leading SIZE basis vectors")
    p.add_argument("--candidates", type=int, help="random candidates scored per step (default: all for greedy)")
    p.add_argument("--sweeps", type=int, default=2, help="swap rounds of the nielsen method")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("-o", "--output", help="write the plan here (default: print it)")
    p.add_argument("-q", "--quiet", action="store_true")
    p.set_defaults(func=_cmd_plan)

    r = verbs.add_parser("reconstruct", help="the whole BTF from the planned images")
    r.add_argument("--plan", required=True)
    r.add_argument("--basis", nargs="+", required=True, help="one basis per channel (logY, U/Y, V/Y)")
    r.add_argument("--measured", required=True,
                   help="a BTF of the planned images (or a whole BTF, whose planned rows are kept)")
    # apparent BTFs (patch models) need training materials: Python API only (train_patches, reconstruct_patches)
    r.add_argument("--method", default="map", choices=("pinv", "tikhonov", "map", "naive"))
    r.add_argument("--lam", default="gcv", help="tikhonov: a number, gcv or lcurve")
    r.add_argument("-o", "--output", required=True)
    r.set_defaults(func=_cmd_reconstruct)


def register_experiments(experiments) -> None:
    """Add ``linbtf experiment sparse``."""
    from ..sampling import PRESETS

    e = experiments.add_parser("sparse", help="sparse acquisition: error against the fraction of images measured")
    e.add_argument("--out", default="experiment-sparse")
    e.add_argument("--kinds", nargs="+", help="synthetic kinds (default: wood leather fabric specular relief)")
    e.add_argument("--train-per-kind", type=int, default=3)
    e.add_argument("--size", type=int, default=24)
    e.add_argument("--sampling", default="ubo2003", choices=sorted(PRESETS))
    e.add_argument("--basis-size", type=int, default=256)
    e.add_argument("--candidates", type=int, default=128)
    e.add_argument("--clusters", type=int, default=4)
    e.add_argument("--patch-q", type=int, default=128)
    e.add_argument("--psm", help="the psm folder (default: ../shared/data/psm if present)")
    e.add_argument("--no-psm", action="store_true", help="skip the real photographs")
    e.add_argument("--rti", help="an RTI .lp folder (default: shared/data/rti-lion if present)")
    e.add_argument("--no-rti", action="store_true", help="skip the RTI capture")
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("-q", "--quiet", action="store_true")
    e.set_defaults(func=_cmd_experiment)
