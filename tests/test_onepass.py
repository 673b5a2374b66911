"""The one-pass method: one read of the data, the error of the six-pass method, the same factors everywhere."""

import json

import numpy as np
import pytest

import linbtf
from linbtf.cli import main
from linbtf.errors import ArgumentError
from linbtf.io import store
from linbtf.linalg import incremental, truncated_svd
from linbtf.linalg.incremental import IncrementalSvd
from linbtf.linalg.kernels import UPDATE_COLUMNS
from linbtf.scale import outofcore

EPS32 = float(np.finfo(np.float32).eps)
K = 12


def _power_law(shape, seed, *, a=0.8):
    """A matrix with a slowly decaying (power-law) spectrum, the hard case for one pass (no gap)."""
    rng = np.random.default_rng(seed)
    n, m = shape
    r = min(n, m)
    U = np.linalg.qr(rng.standard_normal((n, r)))[0]
    V = np.linalg.qr(rng.standard_normal((m, r)))[0]
    s = np.arange(1, r + 1, dtype=np.float64) ** -a
    return ((U * s) @ V.T).astype(np.float32), s


def _error(B, res):
    B64 = B.astype(np.float64)
    return float(np.linalg.norm(B64 - (res.U * res.S) @ res.V.T) / np.linalg.norm(B64))


@pytest.mark.parametrize("shape", [(200, 1800), (1800, 200)])
def test_one_pass_meets_the_six_pass_error_reading_once(shape):
    B, s = _power_law(shape, 1)
    opt = float(np.sqrt(np.sum(s[K:] ** 2) / np.sum(s**2)))  # Eckart-Young, from the known spectrum
    one = truncated_svd(B, K, method="one-pass")
    six = truncated_svd(B, K, method="randomized", power_iters=2)
    assert one.info.passes == 1 and six.info.passes == 6
    e1, e6 = _error(B, one), _error(B, six)
    assert e6 >= opt * (1 - 1e-4)
    assert e1 <= 1.05 * e6, (e1, e6, opt)
    # The estimate, made without another pass, against the measured error.
    assert one.info.error_estimate == pytest.approx(e1, rel=0.01)
    tol = 100 * EPS32 * np.sqrt(max(shape))
    assert np.abs(one.U.T @ one.U - np.eye(K)).max() < tol and np.abs(one.V.T @ one.V - np.eye(K)).max() < tol
    assert np.all(np.diff(one.S) <= 0)


def _early_strong_late_spread(seed):
    """k strong directions in the first update group only, k weaker ones spread over every column: the
    spread ones carry more energy in all but arrive a little per group, so an update without room beyond
    k keeps dropping them (the adversarial order for an incremental SVD)."""
    rng = np.random.default_rng(seed)
    n, m = 200, 10 * UPDATE_COLUMNS
    Q = np.linalg.qr(rng.standard_normal((n, 2 * K)))[0]
    B = Q[:, K:] @ (1.2 * rng.standard_normal((K, m))) + 0.01 * rng.standard_normal((n, m))
    B[:, :UPDATE_COLUMNS] += Q[:, :K] @ (3.0 * rng.standard_normal((K, UPDATE_COLUMNS)))
    return B.astype(np.float32)


def test_one_pass_default_width_meets_the_target_where_no_oversampling_fails():
    """Negative control: the same check catches the one-pass method run without room beyond k."""
    B = _early_strong_late_spread(4)
    six = _error(B, truncated_svd(B, K, method="randomized", power_iters=2))
    assert _error(B, truncated_svd(B, K, method="one-pass")) <= 1.05 * six
    assert _error(B, truncated_svd(B, K, method="one-pass", oversample=0)) > 1.1 * six


def test_one_pass_is_exact_for_a_matrix_of_rank_below_l():
    rng = np.random.default_rng(3)
    B = (rng.standard_normal((150, 8)) @ rng.standard_normal((8, 1000))).astype(np.float32)
    res = truncated_svd(B, 8, method="one-pass")
    assert _error(B, res) < 50 * EPS32
    assert res.info.error_estimate < 1e-3


