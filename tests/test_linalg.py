import numpy as np
import pytest

from linbtf import linalg
from linbtf.errors import ShapeError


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
        U, S, Vt = linalg.truncated_svd(B, 10, "exact")
        assert U.dtype == dtype and S.dtype == dtype and Vt.dtype == dtype
        Ur, Sr, Vtr = np.linalg.svd(B.astype(np.float64), full_matrices=False)
        ref = (Ur[:, :10] * Sr[:10]) @ Vtr[:10]
        eps = np.finfo(dtype).eps
        np.testing.assert_allclose((U * S) @ Vt, ref, atol=200 * eps * s[0])
        np.testing.assert_allclose(S, s[:10], rtol=50 * eps * s[0] / s[9])

    def test_orthonormal(self, rng):
        B, _ = prescribed(120, 90, np.linspace(1, 0.1, 90), rng)
        U, S, Vt = linalg.truncated_svd(B, 30, "exact")
        tol = 100 * np.finfo(np.float32).eps
        np.testing.assert_allclose(U.T @ U, np.eye(30), atol=tol)
        np.testing.assert_allclose(Vt @ Vt.T, np.eye(30), atol=tol)
        assert np.all(np.diff(S) <= 0)

    def test_spectrum(self, rng):
        B, s = prescribed(40, 50, np.linspace(3, 1, 40), rng, np.float64)
        *_, spec = linalg.truncated_svd(B, 5, "exact", return_spectrum=True)
        np.testing.assert_allclose(spec, s, rtol=1e-12)

    @pytest.mark.parametrize("k", [0, 41, 2.5])
    def test_bad_rank(self, rng, k):
        with pytest.raises(ShapeError, match="rank k"):
            linalg.truncated_svd(rng.standard_normal((40, 60)), k)

    def test_nan_and_shape(self):
        with pytest.raises(ShapeError, match="NaN"):
            linalg.truncated_svd(np.full((3, 3), np.nan), 1)
        with pytest.raises(ShapeError, match="matrix"):
            linalg.truncated_svd(np.zeros(3), 1)

    def test_unknown_method(self, rng):
        with pytest.raises(ValueError, match="unknown SVD method"):
            linalg.truncated_svd(rng.standard_normal((4, 4)), 2, method="magic")


class TestErrors:
    def test_relative_error_is_eckart_young(self, rng):
        B, s = prescribed(60, 400, np.logspace(0, -2, 60), rng, np.float64)
        for k in (1, 7, 30):
            U, S, Vt = linalg.truncated_svd(B, k, "exact")
            expect = np.sqrt(np.sum(s[k:] ** 2) / np.sum(s**2))
            assert linalg.relative_error(B, U, S, Vt) == pytest.approx(expect, rel=1e-9)

    def test_relative_error_blocks_match_direct(self, rng, monkeypatch):
        import linbtf.linalg._blocks as blocks

        B = rng.standard_normal((30, 1000)).astype(np.float32)
        U, S, Vt = linalg.truncated_svd(B, 4)
        direct = np.linalg.norm(B - (U * S) @ Vt) / np.linalg.norm(B)
        monkeypatch.setattr(blocks, "BLOCK_ENTRIES", 30 * 7)  # many ragged blocks
        assert linalg.relative_error(B, U, S, Vt) == pytest.approx(direct, rel=1e-5)

    def test_negative_control_wrong_factors(self, rng):
        B, _ = prescribed(50, 200, np.logspace(0, -2, 50), rng, np.float64)
        U, S, Vt = linalg.truncated_svd(B, 10, "exact")
        good = linalg.relative_error(B, U, S, Vt)
        Vt_bad = Vt.copy()
        Vt_bad[0] = -Vt_bad[0]
        assert linalg.relative_error(B, U, S, Vt_bad) > 2 * good

    def test_row_errors(self, rng):
        B = rng.standard_normal((20, 300))
        U, S, Vt = linalg.truncated_svd(B, 3)
        res, nrm = linalg.row_errors(B, U, S, Vt)
        np.testing.assert_allclose(res, np.sum((B - (U * S) @ Vt) ** 2, axis=1), rtol=1e-10)
        np.testing.assert_allclose(nrm, np.sum(B**2, axis=1), rtol=1e-12)

    def test_shape_mismatch(self, rng):
        B = rng.standard_normal((20, 30))
        U, S, Vt = linalg.truncated_svd(B, 3)
        with pytest.raises(ShapeError, match="factors do not fit"):
            linalg.relative_error(B, U[:10], S, Vt)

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
