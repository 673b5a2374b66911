"""Out of core, the B_j X products summed in place into a float32 partial sum (SGEMM, beta = 1), folded
into the pass' float64 sum every PARTIAL_BLOCKS blocks: the in-memory factors, and a resume bit for bit."""

import numpy as np
import pytest

import linbtf
from linbtf.io import store
from linbtf.linalg import truncated_svd
from linbtf.scale import blocks, outofcore
from linbtf.scale.outofcore import Interrupted

EPS32 = np.finfo(np.float32).eps
K = 10


@pytest.fixture(scope="module")
def wide(small_sampling, tmp_path_factory):
    """361 x 2,560 with a decaying spectrum; blocks of 64 columns: 40 blocks, more than PARTIAL_BLOCKS."""
    rng = np.random.default_rng(8)
    n, m, r = small_sampling.n, 2560, 30
    U = np.linalg.qr(rng.standard_normal((n, r)))[0]
    V = np.linalg.qr(rng.standard_normal((m, r)))[0]
    B = ((U * 100 * 0.7 ** np.arange(r)) @ V.T + 1e-3 * rng.standard_normal((n, m))).astype(np.float32)
    btf = linbtf.Btf(B[None], sampling=small_sampling, shape=(40, 64), channels=("logY",), color_model="custom")
    path = store.write_store(tmp_path_factory.mktemp("partial") / "w.zarr", btf)
    l = K + 20
    mem = outofcore.fixed_bytes(n, m, K, l, "randomized") + outofcore.READER_BYTES
    mem += outofcore.bytes_per_column(n, l, "randomized") * 64
    return B, path, mem


def test_partial_sums_give_the_in_memory_factors(wide):
    B, path, mem = wide
    got = outofcore.svd(path, K, method="randomized", memory=mem, progress=False)
    assert got.info.block_columns == 64 and got.info.blocks_done > 2 * blocks.PARTIAL_BLOCKS
    ref = truncated_svd(B, K, method="randomized")
    tol = 2e3 * EPS32  # vectors with 30 % gaps: a few float32 ulps each (as tests/test_scale.py)
    np.testing.assert_allclose(got.S, ref.S, rtol=tol)
    np.testing.assert_allclose(got.U, ref.U, atol=tol)
    np.testing.assert_allclose(got.V, ref.V, atol=tol)


def test_a_resume_inside_a_partial_sum_is_bit_for_bit(wide, tmp_path, monkeypatch):
    B, path, mem = wide
    ref = outofcore.svd(path, K, method="randomized", memory=mem, progress=False)

    def resumed(folder):
        stops = 0
        while True:  # stops after 7 blocks: inside the partial sums of 16 blocks
            try:
                got = outofcore.svd(
                    path,
                    K,
                    method="randomized",
                    memory=mem,
                    progress=False,
                    checkpoint=folder,
                    checkpoint_seconds=0,
                    stop_after_blocks=7,
                )
                return got, stops
            except Interrupted:
                stops += 1

    got, stops = resumed(tmp_path / "ck")
    assert stops >= 4
    for a, b in zip(ref[:3], got[:3]):
        assert np.array_equal(a, b)
    # Negative control: a checkpoint that kept only the float64 sum (the partial dropped at every
    # stop) loses the blocks of the partial, and the factors are not those of the uninterrupted run.
    real_save = blocks._Checkpoint.save

    def save_without_partial(self, stage, next_block, arrays):
        real_save(self, stage, next_block, {k: v for k, v in arrays.items() if k != "P"})

    monkeypatch.setattr(blocks._Checkpoint, "save", save_without_partial)
    lost, _ = resumed(tmp_path / "ck-lost")
    assert not np.allclose(lost.S, ref.S, rtol=1e-3)
