"""Out-of-core and distributed paths: exact references, resumption, bounded memory, refusals, a LocalCluster."""

import json
import tracemalloc

import numpy as np
import pytest

import linbtf
from linbtf.basis import projection_errors, train_gram
from linbtf.cli import main
from linbtf.errors import ArgumentError, ColorError, LinbtfError, NonFiniteError, RankError, ShapeError
from linbtf.io import store
from linbtf.linalg import relative_error, svd_flip, truncated_svd
from linbtf.scale import outofcore, source
from linbtf.scale.database import fit_store, train_basis
from linbtf.scale.outofcore import CheckpointMismatch, Interrupted

EPS32 = np.finfo(np.float32).eps
K = 12


def _low_rank_btf(sampling, shape, seed, channels=("logY",), decay=0.7):
    """A BTF-like matrix with a known, geometrically decaying spectrum plus a noise floor."""
    rng = np.random.default_rng(seed)
    n, m = sampling.n, shape[0] * shape[1]
    r = 40
    U = np.linalg.qr(rng.standard_normal((n, r)))[0]
    V = np.linalg.qr(rng.standard_normal((m, r)))[0]
    data = []
    for _ in channels:
        s = 100 * decay ** np.arange(r)
        data.append((U * s) @ V.T + 1e-3 * rng.standard_normal((n, m)))
    return linbtf.Btf(
        np.asarray(data, dtype=np.float32),
        sampling=sampling,
        shape=shape,
        channels=channels,
        color_model="custom",
        name=f"mat{seed}",
    )


@pytest.fixture(scope="module")
def db(small_sampling, tmp_path_factory):
    folder = tmp_path_factory.mktemp("stores")
    btfs = [_low_rank_btf(small_sampling, (24, 40), seed) for seed in range(3)]
    paths = [store.write_store(folder / f"{b.name}.zarr", b) for b in btfs]
    return btfs, paths


