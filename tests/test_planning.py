"""The database plan (linbtf.scale.planning): reads against a real fit, the method that binds, the network."""

import json

import numpy as np
import pytest

import linbtf
from linbtf.cli import main
from linbtf.errors import ArgumentError
from linbtf.io import store
from linbtf.scale import outofcore
from linbtf.scale.planning import estimate, measure_rates

#: A machine like the measured one (rates of docs/guide/scale.md), the one-pass update per 256 columns.
MACHINE = dict(disk_rate=750e6, gemm_rate=42e9, worker_memory=8 * 2**30, update_seconds=(0.36, 3.2e-4))


def test_one_pass_plan_reads_what_a_one_pass_fit_reads(small_sampling, tmp_path):
    rng = np.random.default_rng(3)
    B = rng.standard_normal((1, small_sampling.n, 40 * 32)).astype(np.float32)
    btf = linbtf.Btf(B, sampling=small_sampling, shape=(40, 32), channels=("logY",), color_model="custom")
    p = store.write_store(tmp_path / "p.zarr", btf)
    res = outofcore.svd(p, 16, method="one-pass", memory="64M", progress=False)
    est = estimate(machines=1, n=btf.n, m=btf.m, materials=1, channels=1, rank=16, method="one-pass", **MACHINE)
    assert est.passes == res.info.passes == 1
    assert est.bytes_read_total == est.bytes_per_pass == res.info.bytes_read
    assert est.network_bytes == 0  # one machine, a local store


def test_auto_is_the_faster_method_at_the_given_rates():
    fast = estimate(machines=4, method="auto", **MACHINE)
    runs = {m: estimate(machines=4, method=m, **MACHINE) for m in ("randomized", "one-pass")}
    assert fast.method == min(runs, key=lambda m: runs[m].fit_seconds_per_material)
    assert runs["randomized"].passes == 6 and runs["one-pass"].passes == 1
    # Reads that bind: a shared store serving 10 MB/s to each machine makes the six reads the cost
    # (146 min a fit), and the one-pass fit (one read, 80 min of updates) the faster; the reads cross
    # the network.
    slow = estimate(machines=4, method="auto", network_rate=10e6, **MACHINE)
    assert estimate(machines=4, method="randomized", network_rate=10e6, **MACHINE).bound == "read"
    assert slow.method == "one-pass"
    assert slow.network_bytes >= slow.bytes_read_total == slow.fits * 4 * 22801 * 160000
    # The negative control: with the local disk, the same database is compute-bound and stays randomized.
    assert fast.method == "randomized" and fast.bound == "compute"


def test_a_shared_store_divides_its_rate_over_the_machines():
    one = estimate(machines=1, method="randomized", store_rate=1e9, **MACHINE)
    many = estimate(machines=10, method="randomized", store_rate=1e9, **MACHINE)
    assert one.read_rate == pytest.approx(min(MACHINE["disk_rate"], 1e9))
    assert many.read_rate == pytest.approx(1e8)
    assert many.bound == "read" and many.seconds_per_pass > one.seconds_per_pass


def test_refusals():
    with pytest.raises(ArgumentError, match="update"):
        estimate(machines=1, method="one-pass", **{**MACHINE, "update_seconds": None})
    with pytest.raises(ArgumentError, match="method"):
        estimate(machines=1, method="twice", **MACHINE)


def test_measured_rates_are_rates():
    r = measure_rates(n=2048, rank=16, rows=(256, 512), repeats=1)
    assert r.gemm_rate > 1e8 and r.rank == 16
    fixed, per_row = r.update_seconds
    assert fixed >= 0 and per_row >= 0 and fixed + per_row * 512 > 0


def test_cli_basis_plan(capsys):
    args = ["basis", "plan", "--disk-rate", "750M", "--gemm-rate", "42e9", "--update-seconds", "0.36,0.00032"]
    assert main([*args, "--machines", "1,4", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [p["machines"] for p in out["plans"]] == [1, 4] and out["rates"]["measured_here"] is False
    assert out["plans"][1]["total_seconds"] < out["plans"][0]["total_seconds"]
    assert main([*args[:-2], "--method", "randomized"]) == 0
    assert "84 materials x 3 channels" in capsys.readouterr().out
    assert main(["basis", "plan", "--gemm-rate", "42e9", "--method", "randomized"]) == 2
    err = capsys.readouterr().err
    assert "--disk-rate is required" in err and "Traceback" not in err
