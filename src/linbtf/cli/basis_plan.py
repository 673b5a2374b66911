"""``linbtf basis plan``: the time of a database's fits and global basis on N machines, from measured rates."""

from __future__ import annotations

import json

from ..errors import ArgumentError
from ._options import positive_float, positive_int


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


def register(bsub) -> None:
    """Add ``basis plan`` to the ``basis`` group."""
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
