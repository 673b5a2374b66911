"""The planning model for the full UBO2014 database, from the rates benchmarks/scale.py measured.

    .venv/bin/python benchmarks/plan_ubo2014.py [--results benchmarks/results/scale.json]

Prints (and writes to benchmarks/results/plan_ubo2014.json) the predicted time
and memory of fitting all 84 materials x 3 channels at rank 512 and merging a
global basis of 2,048 vectors on N = 1, 4, 16, 64 machines like the one
measured, each with one worker using half its memory.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

HERE = Path(__file__).parent


def main():
    from linbtf.scale.planning import estimate
    from linbtf.scale.source import available_memory

    p = argparse.ArgumentParser()
    p.add_argument("--results", default=str(HERE / "results" / "scale.json"))
    p.add_argument("--machines", default="1,4,16,64")
    args = p.parse_args()
    res = json.loads(Path(args.results).read_text())
    a = res["out_of_core"]
    disk = res["disk"]["rate"]
    # GEMM rate of the passes: flops of the measured fit over its time in GEMMs.
    n, m, l = res["store"]["n"], res["store"]["m"], res["sketch"]
    gemm = a["passes"] * 2.0 * n * m * l / max(1e-9, a["seconds"] - a["read_seconds"])
    eff = min(1.0, a["throughput_vs_disk"])
    rows = []
    for N in map(int, args.machines.split(",")):
        e = estimate(machines=N, disk_rate=disk, gemm_rate=gemm, worker_memory=available_memory() // 2,
                     read_efficiency=eff)
        rows.append({"machines": N, **e.as_dict()})
        print(f"{N:>3} machines: fits {e.fit_seconds_total / 3600:8.1f} h, merge {e.merge_seconds / 3600:6.2f} h, "
              f"total {e.total_seconds / 3600:8.1f} h; per fit {e.fit_seconds_per_material / 60:.1f} min "
              f"({e.passes} passes, {e.bound}-bound, {e.seconds_per_pass:.0f} s each), blocks of "
              f"{e.block_columns} columns, scratch {e.scratch_bytes / 2**20:.0f} MiB")
    out = {"rates": {"disk_rate": disk, "gemm_rate": gemm, "read_efficiency": eff}, "rows": rows}
    (HERE / "results" / "plan_ubo2014.json").write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