def _run_updates(B, l):
    """An incremental SVD fed B's columns a block of two update groups at a time; its long array."""
    state = IncrementalSvd(B.shape[0], l)
    w = 2 * UPDATE_COLUMNS
    Z = np.concatenate([state.step(a, min(B.shape[1], a + w), B[:, a : a + w]) for a in range(0, B.shape[1], w)])
    return state, Z


def test_the_gram_update_equals_the_householder_update_to_float32_rounding(monkeypatch):
    """The float32 Gram update (the default) against the float64 Householder update of every group."""
    B, _ = _power_law((300, 12 * UPDATE_COLUMNS), 6)
    l = K + 20
    gram, Zg = _run_updates(B, l)
    assert gram.householder_groups == 0
    monkeypatch.setattr(incremental, "GRAM_UPDATE_RTOL", 0.0)  # every group through Householder
    hh, Zh = _run_updates(B, l)
    assert hh.householder_groups == 12
    tol = 100 * EPS32 * np.sqrt(B.shape[0])
    Ug, Uh = gram.U.astype(np.float64), hh.U.astype(np.float64)
    assert np.abs(Ug.T @ Ug - np.eye(l)).max() < tol
    np.testing.assert_allclose(gram.S, hh.S, rtol=tol)
    # The same model U diag(S) (signs and rotations within clusters of equal values are free).
    P = (Ug * gram.S) @ Ug.T
    np.testing.assert_allclose(P, (Uh * hh.S) @ Uh.T, atol=tol * gram.S[0])
    # The coefficients in the final basis, both carried by their own rotations.
    Cg = np.concatenate([Zg[a:b] @ C for a, b, C in gram.to_final()])
    Ch = np.concatenate([Zh[a:b] @ C for a, b, C in hh.to_final()])
    np.testing.assert_allclose(Ug @ Cg.T, Uh @ Ch.T, atol=tol * np.abs(B).max())


def test_a_model_of_lower_rank_than_l_goes_to_householder():
    """Negative control of the Gram update's guard: with sigma_l at rounding level its bound is exceeded."""
    rng = np.random.default_rng(3)
    B = (rng.standard_normal((150, 8)) @ rng.standard_normal((8, 4 * UPDATE_COLUMNS))).astype(np.float32)
    state, _ = _run_updates(B, 28)
    assert state.householder_groups == 4
    assert np.abs(state.U.astype(np.float64).T @ state.U - np.eye(28)).max() < 100 * EPS32


@pytest.fixture(scope="module")
def wide_store(small_sampling, tmp_path_factory):
    n = small_sampling.n
    B, _ = _power_law((n, 40 * 150), 5)
    btf = linbtf.Btf(
        B[None], sampling=small_sampling, shape=(40, 150), channels=("logY",), color_model="custom", name="wide"
    )
    return B, store.write_store(tmp_path_factory.mktemp("onepass") / "wide.zarr", btf)