def _budget(n, m, k, method, width):
    """A budget that allows blocks of about ``width`` columns: many blocks, like a real out-of-core run.

    Uses the planner's own public sizes (this is a way to get small blocks, not a check of them: the
    budget is checked against traced memory in test_memory_stays_within_the_budget).
    """
    l = min(n, m, k + max(20, k // 5))
    return (
        outofcore.fixed_bytes(n, m, k, l, method)
        + outofcore.READER_BYTES
        + outofcore.bytes_per_column(n, l, method) * width
    )


def _exact(B, k):
    U, S, Vt = np.linalg.svd(B.astype(np.float64), full_matrices=False)
    return U[:, :k], S, Vt[:k]


@pytest.mark.parametrize("method", ["gram", "randomized"])
def test_out_of_core_svd_meets_eckart_young(db, method):
    btfs, paths = db
    B = btfs[0].matrix("logY")
    n, m = B.shape
    mem = _budget(n, m, K, method, 100)
    res = outofcore.svd(paths[0], K, method=method, memory=mem, progress=False)
    U, S, V = res
    info = res.info
    assert info.method == method and len(source.as_source(paths[0]).blocks(info.block_columns)) >= 5
    _, S_ex, _ = _exact(B, K)
    opt = np.sqrt(np.sum(S_ex[K:] ** 2))
    err = np.linalg.norm(B - (U * S) @ V.T)
    assert err <= 1.01 * opt
    tol = 50 * EPS32 * np.sqrt(m)
    assert np.abs(U.T @ U - np.eye(K)).max() < tol and np.abs(V.T @ V - np.eye(K)).max() < tol
    assert np.allclose(S, S_ex[:K], rtol=1e-4)
    assert info.norm2 == pytest.approx(float(np.sum(B.astype(np.float64) ** 2)), rel=1e-6)
    assert info.bytes_read == info.passes * 4 * n * m
    assert info.passes == (2 if method == "gram" else 2 * info.power_iters + 2)


def test_negative_control_without_power_iterations(db):
    """q = 0 on a slowly decaying spectrum misses the bound that q = auto meets: the test can fail."""
    btfs, paths = db
    B = btfs[0].matrix("logY")
    _, S_ex, _ = _exact(B, K)
    opt = np.sqrt(np.sum(S_ex[K:] ** 2))
    U, S, V = outofcore.svd(
        paths[0], K, method="randomized", oversample=0, power_iters=0, memory="200M", progress=False
    )
    assert np.linalg.norm(B - (U * S) @ V.T) > 1.01 * opt


def test_gram_matrix_is_exact(db):
    btfs, paths = db
    B = btfs[1].matrix("logY").astype(np.float64)
    G, norm2 = outofcore.gram_matrix(paths[1], memory=_budget(*B.shape, 1, "gram", 64), progress=False)
    assert np.allclose(G, B @ B.T, rtol=1e-10, atol=1e-10 * np.abs(G).max())
    assert norm2 == pytest.approx(float(np.sum(B**2)), rel=1e-12)


class _Counting:
    def __init__(self, src):
        self.src, self.reads = src, 0

    def __call__(self, a, b):
        self.reads += 1
        return self.src.read(a, b)


@pytest.mark.parametrize("method", ["gram", "randomized"])
def test_resumed_run_equals_uninterrupted_and_skips_finished_blocks(db, tmp_path, method):
    btfs, paths = db
    src = source.as_source(paths[2])
    mem = _budget(src.n, src.m, K, method, 96)
    counter = _Counting(src)
    counted = source.ColumnSource(counter, src.n, src.m, src.name, align=src.align, identity=src.identity)
    ref = outofcore.svd(counted, K, method=method, memory=mem, progress=False)
    reads_uninterrupted = counter.reads
    counter.reads = 0
    stops = 0
    while True:
        try:
            got = outofcore.svd(
                counted,
                K,
                method=method,
                memory=mem,
                progress=False,
                checkpoint=tmp_path / "ck",
                checkpoint_seconds=0,
                stop_after_blocks=4,
            )
            break
        except Interrupted:
            stops += 1
    assert stops >= 2
    for a, b in zip(ref[:3], got[:3]):
        assert np.array_equal(a, b)  # the same numbers, bit for bit
    # No finished block is read again: besides one prefetch per stop, the reads are the same.
    assert reads_uninterrupted <= counter.reads <= reads_uninterrupted + stops
    assert got.info.blocks_resumed > 0
    with pytest.raises(CheckpointMismatch, match="differs in k"):
        outofcore.svd(counted, K + 1, method=method, memory=mem, progress=False, checkpoint=tmp_path / "ck")


@pytest.mark.parametrize(
    "method, shape, factors",
    [
        ("randomized", (128, 192), "US"),
        ("randomized", (128, 192), "USV"),
        ("gram", (128, 192), "USV"),
        ("randomized", "tall", "USV"),
    ],
)
def test_memory_stays_within_the_budget(small_sampling, tmp_path, method, shape, factors):
    """A matrix 2x to 4x the budget: numpy's traced peak (an independent measure) stays within it."""
    if shape == "tall":  # 4,000 x 1,200: worked on as its transpose, long side in memory
        rng = np.random.default_rng(0)
        data = (rng.standard_normal((4000, 30)) @ rng.standard_normal((30, 1200))).astype(np.float32)
        p, data_bytes, mem = data, data.nbytes, data.nbytes // 2
    else:
        btf = _low_rank_btf(small_sampling, shape, 7)
        p = store.write_store(tmp_path / "m.zarr", btf)
        data_bytes = btf.data.nbytes
        mem = data_bytes // 4
        del btf
    tracemalloc.start()
    try:
        res = outofcore.svd(p, 8, method=method, memory=mem, factors=factors, progress=False)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    info = res.info
    assert peak <= mem < data_bytes, f"peak {peak} budget {mem}"
    assert info.blocks_done >= 2 * info.passes


def test_refusals_name_the_problem(db, tmp_path, small_sampling):
    btfs, paths = db
    with pytest.raises(ShapeError, match="needs at least"):
        outofcore.svd(paths[0], K, method="gram", memory="1M", progress=False)
    with pytest.raises(RankError, match=r"rank must be an integer in \[1, 361\]"):
        outofcore.svd(paths[0], 400, memory="100M", progress=False)
    bad = btfs[0].data.copy()
    bad[0, 5, 700] = np.nan
    B = bad[0]
    with pytest.raises(NonFiniteError, match="hold NaN or Inf"):
        outofcore.svd(B, K, method="randomized", memory="100M", progress=False)
    with pytest.raises(ArgumentError, match="short, wide"):
        outofcore.svd(B[:, :100], 5, method="gram", memory="100M", progress=False)
    with pytest.raises(ArgumentError, match="method must be one of auto, gram, randomized"):
        outofcore.svd(B, 5, method="exact", memory="100M", progress=False)
    with pytest.raises(LinbtfError, match="neither a linbtf Zarr store nor a .btf"):
        outofcore.svd(tmp_path, 5, progress=False)
    with pytest.raises(LinbtfError, match="cannot read 'lots'"):
        source.parse_bytes("lots")
    assert source.parse_bytes("1.5GiB") == 3 * 2**29 and source.parse_bytes("512M") == 2**29


def test_one_rank_rule_for_an_array_a_file_a_store_and_a_cluster(db, tmp_path, client):
    """The same refusal, type and message for every container and provider (an over-large rank is never
    clamped); the control: the largest allowed rank is accepted by the same calls' rule."""
    from linbtf.linalg.kernels import check_rank
    from linbtf.scale.distributed import svd as dsvd

    btfs, paths = db
    npz = linbtf.io.write(tmp_path / "a.npz", btfs[0])
    messages = []
    for k in (0, 362, 400):
        for call in (
            lambda: truncated_svd(btfs[0].matrix("logY"), k),
            lambda: linbtf.fit(linbtf.io.read(npz), k),
            lambda: fit_store(paths[0], k, memory="100M", progress=False),
            lambda: outofcore.svd(paths[0], k, memory="100M", progress=False),
            lambda: dsvd(client, paths[0], k, memory="100M"),
            lambda: fit_store(paths[0], k, memory="100M", client=client),
        ):
            with pytest.raises(RankError) as exc:
                call()
            messages.append(str(exc.value).split(" must be")[1])
    assert len(set(messages)) == 3 and all("[1, 361] = [1, min(n, m)] for a 361 x 960 matrix" in t for t in messages)
    assert check_rank(361, (361, 960)) == 361 and check_rank(1, (361, 960)) == 1


@pytest.mark.parametrize("method", ["gram", "randomized"])
def test_out_of_core_equals_in_memory_element_by_element(db, method):
    """Same rng, same factors: in memory and over column blocks, after svd_flip, to float32 rounding."""
    btfs, paths = db
    B = btfs[0].matrix("logY")
    ref = truncated_svd(B, K, method=method, rng=11)
    # A Generator is an rng too (linbtf.rng.as_generator): Generator(11) and 11 give the same sketch.
    got = outofcore.svd(
        paths[0],
        K,
        method=method,
        memory=_budget(*B.shape, K, method, 96),
        rng=np.random.default_rng(11),
        progress=False,
    )
    assert got.info.passes == ref.info.passes
    _assert_same_factors(got, ref)
    # One definition of the GEMM rate for every provider: the products with B, their flops counted
    # by the same closed form as in memory (2 n m columns each), their time a part of the block steps'.
    i = got.info
    assert i.gemm_flops == pytest.approx(ref.info.gemm_flops, rel=1e-12)
    assert 0 < i.gemm_seconds <= i.step_seconds <= sum(i.pass_seconds)


def test_tall_out_of_core_and_on_a_cluster_equal_in_memory(small_sampling, tmp_path, client):
    """A tall 361 x 192 store (column blocks of a matrix worked on as its transpose), one process and 2 workers."""
    from linbtf.scale.distributed import svd as dsvd

    btf = _low_rank_btf(small_sampling, (12, 16), 5)
    p = store.write_store(tmp_path / "tall.zarr", btf)
    B = btf.matrix("logY")
    ref = truncated_svd(B, K, method="randomized", rng=2)
    mem = _budget(361, 192, K, "randomized", 40)
    got = outofcore.svd(p, K, memory=mem, rng=2, progress=False)
    assert got.info.method == "randomized" and got.info.blocks_done > got.info.passes
    assert got.U.shape == (361, K) and got.V.shape == (192, K)
    _assert_same_factors(got, ref)
    dist = dsvd(client, p, K, memory=mem, rng=2)
    assert dist.info.method == "randomized" and dist.U.shape == (361, K) and dist.V.shape == (192, K)
    _assert_same_factors(dist, ref)


@pytest.mark.parametrize("tall", [False, True])
def test_half_iteration_equals_in_memory_out_of_core_and_on_a_cluster(db, small_sampling, tmp_path, client, tall):
    """power_iters = 1.5: five passes ending on B P (or B^T P for a tall store), the same factors everywhere."""
    from linbtf.scale.distributed import svd as dsvd

    if tall:
        btf = _low_rank_btf(small_sampling, (12, 16), 5)
        path = store.write_store(tmp_path / "tall.zarr", btf)
        B = btf.matrix("logY")
    else:
        path, B = db[1][0], db[0][0].matrix("logY")
    ref = truncated_svd(B, K, method="randomized", power_iters=1.5, rng=4)
    assert ref.info.passes == 5 and ref.info.power_iters == 1.5
    mem = _budget(*B.shape, K, "randomized", 40 if tall else 96)
    got = outofcore.svd(path, K, method="randomized", power_iters=1.5, memory=mem, rng=4, progress=False)
    assert got.info.passes == 5 and got.info.blocks_done > got.info.passes
    _assert_same_factors(got, ref)
    dist = dsvd(client, path, K, method="randomized", power_iters=1.5, memory=mem, rng=4)
    assert dist.info.passes == 5
    _assert_same_factors(dist, ref)
    # And it is a model between its whole neighbours (q = 1 and q = 2), measured against B itself.
    errs = [relative_error(B, *truncated_svd(B, K, method="randomized", power_iters=q, rng=4)) for q in (1, 2)]
    assert errs[1] * (1 - 1e-4) <= relative_error(B, *got) <= errs[0] * (1 + 1e-4)


def _assert_same_factors(got, ref):
    # Singular vectors with relative gaps >= 30 % (decay 0.7): determined to a few float32 ulps each.
    tol = 2e3 * EPS32
    np.testing.assert_allclose(got.S, ref.S, rtol=tol)
    np.testing.assert_allclose(got.U, ref.U, atol=tol)
    np.testing.assert_allclose(got.V, ref.V, atol=tol)
    U0, V0 = svd_flip(got.U.copy(), got.V.copy())
    np.testing.assert_array_equal(U0, got.U)  # already in the convention


def test_train_basis_out_of_core(db):
    btfs, paths = db
    exact = train_gram(btfs, 20, channel="logY", color_model="custom")
    got = train_basis(paths, 20, method="gram", memory="100M", progress=False)
    test = btfs[0].matrix("logY")
    e_ref = projection_errors(exact.U, test, [20])[0]
    assert projection_errors(got.U, test, [20])[0] == pytest.approx(e_ref, rel=1e-4)
    assert got.materials == [b.name for b in btfs] and got.meta["method"] == "gram"
    merged = train_basis(paths, 20, rank=40, method="merge", memory="100M", progress=False)
    # Rank-40 fits of rank-40-plus-noise data lose only the noise floor: the merge matches the exact basis.
    assert projection_errors(merged.U, test, [20])[0] == pytest.approx(e_ref, rel=1e-3)
    assert merged.meta["ranks"] == [40, 40, 40]


# -- a LocalCluster ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def client():
    pytest.importorskip("distributed", reason="the optional extra 'dask' (pip install 'linbtf[dask]')")
    from linbtf.scale.distributed import cluster

    with cluster(workers=2, memory_limit="2GiB") as c:
        yield c


@pytest.mark.parametrize("method", ["gram", "randomized"])
def test_distributed_equals_out_of_core(db, client, method):
    from linbtf.scale.distributed import svd as dsvd

    btfs, paths = db
    n, m = btfs[0].n, btfs[0].m
    mem = _budget(n, m, K, method, 200)
    ref = outofcore.svd(paths[0], K, method=method, memory=mem, progress=False)
    got = dsvd(client, paths[0], K, method=method, memory=mem)
    assert got.info.passes == ref.info.passes and got.info.block_columns == ref.info.block_columns
    _assert_same_factors(got, ref)
    mem_ref = truncated_svd(btfs[0].matrix("logY"), K, method=method)
    _assert_same_factors(got, mem_ref)  # and the in-memory engine


def test_distributed_database(db, client):
    btfs, paths = db
    local = train_basis(paths, 15, rank=30, method="merge", memory="100M", progress=False)
    dist = train_basis(paths, 15, rank=30, method="merge", memory="100M", client=client)
    test = btfs[2].matrix("logY")
    assert projection_errors(dist.U, test, [15])[0] == pytest.approx(
        projection_errors(local.U, test, [15])[0], rel=1e-4
    )
    g_local = train_basis(paths, 15, method="gram", memory="100M", progress=False)
    g_dist = train_basis(paths, 15, method="gram", memory="100M", client=client)
    assert np.allclose(g_dist.S, g_local.S, rtol=1e-9)
    model = fit_store(paths[1], 10, memory="100M", client=client)
    ref = fit_store(paths[1], 10, memory="100M", progress=False)
    assert np.allclose(model["logY"].S, ref["logY"].S, rtol=100 * EPS32)
    # The return shape of linbtf.fit: a model, what each channel's SVD did on it.
    assert isinstance(ref, linbtf.LinearModel) and set(ref.infos) == set(ref.channel_names)
    assert all(i.passes >= 2 and i.bytes_read > 0 for i in ref.infos.values())
    assert ref.meta["method"] == {ch: i.method for ch, i in ref.infos.items()}


@pytest.fixture(scope="module")
def rgb_store(small_sampling, tmp_path_factory):
    """A small RGB store (361 x 960, 3 channels) fitted in ubo2014: each fitted channel of a block is computed
    from every stored channel of it, so a read per channel reads the whole store each time."""
    rng = np.random.default_rng(11)
    n, shape = small_sampling.n, (24, 40)
    m = shape[0] * shape[1]
    U = np.linalg.qr(rng.standard_normal((n, 40)))[0]
    data = []
    for c in range(3):
        V = np.linalg.qr(rng.standard_normal((m, 40)))[0]
        data.append(np.exp(0.05 * (U * 30 * np.arange(1, 41) ** -0.9) @ V.T + 0.1 * c))  # positive, for log Y
    btf = linbtf.Btf(np.asarray(data, np.float32), sampling=small_sampling, shape=shape, color_model="rgb", name="rgb")
    return store.BtfStore(store.write_store(tmp_path_factory.mktemp("rgb") / "rgb.zarr", btf))


def _one_pass_budget(n, m, k, width, channels):
    """A budget for blocks of ``width`` columns of the one-pass fit of every channel (several blocks)."""
    l = min(n, m, k + max(20, k // 2))
    return channels * (
        outofcore.fixed_bytes(n, m, k, l, "one-pass")
        + outofcore.READER_BYTES
        + 12 * l * l * -(-m // width)
        + (outofcore.bytes_per_column(n, l, "one-pass") + 3 * 4 * n + 16 * n) * width
    )


def test_one_pass_on_a_cluster_reads_every_channel_from_one_read(rgb_store, client):
    """The cluster's one-pass fit of a store (scale.entry.fit_file with a client, as `linbtf fit --method
    one-pass --workers N` runs it) reads each chunk once for every channel and equals the one-process fit."""
    from linbtf.scale.channels import svd_channels
    from linbtf.scale.distributed import svd as dsvd
    from linbtf.scale.entry import fit_file

    st = rgb_store
    mem = _one_pass_budget(st.n, st.m, K, 256, 3)
    ref = svd_channels(st, K, color_model="ubo2014", memory=mem, progress=False)
    report = fit_file(st.path, K, method="one-pass", memory=mem, client=client)
    model, infos = report.model, report.model.infos
    assert list(infos) == ["logY", "U/Y", "V/Y"] == list(ref)
    assert all(i.method == "one-pass" and i.passes == 1 and i.read_shared_by == 3 for i in infos.values())
    assert infos["logY"].block_columns == ref["logY"].info.block_columns and st.m // infos["logY"].block_columns >= 3
    assert sum(i.bytes_read for i in infos.values()) == report.summary()["bytes_read"] <= 1.1 * st.nbytes
    for ch, r in ref.items():
        # The same updates on the same blocks (converted on a worker instead of here): a few float32 ulps.
        got = model[ch]
        np.testing.assert_allclose(got.S, r.S, rtol=8 * EPS32)
        assert np.abs(got.U - r.U).max() <= 8 * EPS32 * np.abs(r.U).max()
        assert np.abs(got.V - r.V).max() <= 8 * EPS32 * np.abs(r.V).max()
        assert infos[ch].error_estimate == pytest.approx(r.info.error_estimate, rel=1e-4)
    # Negative control: the channels fitted one after another on the cluster read the whole store for each.
    per_channel = [
        dsvd(client, st, K, method="one-pass", channel=ch, color_model="ubo2014", memory=mem // 3) for ch in ref
    ]
    assert sum(r.info.bytes_read for r in per_channel) == 3 * st.nbytes


def test_one_pass_on_a_cluster_refuses_nan_in_one_chunk(rgb_store, client, tmp_path):
    import shutil

    import zarr

    from linbtf.linalg.algorithms import one_pass_svds
    from linbtf.scale.channels import svd_channels
    from linbtf.scale.distributed import DaskPasses

    bad = shutil.copytree(rgb_store.path, tmp_path / "bad.zarr")
    zarr.open_array(str(bad / "data"), mode="r+")[1, 5, 600] = np.nan  # the third of four chunks
    mem = _one_pass_budget(rgb_store.n, rgb_store.m, K, 256, 3)
    with pytest.raises(NonFiniteError, match="a block of the store holds NaN or Inf"):  # checked on its worker
        fit_store(bad, K, method="one-pass", color_model=None, memory=mem, client=client)
    with pytest.raises(ColorError, match="non-finite"):  # converted on its worker: the transform refuses it first
        fit_store(bad, K, method="one-pass", color_model="ubo2014", memory=mem, client=client)
    # A dask array that no worker checks: refused at its block, as in one process.
    B = store.BtfStore(bad).dask().rechunk((3, rgb_store.n, 256))
    op = DaskPasses(client, B, outofcore.OutOfCoreInfo(method="one-pass"), transpose=False, channels=("R", "G", "B"))
    with pytest.raises(NonFiniteError, match="columns 512:768 hold NaN or Inf"):
        one_pass_svds(op, K)
    with pytest.raises(NonFiniteError, match=r"columns 512:\d+ hold NaN or Inf"):  # its own (wider) blocks
        svd_channels(bad, K, color_model=None, memory=mem, progress=False)


def test_cli_fit_on_a_store_local_and_on_workers(db, capsys):
    btfs, paths = db
    ck = paths[0].parent / "cli-ck"  # --checkpoint asks for the out-of-core path
    assert main(["fit", str(paths[0]), "--rank", "10", "--json", "--memory", "64M", "--checkpoint", str(ck), "-q"]) == 0
    local = json.loads(capsys.readouterr().out)
    assert local["out_of_core"] is True and local["passes"]["logY"] >= 2
    B = btfs[0].matrix("logY").astype(np.float64)
    S = np.linalg.svd(B, compute_uv=False)
    expected = np.sqrt(np.sum(S[10:] ** 2) / np.sum(S**2))
    assert local["relative_error"]["logY"] == pytest.approx(expected, rel=1e-3)
    pytest.importorskip("distributed", reason="the optional extra 'dask' (pip install 'linbtf[dask]')")
    assert main(["fit", str(paths[0]), "--rank", "10", "--json", "--memory", "64M", "--workers", "2"]) == 0
    dist = json.loads(capsys.readouterr().out)
    assert dist["relative_error"]["logY"] == pytest.approx(local["relative_error"]["logY"], rel=1e-4)


def test_cli_fit_chooses_by_size_not_by_container(wood_small, tmp_path, capsys):
    """Issue 12's repro: a small store is simply fitted, with the channels and errors of its .npz;
    the same store out of core (forced by --checkpoint) gives the same channels and errors."""
    npz = linbtf.io.write(tmp_path / "a.npz", wood_small)
    assert main(["convert", str(npz), str(tmp_path / "a.zarr")]) == 0
    capsys.readouterr()
    runs = {}
    for name, extra in [
        ("npz", [str(npz)]),
        ("zarr", [str(tmp_path / "a.zarr")]),
        ("zarr-ooc", [str(tmp_path / "a.zarr"), "--checkpoint", str(tmp_path / "ck")]),
    ]:
        assert main(["fit", *extra, "--rank", "6", "--json", "-q"]) == 0
        runs[name] = json.loads(capsys.readouterr().out)
    assert runs["npz"]["out_of_core"] is False and runs["zarr"]["out_of_core"] is False
    assert runs["zarr-ooc"]["out_of_core"] is True
    assert runs["zarr"]["relative_error"] == runs["npz"]["relative_error"]
    assert list(runs["zarr-ooc"]["relative_error"]) == ["logY", "U/Y", "V/Y"] == list(runs["npz"]["relative_error"])
    for ch, e in runs["npz"]["relative_error"].items():
        assert runs["zarr-ooc"]["relative_error"][ch] == pytest.approx(e, rel=1e-3)
    # an over-large rank: the same refusal for both containers, exit code 2
    assert main(["fit", str(npz), "--rank", "145", "-q"]) == 2
    assert main(["fit", str(tmp_path / "a.zarr"), "--rank", "145", "-q"]) == 2
    err = capsys.readouterr().err
    assert err.count("rank must be an integer in [1, 144]") == 2


def test_cli_fit_reads_a_btf_lazily_out_of_core(wood_small, tmp_path, capsys):
    """A .btf (DFMF) fitted out of core from its factors block by block, against the in-memory fit."""
    from linbtf.io.ubo import write_dfmf

    path = write_dfmf(tmp_path / "w.btf", linbtf.fit(wood_small, 20, method="exact"), dtype="single")
    runs = []
    for extra in ([], ["--checkpoint", str(tmp_path / "ck")]):
        assert main(["fit", str(path), "--rank", "5", "--json", "-q", *extra]) == 0
        runs.append(json.loads(capsys.readouterr().out))
    assert [r["out_of_core"] for r in runs] == [False, True]
    assert list(runs[1]["relative_error"]) == list(runs[0]["relative_error"]) == ["logY", "U/Y", "V/Y"]
    for ch, e in runs[0]["relative_error"].items():
        assert runs[1]["relative_error"][ch] == pytest.approx(e, rel=1e-3)


def test_cli_basis_train_from_stores(db, tmp_path, capsys):
    btfs, paths = db
    out_local, out_dist = tmp_path / "local.npz", tmp_path / "dist.zarr"
    assert (
        main(
            [
                "basis",
                "train",
                *map(str, paths),
                "--size",
                "15",
                "--rank",
                "30",
                "--memory",
                "100M",
                "-o",
                str(out_local),
                "-q",
            ]
        )
        == 0
    )
    assert (
        main(
            ["basis", "train", str(paths[0]), str(tmp_path / "local.npz"), "--size", "5", "-o", str(tmp_path / "x.npz")]
        )
        == 2
    )  # a mix of stores and files is refused
    local = linbtf.io.read(out_local)
    assert local.meta["out_of_core"] and local.materials == [b.name for b in btfs]
    pytest.importorskip("distributed", reason="the optional extra 'dask' (pip install 'linbtf[dask]')")
    assert (
        main(
            [
                "basis",
                "train",
                *map(str, paths),
                "--size",
                "15",
                "--rank",
                "30",
                "--memory",
                "100M",
                "--workers",
                "2",
                "-o",
                str(out_dist),
            ]
        )
        == 0
    )
    capsys.readouterr()
    dist = linbtf.io.read(out_dist)
    test = btfs[0].matrix("logY")
    assert projection_errors(dist.U, test, [15])[0] == pytest.approx(
        projection_errors(local.U, test, [15])[0], rel=1e-4
    )


def test_train_basis_resumes_after_a_stop(db, tmp_path, monkeypatch):
    """A training run stopped in the second material resumes there; the first is not fitted again."""
    btfs, paths = db
    ref = train_basis(paths, 10, rank=20, method="merge", memory="100M", progress=False)
    import linbtf.scale.database as database

    calls, stop = [], [True]
    real = outofcore.svd

    def stopping(*args, **kw):
        calls.append(str(args[0].path))
        if stop[0] and len(calls) == 2:
            kw["stop_after_blocks"] = 1
            kw["checkpoint_seconds"] = 0
        return real(*args, **kw)

    monkeypatch.setattr(database.outofcore, "svd", stopping)
    mem = _budget(btfs[0].n, btfs[0].m, 20, "randomized", 128)  # several blocks per pass
    opts = dict(
        rank=20, method="merge", svd_method="randomized", memory=mem, progress=False, checkpoint=tmp_path / "ck"
    )
    with pytest.raises(Interrupted):
        train_basis(paths, 10, **opts)
    calls.clear()
    stop[0] = False
    got = train_basis(paths, 10, **opts)
    assert calls == [str(paths[1]), str(paths[2])]  # material 0 came from the checkpoint
    test = btfs[0].matrix("logY")
    assert projection_errors(got.U, test, [10])[0] == pytest.approx(projection_errors(ref.U, test, [10])[0], rel=1e-4)


def test_planning_model_against_a_measured_run(small_sampling, tmp_path):
    """The database model's passes, bytes per pass and scratch size against what a real fit did."""
    from linbtf.scale.planning import estimate

    btf = _low_rank_btf(small_sampling, (40, 50), 3)
    p = store.write_store(tmp_path / "p.zarr", btf)
    n, m = btf.n, btf.m
    res = outofcore.svd(p, 16, method="randomized", power_iters=2, memory="64M", progress=False)
    est = estimate(
        machines=1,
        disk_rate=500e6,
        gemm_rate=100e9,
        worker_memory=64 * 2**20,
        n=n,
        m=m,
        materials=1,
        channels=1,
        rank=16,
        power_iters=2,
    )
    assert est.passes == res.info.passes
    assert est.bytes_per_pass * est.passes == res.info.bytes_read
    assert est.scratch_bytes == 4 * m * (16 + 20)  # the float32 Z = B^T Q of l = k + p columns
    assert est.block_columns == res.info.block_columns
    # A map over machines: four machines never take longer than one, and at most a quarter plus a fit.
    one = estimate(machines=1, disk_rate=500e6, gemm_rate=100e9, worker_memory=8 * 2**30)
    four = estimate(machines=4, disk_rate=500e6, gemm_rate=100e9, worker_memory=8 * 2**30)
    assert four.fit_seconds_total <= one.fit_seconds_total / 4 + one.fit_seconds_per_material
    slow = estimate(machines=1, disk_rate=50e6, gemm_rate=100e9, worker_memory=8 * 2**30)
    assert slow.bound == "read" and slow.seconds_per_pass > one.seconds_per_pass


def test_plan_blocks_regression_pins():
    """Regression pins of plan_blocks' current choices (benchmarks/scale.py measures whether they are good)."""
    assert outofcore.plan_blocks(361, 10**6, 12, memory=2**30).method == "gram"
    assert outofcore.plan_blocks(22801, 160000, 512, memory=8 * 2**30).method == "randomized"
    assert outofcore.plan_blocks(6561, 576, 32, memory=2**30).method == "randomized"  # tall


def test_blocks_of_a_layout_2_store_are_views_of_its_shards(small_sampling, tmp_path, monkeypatch):
    """The passes multiply the mapped shard files themselves: one shard a block, no copy, same factors."""
    monkeypatch.setattr(store, "SHARD_BYTES", 4 * 361 * 256)  # shards of 256 columns
    btf = _low_rank_btf(small_sampling, (24, 40), 7)
    src = source.as_source(store.write_store(tmp_path / "v.zarr", btf))
    assert src.view_width == src.align == 256
    block = src.read(256, 512)
    assert not block.flags.owndata and not block.flags.writeable  # the file's pages, not a copy
    assert np.array_equal(block, btf.data[0][:, 256:512])
    # However large the budget, a block is one shard; without views (view_width 0), as wide as it allows.
    assert outofcore.plan_blocks(361, 960, K, memory=2**30, align=256, view_width=256).block_columns == 256
    assert outofcore.plan_blocks(361, 960, K, memory=2**30, align=256).block_columns == 960
    got = outofcore.svd(src, K, method="randomized", memory=2**30, progress=False, rng=3)
    assert got.info.block_columns == 256
    _assert_same_factors(got, truncated_svd(btf.matrix("logY"), K, method="randomized", rng=3))


def test_dask_paths_stay_lazy_until_a_pass(db):
    """Building the provider and its sketch computes nothing; each pass is exactly one compute."""
    dask = pytest.importorskip("dask", reason="the optional extra 'dask' (pip install 'linbtf[dask]')")

    from linbtf.scale.distributed import DaskPasses, _store_matrix

    btfs, paths = db

    def forbidden(*a, **kw):
        raise AssertionError("dask computed something while the expression was being built")

    class CountingClient:
        computes = 0

        def compute(self, exprs, sync=True):
            CountingClient.computes += 1
            return list(dask.compute(*exprs, scheduler="sync"))

        def persist(self, x):
            return x

    with dask.config.set(scheduler=forbidden):
        B, st = _store_matrix(paths[0], "logY", 120)
        info = outofcore.OutOfCoreInfo(method="randomized")
        op = DaskPasses(CountingClient(), B, info)
        lazy = op.A @ op._sketch(3, 10)
        assert CountingClient.computes == 0 and hasattr(lazy, "dask")
    Y, norm2 = op.sketch(10, 3)
    assert CountingClient.computes == 1 and info.passes == 1
    B64 = btfs[0].matrix("logY").astype(np.float64)
    from linbtf.linalg.kernels import sketch_rows

    np.testing.assert_allclose(Y, B64 @ sketch_rows(3, 0, B64.shape[1], 10), rtol=1e-4, atol=1e-3)
    assert norm2 == pytest.approx(float(np.sum(B64**2)), rel=1e-6)


def test_killed_cli_fit_resumes_to_the_same_numbers(small_sampling, tmp_path):
    """SIGKILL a real `linbtf fit --checkpoint` mid-way; the rerun finishes from the checkpoint, same result."""
    import signal
    import subprocess
    import sys
    import time

    btf = _low_rank_btf(small_sampling, (100, 200), 11)
    p = store.write_store(tmp_path / "k.zarr", btf)
    del btf
    cmd = [
        sys.executable,
        "-m",
        "linbtf.cli",
        "fit",
        str(p),
        "--rank",
        "10",
        "--json",
        "-q",
        "--method",
        "randomized",
        "--memory",
        str(_budget(361, 20000, 10, "randomized", 256)),
        "--checkpoint-every",
        "0",
    ]
    ref = json.loads(subprocess.run(cmd, capture_output=True, text=True, check=True).stdout)
    ck = tmp_path / "ck"
    proc = subprocess.Popen(cmd + ["--checkpoint", str(ck)], stdout=subprocess.PIPE, text=True)
    state = ck / "logY" / "state.json"

    def stages():
        try:
            return len(json.loads(state.read_text())["stages"])
        except (OSError, ValueError, KeyError):  # not written yet (the rename is atomic, so never partial)
            return 0

    deadline = time.time() + 600
    while time.time() < deadline and stages() < 2 and proc.poll() is None:
        time.sleep(0.02)
    assert stages() >= 2, "the run never reached its second pass"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL  # killed mid-way, not finished
    got = json.loads(subprocess.run(cmd + ["--checkpoint", str(ck)], capture_output=True, text=True, check=True).stdout)
    assert got["relative_error"] == ref["relative_error"]  # identical, not merely close
    assert got["passes"]["logY"] < ref["passes"]["logY"]  # finished passes were not redone


def test_a_local_cluster_leaves_the_callers_environment_as_it_was(monkeypatch):
    """distributed's nannies put OMP/MKL/OPENBLAS_NUM_THREADS=1 into this process' environment; after the
    cluster the caller's own processes must get the BLAS threads they had (a test of the experiments'
    workers found the leak: spawned processes ran single-threaded)."""
    import os

    pytest.importorskip("distributed", reason="the optional extra 'dask' (pip install 'linbtf[dask]')")
    from linbtf.scale.distributed import _THREAD_ENV, cluster

    for k in _THREAD_ENV:
        monkeypatch.delenv(k, raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    with cluster(workers=1, memory_limit="1GiB"):
        inside = {k: os.environ.get(k) for k in _THREAD_ENV}
    assert {k: os.environ.get(k) for k in _THREAD_ENV} == {
        "OMP_NUM_THREADS": "3",
        "MKL_NUM_THREADS": None,
        "OPENBLAS_NUM_THREADS": None,
    }
    assert inside["OPENBLAS_NUM_THREADS"] == "1"  # control: distributed did set them while it ran
