import numpy as np
import pytest

from linbtf import linalg
from linbtf.errors import ArgumentError, NonFiniteError, RankError, ShapeError


def prescribed(n, m, spectrum, rng, dtype=np.float32):
    """A matrix with exactly the given singular values (random orthonormal factors)."""
    k = len(spectrum)
    U, _ = np.linalg.qr(rng.standard_normal((n, k)))
    V, _ = np.linalg.qr(rng.standard_normal((m, k)))
    return ((U * spectrum) @ V.T).astype(dtype), np.asarray(spectrum, dtype=np.float64)


class TestExactTruncatedSvd:
    @pytest.mark.parametrize("dtype", [np.float32, np.float64])
    def test_matches_numpy_reconstruction(self, rng, dtype):
        B, s = prescribed(80, 300, np.logspace(0, -3, 60), rng, dtype)
        U, S, V = linalg.truncated_svd(B, 10, method="exact")
        assert U.dtype == dtype and S.dtype == dtype and V.dtype == dtype and V.shape == (300, 10)
        Ur, Sr, Vtr = np.linalg.svd(B.astype(np.float64), full_matrices=False)
        ref = (Ur[:, :10] * Sr[:10]) @ Vtr[:10]
        eps = np.finfo(dtype).eps
        np.testing.assert_allclose((U * S) @ V.T, ref, atol=200 * eps * s[0])
        np.testing.assert_allclose(S, s[:10], rtol=50 * eps * s[0] / s[9])

    def test_orthonormal(self, rng):
        B, _ = prescribed(120, 90, np.linspace(1, 0.1, 90), rng)
        U, S, V = linalg.truncated_svd(B, 30, method="exact")
        tol = 100 * np.finfo(np.float32).eps
        np.testing.assert_allclose(U.T @ U, np.eye(30), atol=tol)
        np.testing.assert_allclose(V.T @ V, np.eye(30), atol=tol)
        assert np.all(np.diff(S) <= 0)

    def test_spectrum(self, rng):
        B, s = prescribed(40, 50, np.linspace(3, 1, 40), rng, np.float64)
        spec = linalg.truncated_svd(B, 5, method="exact").spectrum
        np.testing.assert_allclose(spec, s, rtol=1e-12)

    @pytest.mark.parametrize("k", [0, 41, 2.5])
    def test_bad_rank(self, rng, k):
        with pytest.raises(RankError, match=r"rank must be an integer in \[1, 40\]"):
            linalg.truncated_svd(rng.standard_normal((40, 60)), k)

    def test_nan_and_shape(self):
        with pytest.raises(NonFiniteError, match="NaN"):
            linalg.truncated_svd(np.full((3, 3), np.nan), 1)
        with pytest.raises(ShapeError, match="matrix"):
            linalg.truncated_svd(np.zeros(3), 1)

    def test_unknown_method(self, rng):
        with pytest.raises(ArgumentError, match="method must be one of"):
            linalg.truncated_svd(rng.standard_normal((4, 4)), 2, method="magic")