def _budget(n, m, k, width):
    """A budget allowing blocks of about ``width`` columns, from the planner's own sizes (many blocks)."""
    l = min(n, m, k + max(20, k // 2))
    rot = 12 * l * l * -(-m // width)
    return (
        outofcore.fixed_bytes(n, m, k, l, "one-pass")
        + outofcore.READER_BYTES
        + rot
        + outofcore.bytes_per_column(n, l, "one-pass") * width
    )


def test_out_of_core_one_pass_reads_the_data_once_and_equals_in_memory(wide_store):
    B, path = wide_store
    n, m = B.shape
    mem = _budget(n, m, K, 2 * UPDATE_COLUMNS)
    res = outofcore.svd(path, K, method="one-pass", memory=mem, progress=False)
    info = res.info
    assert info.method == "one-pass" and info.passes == 1
    assert info.block_columns % UPDATE_COLUMNS == 0 and m // info.block_columns >= 3
    assert info.bytes_read == B.nbytes  # one read: every byte once
    ref = truncated_svd(B, K, method="one-pass")
    scale = np.sqrt(max(n, m))
    assert np.abs(res.U - ref.U).max() < 200 * EPS32 and np.abs(res.V - ref.V).max() < 200 * EPS32 * scale
    assert np.allclose(res.S, ref.S, rtol=1e-5)
    assert info.error_estimate == pytest.approx(_error(B, res), rel=0.01)


def test_out_of_core_one_pass_refuses_a_checkpoint(wide_store, tmp_path):
    _, path = wide_store
    with pytest.raises(ArgumentError, match="does not checkpoint"):
        outofcore.svd(path, K, method="one-pass", memory="64M", progress=False, checkpoint=tmp_path / "c")


def test_one_pass_on_a_cluster_equals_in_memory(wide_store):
    pytest.importorskip("distributed")
    import dask.array as da

    from linbtf.scale.distributed import cluster
    from linbtf.scale.distributed import svd as dsvd

    B, _ = wide_store
    ref = truncated_svd(B, K, method="one-pass")
    with cluster(workers=1, memory_limit="1GiB") as client:
        res = dsvd(
            client,
            da.from_array(B, chunks=(B.shape[0], UPDATE_COLUMNS)),
            K,
            method="one-pass",
            memory=_budget(*B.shape, K, UPDATE_COLUMNS),
        )
    assert res.info.passes == 1 and res.info.bytes_read == B.nbytes
    assert np.abs(res.U - ref.U).max() < 200 * EPS32
    assert np.allclose(res.S, ref.S, rtol=1e-5)


def test_one_pass_on_torch_equals_numpy():
    pytest.importorskip("torch")
    B, _ = _power_law((200, 1800), 2)
    ref = truncated_svd(B, K, method="one-pass")
    res = truncated_svd(B, K, method="one-pass", backend="torch")
    assert np.abs(res.U - ref.U).max() < 100 * EPS32 and np.allclose(res.S, ref.S, rtol=1e-5)


def test_cli_fit_one_pass_reports_one_pass_and_an_estimate(wide_store, capsys):
    B, path = wide_store
    mem = _budget(*B.shape, K, 2 * UPDATE_COLUMNS)
    assert main(["fit", str(path), "--rank", str(K), "--method", "one-pass", "--memory", str(mem), "--json", "-q"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["out_of_core"] and out["method"] == {"logY": "one-pass"} and out["passes"] == {"logY": 1}
    assert out["bytes_read"] == B.nbytes
    assert out["relative_error_measured"] is None
    assert set(out["relative_error_estimate"]) == {"logY"}
    # In memory (a budget far above the data): the measured error and the method's estimate, apart.
    assert main(["fit", str(path), "--rank", str(K), "--method", "one-pass", "--memory", "1G", "--json", "-q"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert not out["out_of_core"] and out["passes"] == {"logY": 1}
    measured, estimate = out["relative_error_measured"]["logY"], out["relative_error_estimate"]["logY"]
    assert estimate == pytest.approx(measured, rel=0.01)


# -- the update's BLAS threads, chosen by timing its steps -------------------------------------------


def _choose(times, cores=2):
    """The modes a ThreadChoice runs a sequence of steps in, each step taking ``times[one]`` seconds."""
    tc = incremental.ThreadChoice(cores=cores)
    modes = []
    for t in times:
        modes.append(tc.one)
        tc.record(t[tc.one])
    return modes, tc


def test_thread_choice_takes_all_threads_where_they_are_faster_and_tries_one_rarely():
    quiet = [{True: 1.0, False: 0.7}] * 200
    modes, tc = _choose(quiet)
    # a first step not counted, two on one thread, then the trial on all threads, which wins
    assert modes[:4] == [True, True, True, False] and tc.best is False
    trials = [i for i, one in enumerate(modes) if i > 3 and one]
    # one thread tried again 16 steps after the win, then after 32, 64, ...: each loss doubles the gap
    assert np.diff([3, *trials]).tolist() == [17, 33, 65]


def test_thread_choice_stays_on_one_thread_beside_a_busy_process_and_follows_a_change():
    busy = [{True: 1.0, False: 1.9}] * 100
    modes, tc = _choose(busy)
    assert tc.best is True and modes.count(False) <= 4  # a slow trial now and then, its gap doubling
    # the machine becomes quiet: the next trial wins and all threads run from then on
    tc.one = tc.best
    for _ in range(300):
        tc.record({True: 1.0, False: 0.6}[tc.one])
    assert tc.best is False and tc.gap >= tc.MIN_GAP


def test_thread_choice_keeps_the_incumbent_on_a_tie_and_never_chooses_on_one_core():
    modes, tc = _choose([{True: 1.0, False: 1.0}] * 50)
    assert tc.best is True  # a trial must beat both of the incumbent's latest steps
    modes, tc = _choose([{True: 1.0, False: 0.1}] * 50, cores=1)
    assert all(modes) and tc.best is True  # negative control: one core, nothing to choose


def _stepped(B, choice, l=40):
    s = IncrementalSvd(B.shape[0], l)
    s.threads = choice
    for a in range(0, B.shape[1], 2 * UPDATE_COLUMNS):
        s.step(a, a + 2 * UPDATE_COLUMNS, B[:, a : a + 2 * UPDATE_COLUMNS])
    return s


def test_the_update_gives_the_same_model_to_the_bit_whether_its_parts_run_at_once_or_in_turn(monkeypatch):
    """The row parts are fixed by r and their partial sums added in order, each part on one BLAS thread:
    run at once, in turn, or as the timing chooses, the model is the same array."""
    B, _ = _power_law((1300, 6 * UPDATE_COLUMNS), 3)
    assert len(incremental.row_parts(1300)) == 5  # at least MIN_PART_ROWS rows a part
    runs = [
        _stepped(B, c)
        for c in (
            incremental.ThreadChoice.fixed(True),
            incremental.ThreadChoice.fixed(False),
            incremental.ThreadChoice(cores=2),
        )
    ]
    for other in runs[1:]:
        assert np.array_equal(runs[0].U, other.U) and np.array_equal(runs[0].S, other.S)
    # Negative control: other parts add the partial sums in another order, which the comparison above sees.
    monkeypatch.setattr(incremental, "UPDATE_PARTS", 3)
    three = _stepped(B, incremental.ThreadChoice.fixed(True))
    assert not np.array_equal(three.U, runs[0].U)
    assert np.allclose(three.S, runs[0].S, rtol=50 * EPS32)


def test_row_parts_cover_the_rows_in_order():
    for r in (1, 255, 256, 511, 2047, 6561, 22801):
        parts = incremental.row_parts(r)
        assert parts[0].start == 0 and parts[-1].stop == r and len(parts) <= incremental.UPDATE_PARTS
        assert all(p.stop == q.start for p, q in zip(parts, parts[1:]))
        assert len(parts) == 1 or min(p.stop - p.start for p in parts) >= incremental.MIN_PART_ROWS


def test_one_pass_blocks_are_short_enough_to_hide_the_pipeline_ends():
    """A budget for the whole matrix still streams it in PIPELINE_BLOCKS blocks, on the update grid; a
    budget narrower than that keeps its width; the multi-pass methods keep budget-wide blocks."""
    n, m, k = 400, 64 * UPDATE_COLUMNS, 16
    wide = outofcore.plan_blocks(n, m, k, memory=1 << 34, method="one-pass")
    assert wide.block_columns == -(-m // outofcore.PIPELINE_BLOCKS) and wide.block_columns % UPDATE_COLUMNS == 0
    assert wide.planned_bytes <= 1 << 34
    narrow = outofcore.plan_blocks(n, m, k, memory=_budget(n, m, k, 2 * UPDATE_COLUMNS), method="one-pass")
    assert narrow.block_columns == 2 * UPDATE_COLUMNS
    small = outofcore.plan_blocks(n, 3 * UPDATE_COLUMNS // 2, k, memory=1 << 34, method="one-pass")
    assert small.block_columns == UPDATE_COLUMNS  # at least a group
    assert outofcore.plan_blocks(n, m, k, memory=1 << 34, method="randomized").block_columns == m
