import numpy as np
import pytest

import linbtf
from linbtf import Btf
from linbtf.errors import ShapeError

F32 = np.finfo(np.float32).eps


@pytest.fixture(scope="module")
def wood_model(wood_small):
    return linbtf.fit(wood_small, 8, method="exact")


class TestFit:
    def test_shapes_and_dtypes(self, wood_small, wood_model):
        assert wood_model.channel_names == ("logY", "U/Y", "V/Y")
        cm = wood_model["logY"]
        assert cm.U.shape == (361, 8) and cm.S.shape == (8,) and cm.V.shape == (144, 8)
        assert cm.U.dtype == cm.S.dtype == cm.V.dtype == np.float32
        np.testing.assert_allclose(cm.U.T @ cm.U, np.eye(8), atol=100 * F32)
        np.testing.assert_allclose(cm.V.T @ cm.V, np.eye(8), atol=100 * F32)

    def test_infos_say_what_each_channel_svd_did(self, wood_small, wood_model):
        assert set(wood_model.infos) == set(wood_model.channel_names)
        assert all(i.method == "exact" for i in wood_model.infos.values())
        assert wood_model.meta["method"] == {ch: "exact" for ch in wood_model.channel_names}
        fast = linbtf.fit(wood_small, 4, channel="logY", method="randomized", power_iters=1)
        assert fast.infos["logY"].method == "randomized" and fast.infos["logY"].power_iters == 1

    def test_matches_exact_svd_of_log_y(self, wood_small, wood_model):
        B = wood_small.to_color_model("ubo2014").matrix("logY").astype(np.float64)
        U, s, Vt = np.linalg.svd(B, full_matrices=False)
        ref = (U[:, :8] * s[:8]) @ Vt[:8]
        got = wood_model["logY"].reconstruct()
        np.testing.assert_allclose(got, ref, atol=1e3 * F32 * s[0] / np.sqrt(B.size))
        # Eckart-Young error from the independent float64 SVD
        expect = np.sqrt(np.sum(s[8:] ** 2) / np.sum(s**2))
        assert wood_model.relative_error(wood_small)["logY"] == pytest.approx(expect, rel=1e-3)

    def test_error_from_spectrum_equals_error_against_data(self, wood_small, wood_model):
        a = wood_model.relative_error()
        b = wood_model.relative_error(wood_small)
        for ch in a:
            assert a[ch] == pytest.approx(b[ch], rel=2e-3)

    def test_error_curve_is_monotone_and_reaches_zero(self, wood_model):
        curve = wood_model["logY"].error_curve()
        assert curve[0] == pytest.approx(1.0, rel=1e-5)
        assert np.all(np.diff(curve) <= 1e-12) and curve[-1] == 0

    def test_full_rank_is_exact(self, small_sampling):
        btf = linbtf.synth.material("fabric", 4, sampling=small_sampling, rng=3)
        model = linbtf.fit(btf, 16)
        errs = model.relative_error(btf)
        assert max(errs.values()) < 20 * F32
        back = model.reconstruct().to_color_model("rgb")
        np.testing.assert_allclose(back.data, btf.data, atol=1e-4 * btf.data.max())

    def test_negative_control_lower_rank_is_worse(self, wood_small, wood_model):
        low = linbtf.fit(wood_small, 2, channel="logY").relative_error(wood_small)["logY"]
        assert low > 1.5 * wood_model.relative_error(wood_small)["logY"]

    def test_truncate_equals_refit(self, wood_small, wood_model):
        t = wood_model.truncate(3)
        f = linbtf.fit(wood_small, 3, method="exact")
        np.testing.assert_allclose(t["logY"].reconstruct(), f["logY"].reconstruct(), atol=1e-5)

    def test_one_channel_shortcuts(self, wood_small):
        m = linbtf.fit(wood_small, 4, channel="logY")
        assert m.U.shape == (361, 4) and m.V.shape == (144, 4) and m.S.shape == (4,)
        assert m.reconstruct().color_model == "custom"
        with pytest.raises(ShapeError, match="pick one"):
            linbtf.fit(wood_small, 4).U

    def test_texture_errors_and_psnr(self, wood_small, wood_model):
        tex = wood_model.texture_errors(wood_small)["logY"]
        assert tex.shape == (361,)
        B = wood_small.to_color_model("ubo2014").matrix("logY").astype(np.float64)
        nrm = np.sum(B**2, axis=1)
        total = np.sqrt(np.sum(tex**2 * nrm) / nrm.sum())
        assert total == pytest.approx(wood_model.relative_error(wood_small)["logY"], rel=1e-6)
        p_low = linbtf.fit(wood_small, 2).psnr(wood_small)["logY"]
        p_high = wood_model.psnr(wood_small)["logY"]
        assert p_high > p_low
        per = wood_model.psnr(wood_small, per_texture=True)["logY"]
        assert per.shape == (361,)
        mse = np.mean((B - wood_model["logY"].reconstruct()) ** 2)
        assert p_high == pytest.approx(10 * np.log10((B.max() - B.min()) ** 2 / mse), rel=1e-4)

    def test_rank_for_error(self, wood_model):
        cm = wood_model["logY"]
        k = cm.rank_for_error(0.01)
        curve = cm.error_curve()
        assert curve[k] <= 0.01 < curve[k - 1]

    @pytest.mark.parametrize("method", ["auto", "gram", "randomized", "krylov", "empca"])
    def test_fast_backends_match_exact(self, wood_small, wood_model, method):
        m = linbtf.fit(wood_small, 8, method=method)
        exact = wood_model.relative_error(wood_small)
        got = m.relative_error(wood_small)
        for ch in exact:
            assert (1 - 1e-5) * exact[ch] <= got[ch] <= 1.01 * exact[ch]  # Eckart-Young: none beats exact
            # the partial spectrum still gives the fitted rank's error
            # ... up to cancellation in ||B||^2 - sum s_i^2: float32 rounding of about 2 eps ||B||^2 in e^2,
            # so about eps / e^2 relative in e (1.2e-3 at e = 1 %); twice that, or 1e-3 where e is larger
            tol = max(1e-3, 2 * float(np.finfo(np.float32).eps) / float(got[ch]) ** 2)
            assert m[ch].relative_error() == pytest.approx(got[ch], rel=tol)
        assert set(m.meta["method"].values()) <= {"exact", "gram", "randomized", "krylov", "empca"}

    def test_bad_rank(self, wood_small):
        with pytest.raises(ShapeError, match="rank must be"):
            linbtf.fit(wood_small, 145)
        with pytest.raises(ShapeError, match="no channel"):
            linbtf.fit(wood_small, 2, channel="Z")

    def test_mismatched_btf(self, wood_model, small_sampling):
        other = Btf(np.ones((3, small_sampling.n, 4)), small_sampling, (2, 2))
        with pytest.raises(ShapeError, match="does not match the model"):
            wood_model.relative_error(other)
