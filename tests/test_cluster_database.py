"""A global basis over a database of stores on a LocalCluster: the same numbers as in one process.

The per-material fits run as a map over two worker processes and the merge as a tree of tasks
(:func:`linbtf.basis.merge` with ``submit=``); the basis must equal the one-process basis element
by element to float32 rounding, and a different seed (the negative control) must not.
"""

import concurrent.futures
import json

import numpy as np
import pytest

import linbtf
from linbtf.basis import merge
from linbtf.cli import main
from linbtf.errors import ArgumentError
from linbtf.io import store
from linbtf.scale.database import train_basis

EPS32 = np.finfo(np.float32).eps
#: Basis vectors, per-material rank, tree width: 5 materials x 16 columns > 2 x 16, so the tree has
#: inner nodes (truncated to 16 columns) below its root.
K, RANK, WIDTH = 10, 16, 16


def _material(sampling, shape, i):
    """Low rank plus a noise floor; material i's spectrum is 100 * 0.7^(j + i / 5), so that the stacked
    spectrum of the database has relative gaps of about 7 % (its singular vectors are well determined)."""
    rng = np.random.default_rng(100 + i)
    n, m = sampling.n, shape[0] * shape[1]
    r = 30
    U = np.linalg.qr(rng.standard_normal((n, r)))[0]
    V = np.linalg.qr(rng.standard_normal((m, r)))[0]
    s = 100 * 0.7 ** (np.arange(r) + i / 5)
    B = (U * s) @ V.T + 1e-3 * rng.standard_normal((n, m))
    return linbtf.Btf(
        B[None].astype(np.float32),
        sampling=sampling,
        shape=shape,
        channels=("logY",),
        color_model="custom",
        name=f"m{i}",
    )


@pytest.fixture(scope="module")
def database(small_sampling, tmp_path_factory):
    folder = tmp_path_factory.mktemp("database")
    return [store.write_store(folder / f"m{i}.zarr", _material(small_sampling, (16, 32), i)) for i in range(5)]


@pytest.fixture(scope="module")
def client():
    pytest.importorskip("distributed", reason="the optional extra 'dask' (pip install 'linbtf[dask]')")
    from linbtf.scale.distributed import cluster

    with cluster(workers=2, memory_limit="2GiB") as c:
        yield c


def _difference(a, b) -> tuple[float, float]:
    """Largest differences of two bases: S relative, U element by element (both in svd_flip's signs)."""
    return float(np.max(np.abs(a.S - b.S) / b.S)), float(np.max(np.abs(a.U - b.U)))


#: Float32 rounding through a fit and a merge of vectors with relative gaps of 7 %: each vector is
#: determined to about eps / gap (14 ulps); the workers' one-thread BLAS and this process' two threads
#: round differently (measured: 1.2e-6, 10 ulps), so 100 ulps leave a margin.
TOL = 100 * EPS32


@pytest.mark.parametrize("svd_method", ["randomized", "one-pass"])
def test_cluster_basis_equals_the_one_process_basis(database, client, svd_method):
    opts = dict(rank=RANK, width=WIDTH, method="merge", svd_method=svd_method, memory="100M", rng=3)
    local = train_basis(database, K, progress=False, **opts)
    dist = train_basis(database, K, client=client, **opts)
    dS, dU = _difference(dist, local)
    assert dS <= TOL and dU <= TOL, (dS, dU)
    assert dist.meta == local.meta and dist.materials == local.materials == [f"m{i}" for i in range(5)]
    # Negative control: a tree whose inner nodes keep 4 columns more (the same data, fits and seed) is
    # another basis, told apart by the comparison above (measured: 2.5e-3, 200x TOL).
    other = train_basis(database, K, client=client, **dict(opts, width=WIDTH + 4))
    assert max(_difference(other, local)) > 10 * TOL


def test_merge_through_submit_is_the_local_tree(rng):
    """merge(submit=) runs the tree of the local merge, node for node: the same numbers bit for bit,
    one task per inner node and the root."""
    parts = [(rng.standard_normal((120, r)) * 0.8 ** np.arange(r)).astype(np.float32) for r in (12, 9, 12, 15, 7)]
    calls = []
    with concurrent.futures.ThreadPoolExecutor(2) as pool:

        def submit(fn, *args):
            calls.append(fn.__name__)
            return pool.submit(lambda: fn(*(a.result() if hasattr(a, "result") else a for a in args)))

        futs = [pool.submit(lambda p=p: p) for p in parts]
        U, S = merge(futs, 8, width=10, rng=5, submit=submit, rows=120, columns=[p.shape[1] for p in parts])
    U0, S0 = merge(parts, 8, width=10, rng=5)
    np.testing.assert_array_equal(U, U0)
    np.testing.assert_array_equal(S, S0)
    # 55 columns > 2 x 10: level 1 merges 3 groups (30 columns), then the root
    assert calls == ["_merge_node"] * 3 + ["_merge_root"]
    with pytest.raises(ArgumentError, match="integer seed"):
        merge(futs, 8, width=10, rng=np.random.default_rng(0), submit=submit, rows=120, columns=[12, 9, 12, 15, 7])


def test_cli_basis_train_on_workers_with_one_pass_fits(database, tmp_path, capsys):
    pytest.importorskip("distributed", reason="the optional extra 'dask' (pip install 'linbtf[dask]')")
    args = ["basis", "train", *map(str, database), "--basis-size", str(K), "--rank", str(RANK), "--memory", "100M"]
    args += ["--svd-method", "one-pass", "--json", "-q"]
    assert main([*args, "-o", str(tmp_path / "local.npz")]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["svd_method"] == "one-pass" and info["size"] == K
    assert main([*args, "--workers", "2", "-o", str(tmp_path / "dist.npz")]) == 0
    capsys.readouterr()
    local, dist = (linbtf.io.read(tmp_path / f) for f in ("local.npz", "dist.npz"))
    assert max(_difference(dist, local)) <= TOL
    # Bad input: one line, exit code 2.
    with pytest.raises(SystemExit) as exit_:
        main([*args[:-4], "--svd-method", "two-pass", "-o", str(tmp_path / "x.npz")])
    assert exit_.value.code == 2
    assert "invalid choice: 'two-pass'" in capsys.readouterr().err