class TestErrors:
    def test_relative_error_is_eckart_young(self, rng):
        B, s = prescribed(60, 400, np.logspace(0, -2, 60), rng, np.float64)
        for k in (1, 7, 30):
            U, S, V = linalg.truncated_svd(B, k, method="exact")
            expect = np.sqrt(np.sum(s[k:] ** 2) / np.sum(s**2))
            assert linalg.relative_error(B, U, S, V) == pytest.approx(expect, rel=1e-9)

    def test_relative_error_blocks_match_direct(self, rng, monkeypatch):
        import linbtf.linalg.kernels as blocks

        B = rng.standard_normal((30, 1000)).astype(np.float32)
        U, S, V = linalg.truncated_svd(B, 4)
        direct = np.linalg.norm(B - (U * S) @ V.T) / np.linalg.norm(B)
        monkeypatch.setattr(blocks, "BLOCK_ENTRIES", 30 * 7)  # many ragged blocks
        assert linalg.relative_error(B, U, S, V) == pytest.approx(direct, rel=1e-5)

    def test_negative_control_wrong_factors(self, rng):
        B, _ = prescribed(50, 200, np.logspace(0, -2, 50), rng, np.float64)
        U, S, V = linalg.truncated_svd(B, 10, method="exact")
        good = linalg.relative_error(B, U, S, V)
        V_bad = V.copy()
        V_bad[:, 0] = -V_bad[:, 0]
        assert linalg.relative_error(B, U, S, V_bad) > 2 * good

    def test_row_errors(self, rng):
        B = rng.standard_normal((20, 300))
        U, S, V = linalg.truncated_svd(B, 3)
        res, nrm = linalg.row_errors(B, U, S, V)
        np.testing.assert_allclose(res, np.sum((B - (U * S) @ V.T) ** 2, axis=1), rtol=1e-10)
        np.testing.assert_allclose(nrm, np.sum(B**2, axis=1), rtol=1e-12)

    def test_shape_mismatch(self, rng):
        B = rng.standard_normal((20, 30))
        U, S, V = linalg.truncated_svd(B, 3)
        with pytest.raises(ShapeError, match="factors do not fit"):
            linalg.relative_error(B, U[:10], S, V)
        with pytest.raises(ShapeError, match="factors do not fit"):
            linalg.relative_error(B, U, S, V.T)  # the old (k, m) orientation is refused

    def test_psnr_closed_form(self):
        assert linalg.psnr(0.01, 1.0) == pytest.approx(20.0)
        assert linalg.psnr(0.0, 1.0) == np.inf

    def test_rank_for_error(self):
        s = np.array([3.0, 2.0, 1.0])
        norm2 = 14.0
        assert linalg.rank_for_error(s, norm2, 1.0) == 0
        assert linalg.rank_for_error(s, norm2, np.sqrt(5 / 14) + 1e-12) == 1
        assert linalg.rank_for_error(s, norm2, np.sqrt(1 / 14) - 1e-9) == 3
        assert linalg.rank_for_error(s[:2], norm2, 0.01) == -1
        assert linalg.rank_for_error(s, norm2, 1e-6) == 3


class TestKernels:
    """The engine's dense kernels against closed forms and numpy's own factorizations."""

    def test_svd_flip_convention(self, rng):
        U = rng.standard_normal((50, 6))
        V = rng.standard_normal((80, 6))
        product = U @ V.T
        Uf, Vf = linalg.svd_flip(U.copy(), V.copy())
        rows = np.argmax(np.abs(Uf), axis=0)
        assert np.all(Uf[rows, np.arange(6)] > 0)
        np.testing.assert_array_equal(Uf @ Vf.T, product)  # pairs flipped together: same model
        # idempotent, and it undoes any sign pattern (negative control: the input was not flipped)
        signs = np.array([1, -1, 1, -1, -1, 1.0])
        U2, V2 = linalg.svd_flip(Uf * signs, Vf * signs)
        np.testing.assert_array_equal(U2, Uf)
        np.testing.assert_array_equal(V2, Vf)
        assert not np.array_equal(Uf * signs, Uf)

    @pytest.mark.parametrize("method", ["householder", "gram"])
    def test_orthonormalize(self, rng, method):
        A = rng.standard_normal((500, 40)) @ np.diag(np.logspace(0, -3, 40))
        Q, R = linalg.orthonormalize(A.copy(), method=method)
        np.testing.assert_allclose(Q.T @ Q, np.eye(40), atol=1e-9)
        np.testing.assert_allclose(Q @ R, A, atol=1e-12 * np.abs(A).max() * 100)

    def test_gram_falls_back_to_householder_on_rank_deficient_input(self, rng):
        A = rng.standard_normal((300, 10)) @ rng.standard_normal((10, 30))  # rank 10 of 30
        from linbtf.linalg.kernels import gram_orthonormalizer, gram64

        assert gram_orthonormalizer(gram64(A)) is None  # the Gram variant gives up here
        Q, R = linalg.orthonormalize(A.copy(), method="gram")
        np.testing.assert_allclose(Q.T @ Q, np.eye(30), atol=1e-12)  # still orthonormal: Householder
        np.testing.assert_allclose(Q @ R, A, atol=1e-10 * np.abs(A).max())

    def test_top_eigh_against_numpy(self, rng):
        X = rng.standard_normal((60, 200))
        G = X @ X.T
        w, W = linalg.top_eigh(G.copy(), 7)
        ref = np.linalg.eigvalsh(G)[::-1][:7]
        np.testing.assert_allclose(w, ref, rtol=1e-12)
        np.testing.assert_allclose(G @ W, W * w, atol=1e-9 * ref[0])
        w_all, _ = linalg.top_eigh(G.copy(), 60)
        np.testing.assert_allclose(w_all, np.clip(np.linalg.eigvalsh(G)[::-1], 0, None), rtol=1e-9, atol=1e-9)

    @pytest.mark.parametrize("k", [7, 8, 30, 59])
    def test_top_eigh_on_both_sides_of_the_driver_switch(self, rng, k):
        # k <= n / 8: dsyevr by index; above: dsyevd and the leading k kept. Same pairs, same order either way.
        X = rng.standard_normal((60, 200))
        G = X @ X.T
        w, W = linalg.top_eigh(G.copy(), k)
        ref = np.linalg.eigvalsh(G)[::-1][:k]
        assert w.shape == (k,) and W.shape == (60, k) and W.flags.c_contiguous
        np.testing.assert_allclose(w, ref, rtol=1e-12)
        np.testing.assert_allclose(G @ W, W * w, atol=1e-9 * ref[0])
        np.testing.assert_allclose(W.T @ W, np.eye(k), atol=1e-12)
        # The negative control: the trailing pairs are not what was asked for.
        assert not np.allclose(np.linalg.eigvalsh(G)[:k], w)

    def test_add_gram_equals_the_product(self, rng, monkeypatch):
        import linbtf.linalg.kernels as kernels

        X = rng.standard_normal((70, 33)).astype(np.float32)
        G = np.zeros((70, 70))
        kernels.add_gram(G, X)
        X64 = X.astype(np.float64)
        np.testing.assert_allclose(G, X64 @ X64.T, rtol=1e-13, atol=1e-12)

    def test_rank_rule_names_the_argument_and_range(self):
        from linbtf.linalg.kernels import check_rank

        assert check_rank(np.int64(3), (4, 9)) == 3
        for bad in (0, 5, 2.0, True, "3", None):
            with pytest.raises(RankError, match=r"rank must be an integer in \[1, 4\] .* 4 x 9 matrix"):
                check_rank(bad, (4, 9), name="rank")
        assert issubclass(RankError, ShapeError) and issubclass(RankError, ValueError)

    def test_sketch_rows_do_not_depend_on_the_blocks(self):
        from linbtf.linalg.kernels import SKETCH_ROWS, sketch_rows

        whole = sketch_rows(5, 0, 3 * SKETCH_ROWS + 17, 4)
        pieces = np.vstack(
            [sketch_rows(5, a, min(a + 1000, whole.shape[0]), 4) for a in range(0, whole.shape[0], 1000)]
        )
        np.testing.assert_array_equal(whole, pieces)
        assert not np.array_equal(whole, sketch_rows(6, 0, whole.shape[0], 4))


class TestRng:
    def test_one_helper(self):
        from linbtf.errors import ArgumentError
        from linbtf.rng import as_generator, seed_of

        g = np.random.default_rng(3)
        assert as_generator(g) is g
        assert as_generator(3).integers(1000) == np.random.default_rng(3).integers(1000)
        assert seed_of(7) == seed_of(np.random.default_rng(7)) != seed_of(8)
        assert isinstance(as_generator(None), np.random.Generator)
        for bad in (1.5, -1, "0", True, np.random.RandomState(0)):
            with pytest.raises(ArgumentError, match="rng must be"):
                as_generator(bad)
