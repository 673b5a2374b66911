"""Tests of linbtf.acquisition.multiplex: S-matrices, demultiplexing, the camera model, denoising.

References are independent of the code under test: the defining property
S S^T = (n+1)/4 (I + J) evaluated here, numpy's inverse and least squares,
Monte-Carlo statistics against closed-form variances. Tolerances: float64
results to ``EPS64 * n * 10``, float32 to ``EPS32 * factor`` as stated.
"""

from __future__ import annotations

import numpy as np
import pytest

from linbtf.acquisition import multiplex as mx
from linbtf.errors import AcquisitionError, LinbtfError, ShapeError

EPS32 = np.finfo(np.float32).eps
EPS64 = np.finfo(np.float64).eps


def defining_property(S) -> bool:
    S = np.asarray(S, dtype=np.int64)
    n = S.shape[0]
    want = (n + 1) // 4 * (np.eye(n, dtype=np.int64) + 1) if n > 1 else np.ones((1, 1), np.int64)
    return S.shape == (n, n) and bool(np.array_equal(S @ S.T, want))


# -- S-matrices ---------------------------------------------------------------------------------
class TestSMatrix:
    def test_every_order_and_construction_up_to_400(self):
        orders = mx.s_matrix_orders(400)
        assert {7, 15, 31, 63, 127, 255, 11, 19, 23, 43, 35, 143, 323} <= set(orders)
        assert not {5, 9, 13, 17, 21, 25, 33, 37, 41, 45, 198} & set(orders)
        seen = set()
        for n in orders:
            for c in mx.constructions(n):
                S = mx.s_matrix(n, construction=c)
                assert S.dtype == np.uint8 and S.shape == (n, n)
                assert defining_property(S), (n, c)
                seen.add(c)
        assert seen == set(mx.CONSTRUCTIONS)

    @pytest.mark.parametrize("n", [15, 35, 143, 323])
    def test_twin_prime_orders(self, n):
        assert "twin-prime" in mx.constructions(n)
        assert defining_property(mx.s_matrix(n, construction="twin-prime"))

    def test_row_weight_and_bool_dtype(self):
        S = mx.s_matrix(63, dtype=bool)
        assert S.dtype == bool
        assert (S.sum(axis=1) == 32).all()

    def test_negative_control_one_flipped_entry(self):
        S = mx.s_matrix(31)
        S[3, 5] ^= 1
        assert not defining_property(S)
        assert not mx.is_s_matrix(S)
        with pytest.raises(AcquisitionError, match="not an S-matrix"):
            mx.s_inverse(S)

    @pytest.mark.parametrize("n", [3, 7, 11, 15, 35, 191])
    def test_closed_form_inverse(self, n):
        S = mx.s_matrix(n)
        Sinv = mx.s_inverse(S)
        ref = np.linalg.inv(S.astype(np.float64))
        assert np.abs(Sinv - ref).max() <= 10 * n * EPS64 * np.abs(ref).max()
        assert np.abs(Sinv @ S - np.eye(n)).max() <= 10 * n * EPS64

    @pytest.mark.parametrize("n", [5, 9, 13, 198])
    def test_order_without_s_matrix(self, n):
        with pytest.raises(AcquisitionError, match=f"no S-matrix of order {n}.*nearest"):
            mx.s_matrix(n)

    @pytest.mark.parametrize("bad", [0, -3, 1.5, True, "7", mx.MAX_ORDER + 1])
    def test_bad_orders(self, bad):
        with pytest.raises(AcquisitionError):
            mx.s_matrix(bad)

    def test_construction_that_does_not_apply(self):
        with pytest.raises(AcquisitionError, match="has no order"):
            mx.s_matrix(11, construction="sylvester")
        with pytest.raises(AcquisitionError, match="unknown"):
            mx.s_matrix(7, construction="paley")


class TestOrders:
    def test_dome2_leds(self):
        assert mx.best_order(198) == 191
        assert mx.block_orders(198) == [191, 7]

    def test_blocks_cover_every_count(self):
        for lights in range(1, 300):
            blocks = mx.block_orders(lights)
            assert sum(blocks) == lights
            assert blocks[0] == mx.best_order(lights) <= lights
            assert all(mx.constructions(b) for b in blocks)
            # Largest first, and nothing between best_order and lights has a construction.
            assert not any(mx.constructions(k) for k in range(blocks[0] + 1, lights + 1))

    @pytest.mark.parametrize("remainder", ["blocks", "single"])
    def test_pattern_matrix_invertible(self, remainder):
        M = mx.pattern_matrix(198, remainder=remainder)
        assert M.shape == (198, 198)
        assert defining_property(M[:191, :191])
        assert not M[:191, 191:].any() and not M[191:, :191].any()
        if remainder == "single":
            assert np.array_equal(M[191:, 191:], np.eye(7))
        W = mx.unmixing_matrix(M)
        assert np.abs(W @ M - np.eye(198)).max() <= 10 * 198 * EPS64

    @pytest.mark.parametrize("bad", [0, -1, 2.0, None])
    def test_bad_light_counts(self, bad):
        with pytest.raises(AcquisitionError):
            mx.best_order(bad)

    def test_bad_remainder(self):
        with pytest.raises(AcquisitionError, match="remainder"):
            mx.pattern_matrix(10, remainder="drop")


# -- demultiplexing -------------------------------------------------------------------------------
class TestDemultiplex:
    def test_round_trip_any_trailing_shape(self):
        rng = np.random.default_rng(0)
        S = mx.s_matrix(15)
        I = rng.random((15, 3, 4, 5))
        got = mx.demultiplex(S, np.tensordot(S.astype(float), I, axes=1))
        assert got.shape == I.shape and got.dtype == np.float64
        assert np.abs(got - I).max() <= 10 * 15 * EPS64

    def test_float32_captures(self):
        rng = np.random.default_rng(1)
        S = mx.s_matrix(63)
        I = rng.random((63, 100)).astype(np.float32)
        C = (S.astype(np.float64) @ I).astype(np.float32)
        got = mx.demultiplex(S, C)
        assert got.dtype == np.float32
        # Each output sums 63 terms of magnitude <= 32 * 2/64: error <= 63 * 2 * eps32 * max|C| * 2/64.
        assert np.abs(got - I).max() <= 63 * 4 * EPS32 * np.abs(C).max() * 2 / 64 + 8 * EPS32

    def test_general_square_and_overdetermined(self):
        rng = np.random.default_rng(2)
        M = np.eye(12) + (rng.random((12, 12)) < 0.3)
        I = rng.random((12, 40))
        got = mx.demultiplex(M, M @ I)
        ref = np.linalg.solve(M, M @ I)
        assert np.abs(got - ref).max() <= 1e3 * EPS64 * np.linalg.cond(M)
        P = np.vstack([M, rng.random((5, 12))])  # 17 patterns, 12 lights, with noise: least squares
        C = P @ I + 1e-3 * rng.standard_normal((17, 40))
        ref = np.linalg.lstsq(P, C, rcond=None)[0]
        assert np.abs(mx.demultiplex(P, C) - ref).max() <= 1e3 * EPS64 * np.linalg.cond(P)

    def test_block_diagonal_equals_general_inverse(self):
        M = mx.pattern_matrix(26)  # 23 + 3
        assert mx.block_orders(26) == [23, 3]
        ref = np.linalg.inv(M.astype(float))
        assert np.abs(mx.unmixing_matrix(M) - ref).max() <= 1e3 * EPS64

    def test_singular_patterns(self):
        M = mx.s_matrix(7).astype(float)
        M[6] = M[5]
        with pytest.raises(AcquisitionError, match="singular"):
            mx.demultiplex(M, np.ones((7, 3)))
        with pytest.raises(AcquisitionError, match="cannot separate"):
            mx.demultiplex(M[:5], np.ones((5, 3)))
        with pytest.raises(AcquisitionError, match="singular"):
            mx.unmixing_matrix(np.zeros((3, 3)))

    def test_bad_patterns_and_captures(self):
        S = mx.s_matrix(7)
        with pytest.raises(AcquisitionError, match="negative"):
            mx.demultiplex(-S.astype(float), np.ones((7, 2)))
        bad = np.ones((7, 2))
        bad[3, 1] = np.nan
        with pytest.raises(AcquisitionError, match=r"NaN or Inf \(in patterns \[3\]"):
            mx.demultiplex(S, bad)
        with pytest.raises(ShapeError, match="one row per pattern"):
            mx.demultiplex(S, np.ones((6, 2)))
        with pytest.raises(ShapeError):
            mx.demultiplex(np.ones(7), np.ones((7, 2)))

    def test_saturated_captures(self):
        S = mx.s_matrix(7)
        M = mx.pattern_matrix(10)  # blocks 7 + 3
        I = np.random.default_rng(3).random((10, 4))
        C = M.astype(float) @ I
        sat = np.zeros((10, 4), bool)
        sat[8, 2] = True  # a capture of the order-3 block, pixel 2
        with pytest.raises(AcquisitionError, match="1 captured values are saturated"):
            mx.demultiplex(M, C, saturated=sat)
        got = mx.demultiplex(M, C, saturated=sat, on_saturated="nan")
        expect = np.zeros((10, 4), bool)
        expect[7:, 2] = True  # the block's three lights at that pixel, nothing else
        assert np.array_equal(np.isnan(got), expect)
        assert np.abs(got[~expect] - I[~expect]).max() <= 1e3 * EPS64
        assert np.array_equal(mx.demultiplex(M, C, saturated=sat, on_saturated="ignore"), mx.demultiplex(M, C))
        with pytest.raises(ShapeError, match="saturation mask"):
            mx.demultiplex(S, C[:7], saturated=sat)
        with pytest.raises(AcquisitionError, match="on_saturated"):
            mx.demultiplex(M, C, saturated=sat, on_saturated="drop")

    def test_variance_propagation_monte_carlo(self):
        rng = np.random.default_rng(4)
        S = mx.s_matrix(15)
        v = rng.uniform(0.5, 2.0, size=(15, 1))
        trials = 40000
        noise = rng.standard_normal((15, trials)) * np.sqrt(v)
        measured = mx.demultiplex(S, noise).var(axis=1)
        predicted = mx.demultiplexed_variance(S, np.broadcast_to(v, (15, trials)))[:, 0]
        # Relative standard error of a variance estimate: sqrt(2 / trials) = 0.7 %; allow 5 of them.
        assert np.abs(measured / predicted - 1).max() < 5 * np.sqrt(2 / trials)
        assert np.allclose(predicted, (mx.s_inverse(S) ** 2) @ v[:, 0])


# -- gains and the camera -------------------------------------------------------------------------
class TestGain:
    def test_closed_forms(self):
        n = np.array([7, 15, 63, 255])
        assert np.allclose(mx.predicted_gain(n), (n + 1) / (2 * np.sqrt(n)))
        assert np.allclose(mx.predicted_gain(n, photon_to_read=1e12), np.sqrt((n + 1) / (2 * n)), rtol=1e-6)
        assert np.allclose(mx.predicted_gain(n, photon_to_read=(n - 1) / (n + 1)), 1.0)
        with pytest.raises(AcquisitionError):
            mx.predicted_gain(7, photon_to_read=-1.0)

    def _measure(self, cam, M, electrons, pixels=20000, seed=0):
        gen = np.random.default_rng(seed)
        n = M.shape[1]
        L = np.full((n, pixels), electrons / cam.flux, np.float32)
        single = mx.acquire(cam, L, exposure=1.0, rng=gen)
        mux = mx.acquire(cam, L, M=M, exposure=1.0, rng=gen)
        return float(np.std(single.values - L) / np.std(mx.demultiplex(M, mux) - L))

    def test_signal_independent_gain(self):
        cam = mx.Camera(read_noise=20, shot_noise=False)
        g = self._measure(cam, mx.s_matrix(15), 100)
        # 15 x 20000 samples per std: relative standard error ~ 0.1 %; 2 % is many of them.
        assert abs(g / mx.predicted_gain(15) - 1) < 0.02
        # Negative control: single-light "patterns" gain nothing.
        assert abs(self._measure(cam, np.eye(15), 100) - 1) < 0.02

    def test_photon_limited_multiplexing_loses(self):
        cam = mx.Camera(read_noise=2, full_well=1e8, bits=24)
        chi = 1e4 / cam.floor_variance
        g = self._measure(cam, mx.s_matrix(63), 1e4)
        assert g < 1
        assert abs(g / mx.predicted_gain(63, photon_to_read=chi) - 1) < 0.03


class TestCamera:
    def test_seeded_and_shaped(self):
        cam = mx.Camera()
        L = np.random.default_rng(0).random((7, 3, 5)).astype(np.float32)
        a = mx.acquire(cam, L, M=mx.s_matrix(7), rng=42)
        b = mx.acquire(cam, L, M=mx.s_matrix(7), rng=42)
        assert np.array_equal(a.values, b.values)
        assert a.values.shape == (7, 3, 5) and a.values.dtype == np.float32 and a.exposure.shape == (7,)
        assert a.time == pytest.approx(a.exposure.sum())
        assert not np.array_equal(a.values, mx.acquire(cam, L, M=mx.s_matrix(7), rng=43).values)

    def test_unbiased_and_variance_model(self):
        cam = mx.Camera(read_noise=8)
        t, electrons, N = 0.01, 400.0, 200000
        L = np.full((1, N), electrons / (cam.flux * t), np.float32)
        cap = mx.simulate(cam, L, t, rng=1)
        sd = np.sqrt(cam.floor_variance + electrons) / (cam.flux * t)
        assert abs(cap.values.mean() - L[0, 0]) < 5 * sd / np.sqrt(N)
        assert abs(cap.values.var() / sd**2 - 1) < 5 * np.sqrt(2 / N)
        assert abs(cap.variance.mean() / sd**2 - 1) < 0.01  # the model's own estimate
        assert not cap.saturated.any()

    def test_auto_exposure_fills_but_does_not_saturate(self):
        cam = mx.Camera()
        L = np.random.default_rng(2).random((11, 5000)).astype(np.float32)
        t = mx.auto_exposure(cam, L)
        assert np.allclose(cam.flux * t * L.max(axis=1), 0.9 * cam.full_well)
        assert not mx.acquire(cam, L, M=mx.s_matrix(11), rng=0).saturated.any()

    def test_saturation_is_flagged_and_clipped(self):
        cam = mx.Camera()
        L = np.ones((3, 10), np.float32)
        t = 10 * cam.full_well / cam.flux
        cap = mx.simulate(cam, L, t, rng=0)
        assert cap.saturated.all()
        assert np.allclose(cap.values, cam.full_well / (cam.flux * t), rtol=1e-3)
        with pytest.raises(AcquisitionError, match="saturated"):
            mx.demultiplex(np.eye(3), cap)

    def test_hdr_bracket(self):
        cam = mx.Camera()
        # Four decades of dynamic range in one image; one bracket of 4 exposures x 10 apart.
        L = np.logspace(-4, 0, 2000, dtype=np.float32)[None]
        base = cam.full_well / cam.flux
        bracket = base * np.array([0.5, 5, 50, 500])
        cap = mx.acquire(cam, L, bracket=bracket, rng=3)
        assert cap.exposure.shape == (1, 4) and cap.time == pytest.approx(bracket.sum())
        assert not cap.saturated.any()
        rel = np.abs(cap.values - L) / L
        assert np.median(rel) < 0.02
        # Negative control: the shortest exposure alone loses the dark end in read noise.
        short = mx.simulate(cam, L, bracket[0], rng=3)
        assert np.median(np.abs(short.values - L)[0, :500] / L[0, :500]) > 10 * np.median(rel[0, :500])

    def test_bad_input(self):
        cam = mx.Camera()
        with pytest.raises(AcquisitionError, match="NaN"):
            mx.simulate(cam, np.array([[np.nan, 1.0]]), 1.0)
        with pytest.raises(AcquisitionError, match="negative"):
            mx.simulate(cam, np.array([[-1.0, 1.0]]), 1.0)
        with pytest.raises(AcquisitionError, match="dark"):
            mx.auto_exposure(cam, np.zeros((2, 3)))
        with pytest.raises(AcquisitionError, match="positive"):
            mx.simulate(cam, np.ones((2, 3)), 0.0)
        with pytest.raises(ShapeError):
            mx.simulate(cam, np.ones((2, 3)), [1.0, 2.0, 3.0])
        with pytest.raises(ShapeError, match="does not fit"):
            mx.acquire(cam, np.ones((5, 3)), M=mx.s_matrix(7))
        with pytest.raises(AcquisitionError):
            mx.Camera(full_well=-1)
        with pytest.raises(AcquisitionError):
            mx.Camera(bits=40)
        assert issubclass(AcquisitionError, LinbtfError) and issubclass(AcquisitionError, ValueError)


# -- denoising ------------------------------------------------------------------------------------
def _orthonormal(n, k, seed=0):
    Q, _ = np.linalg.qr(np.random.default_rng(seed).standard_normal((n, k)))
    return Q


class TestDenoise:
    def test_project_is_the_orthogonal_projection(self):
        U = _orthonormal(300, 20).astype(np.float32)
        B = np.random.default_rng(1).standard_normal((300, 7, 6)).astype(np.float32)
        got = mx.denoise(U, B, method="project")
        U64 = U.astype(np.float64)
        ref = (U64 @ (U64.T @ B.reshape(300, -1))).reshape(B.shape)
        assert got.shape == B.shape
        assert np.abs(got - ref).max() <= 300 * 4 * EPS32 * np.abs(B).max()

    def test_removes_noise_outside_span_only(self):
        rng = np.random.default_rng(2)
        U = _orthonormal(200, 10)
        clean = U @ rng.standard_normal((10, 500))
        perp = rng.standard_normal((200, 500))
        perp -= U @ (U.T @ perp)
        got = mx.denoise(U, (clean + perp).astype(np.float32), method="project")
        assert np.abs(got - clean).max() <= 200 * 8 * EPS32 * np.abs(clean + perp).max()

    def test_shrinkage_beats_projection(self):
        rng = np.random.default_rng(3)
        n, k, m, sigma = 400, 60, 2000, 0.3
        U = _orthonormal(n, k, 4)
        S = 10.0 * 0.85 ** np.arange(k)  # decaying spectrum: weak directions are mostly noise
        clean = U @ (S[:, None] * rng.standard_normal((k, m)) / np.sqrt(m)) * np.sqrt(m)
        noisy = (clean + sigma * rng.standard_normal((n, m))).astype(np.float32)

        def err(D):
            return np.linalg.norm(D - clean) / np.linalg.norm(clean)

        e_proj = err(mx.denoise(U, noisy, method="project"))
        e_shrink = err(mx.denoise(U, noisy, method="shrink", noise_var="estimate"))  # from the residual
        e_wiener = err(mx.denoise(U, noisy, method="wiener", S=S, noise_var=sigma**2))
        assert e_shrink < 0.8 * e_proj and e_wiener < 0.8 * e_proj
        # Negative control: without noise the shrinkage is the projection.
        assert np.allclose(
            mx.denoise(U, noisy, method="shrink", noise_var=0.0), mx.denoise(U, noisy, method="project"), atol=1e-5
        )

    def test_noise_estimate_from_residual(self):
        rng = np.random.default_rng(5)
        U = _orthonormal(500, 5)
        noise = 0.1 * rng.standard_normal((500, 400)).astype(np.float32)
        # Pure noise: the residual estimate finds it, and every coefficient is shrunk almost to zero.
        assert np.linalg.norm(mx.denoise(U, noise, method="shrink", noise_var="estimate")) < 0.2 * np.linalg.norm(
            mx.denoise(U, noise, method="project")
        )

    def test_basis_object(self):
        from linbtf.basis import Basis
        from linbtf.sampling import Sampling

        d = np.tile([[0.0, 0.0, 1.0]], (50, 1))
        samp = Sampling(d, d)
        U = _orthonormal(50, 4)
        basis = Basis(U, np.array([4.0, 3, 2, 1]), samp, channel="Y", color_model="yuv")
        B = np.random.default_rng(6).standard_normal((50, 30)).astype(np.float32)
        assert np.allclose(
            mx.denoise(basis, B, method="wiener", noise_var=0.1),
            mx.denoise(U, B, method="wiener", S=basis.S, noise_var=0.1),
        )

    def test_bad_input(self):
        U = _orthonormal(30, 4)
        B = np.ones((30, 5), np.float32)
        with pytest.raises(AcquisitionError, match="unknown denoising"):
            mx.denoise(U, B, method="median")
        with pytest.raises(AcquisitionError, match="needs the basis' singular values"):
            mx.denoise(U, B, method="wiener", noise_var=0.1)
        for method in ("auto", "shrink", "wiener"):  # no default that can lose to the input
            with pytest.raises(AcquisitionError, match="needs the noise variance.*demultiplexed_variance"):
                mx.denoise(U, B, method=method)
        with pytest.raises(AcquisitionError, match="'estimate'"):
            mx.denoise(U, B, noise_var="guess")
        with pytest.raises(ShapeError):
            mx.denoise(U, np.ones((29, 5)))
        B[2, 3] = np.nan
        with pytest.raises(AcquisitionError, match="NaN"):
            mx.denoise(U, B)
        with pytest.raises(ShapeError, match="noise_var"):
            mx.denoise(U, np.ones((30, 5)), method="shrink", noise_var=np.ones(7))
        with pytest.raises(AcquisitionError, match="spans everything"):
            mx.denoise(_orthonormal(4, 4), np.ones((4, 3)), method="shrink", noise_var="estimate")


class TestAuto:
    """denoise(method="auto"): never worse than the demultiplexed input, projection's gain where the basis fits."""

    @staticmethod
    def _mux(T, sigma, seed):
        """Demultiplexed T (lights x texels) under its S-matrix with Gaussian capture noise, and its variance."""
        gen = np.random.default_rng(seed)
        S = mx.s_matrix(T.shape[0])
        D = mx.demultiplex(S, S @ T + sigma * gen.standard_normal(T.shape))
        return D, mx.demultiplexed_variance(S, np.full(T.shape, sigma**2))

    def test_inside_the_span_keeps_the_shrinkage_gain(self):
        rng = np.random.default_rng(0)
        U = _orthonormal(63, 8, seed=3)
        T = U @ (rng.standard_normal((8, 2000)) * np.geomspace(4, 0.5, 8)[:, None]) + 5 * U[:, :1]
        D, V = self._mux(T, 0.3, 1)
        err = lambda X: np.linalg.norm(X - T) / np.linalg.norm(T)  # noqa: E731 - a one-line formula beside its use
        shrink, auto = (
            err(mx.denoise(U, D, method="shrink", noise_var=V)),
            err(mx.denoise(U, D, method="auto", noise_var=V)),
        )
        assert shrink < 0.5 * err(D)  # the gain to keep
        assert auto <= 1.05 * shrink
        # the estimated noise: the basis fits everywhere, so the estimate is the noise itself
        assert err(mx.denoise(U, D, noise_var="estimate")) <= 1.1 * shrink

    def test_outside_the_span_never_worse_than_the_input(self):
        rng = np.random.default_rng(1)
        U = _orthonormal(63, 8, seed=4)
        misfit = 0.6 * rng.standard_normal((63, 2000))
        T = U @ rng.standard_normal((8, 2000)) + misfit * (np.arange(2000) < 1000)  # half the texels misfit
        D, V = self._mux(T, 0.3, 2)
        err = lambda X: np.linalg.norm(X - T) / np.linalg.norm(T)  # noqa: E731 - a one-line formula beside its use
        auto, info = mx.denoise(U, D, noise_var=V, return_info=True)
        assert err(mx.denoise(U, D, method="project")) > 2 * err(D)  # the failure auto must avoid
        assert err(auto) <= 1.01 * err(D)
        # where the basis fits (second half) it still denoises
        half = slice(1000, None)
        assert np.linalg.norm((auto - T)[:, half]) < 0.7 * np.linalg.norm((D - T)[:, half])
        # it keeps nearly all of the misfit half's residual and little of the noise half's
        assert 0.4 < info["mean_kept"] < 0.6

    def test_synthetic_database(self, small_sampling):
        """Linear Y of synthetic materials, each denoised by a basis of the others: never worse than demuxed."""
        from linbtf.synth import material

        lights, views = small_sampling.grid
        Y = {
            f"{kind}-{i}": material(kind, 8, sampling=small_sampling, rng=i)
            .to_color_model("yuv")
            .matrix("Y")
            .astype(np.float64)
            for kind in ("wood", "leather", "fabric")
            for i in range(2)
        }
        for name, B in Y.items():
            others = np.hstack([b for nm, b in Y.items() if nm != name])
            U = np.linalg.svd(others, full_matrices=False)[0][:, :16]
            Tv = B.reshape(views, lights, -1)
            sigma = 0.05 * B.mean()
            parts = [self._mux(Tv[v], sigma, v) for v in range(views)]
            D = np.concatenate([p[0] for p in parts])  # rows light + lights * view, as B
            V = np.concatenate([p[1] for p in parts])
            e_dem = np.linalg.norm(D - B)
            assert np.linalg.norm(mx.denoise(U, D, noise_var=V) - B) <= 1.01 * e_dem, name

    def test_psm_in_the_setting_of_issue_15(self):
        """Every psm object: linear Y, 11 lights, order 11, 5 % noise, basis of the other five objects."""
        from linbtf.experiments.multiplex import denoising_table
        from linbtf.io.psm import default_folder

        folder = default_folder()
        if folder is None:
            pytest.skip("psm photographs not found (shared/data/psm beside the repository)")
        table = denoising_table(folder, ks=(6, 3), noise=0.05, rng=0)["objects"]
        assert len(table) == 6
        for name, e in table.items():
            for k in (6, 3):
                assert e[f"auto k={k}"] <= 1.01 * e["demultiplexed"], (name, k)
            assert e["project k=3"] > 2 * e["demultiplexed"]  # negative control: the setting is a hard one
        # why denoise() wants the noise variance: estimated from the data, it loses to the input on most objects
        assert sum(e["auto k=3, estimated noise"] > 1.2 * e["demultiplexed"] for e in table.values()) >= 3

    def test_refusals(self):
        from linbtf.basis import Basis
        from linbtf.sampling import Sampling

        U = _orthonormal(30, 4)
        samp = Sampling.tensor(np.tile([[0, 0, 1.0]], (30, 1)) * [1, 1, 1], np.array([[0, 0, 1.0]]))
        log_basis = Basis(U, np.ones(4), samp, channel="logY", color_model="ubo2014")
        B = np.ones((30, 5), np.float32)
        with pytest.raises(AcquisitionError, match="codes 'logY'"):
            mx.denoise(log_basis, B, channel="Y")
        assert mx.denoise(log_basis, B, channel="logY", noise_var=0.1).shape == B.shape  # its own channel: fine
        with pytest.raises(AcquisitionError, match="block"):
            mx.denoise(U, B, block=0)


def test_capture_views_is_the_capture_loop():
    cam = mx.Camera()
    rng = np.random.default_rng(0)
    I = rng.uniform(0.01, 0.02, (3, 7, 40)).astype(np.float32)
    M = mx.s_matrix(7)
    est, var, sat, expo, total = mx.capture_views(cam, I, M=M, scale=0.5, rng=5)
    gen = np.random.default_rng(5)
    caps = [mx.acquire(cam, I[v], M=M, scale=0.5, rng=gen) for v in range(3)]
    assert np.array_equal(est, np.stack([mx.demultiplex(M, c, on_saturated="ignore") for c in caps]))
    assert np.array_equal(var, np.stack([mx.demultiplexed_variance(M, c.variance) for c in caps]))
    assert total == pytest.approx(sum(c.time for c in caps)) and expo.shape == (3, 7) and not sat.any()
    raw = mx.capture_views(cam, I, M=M, scale=0.5, demux=False, rng=5)[0]
    assert np.array_equal(raw, np.stack([c.values for c in caps]))
    with pytest.raises(AcquisitionError, match="whole numbers"):
        mx.capture_views(cam, I, M=M, scale=1.5)


# -- experiment and CLI ---------------------------------------------------------------------------
from linbtf.io.psm import default_folder  # noqa: E402  (the one place that finds shared/data/psm)

PSM = default_folder()


class TestExperiment:
    def test_time_to_error(self):
        from linbtf.experiments.multiplex import time_to_error

        # error = 1 / sqrt(t): reaching 0.5 takes t = 4, exactly on the log-log line.
        t = [1.0, 16.0, 0.25]
        e = [1 / np.sqrt(x) for x in t]
        assert time_to_error(t, e, 0.5) == pytest.approx(4.0)
        assert time_to_error(t, e, 0.1) is None  # never reached
        assert time_to_error(t, e, 5.0) == pytest.approx(0.25)  # reached at the shortest time

    def test_noise_gain_part(self):
        from linbtf.experiments.multiplex import measured_gain

        g = measured_gain(orders=(7, 15), pixels=4000, chis=(0.01, 100.0))
        for n in ("7", "15"):
            e = g["signal_independent"][n]
            assert abs(e["measured"] / e["predicted"] - 1) < 0.05
            p = g["photon"][n]
            assert p["measured"][-1] < 1 < p["measured"][0]

    def test_former_seed_keyword(self):
        """seed= still works (a DeprecationWarning naming rng=) and means what rng= means; junk is refused."""
        from linbtf.errors import ArgumentError
        from linbtf.experiments.multiplex import measured_gain

        opts = {"pixels": 500, "chis": (1.0,)}
        with pytest.warns(DeprecationWarning, match="use rng="):
            old = measured_gain(orders=(7,), seed=3, **opts)
        assert old == measured_gain(orders=(7,), rng=3, **opts)
        assert old != measured_gain(orders=(7,), rng=4, **opts)  # negative control: the seed matters
        with pytest.raises(ArgumentError):
            measured_gain(orders=(7,), rng="three", **opts)

    def test_run_tiny(self, tmp_path):
        from linbtf.experiments import multiplex

        res = multiplex.run(
            tmp_path,
            kinds=("wood", "leather"),
            per_kind=2,
            size=6,
            turns=1,
            rank=16,
            k=24,
            scales=(1.0, 0.1),
            orders=(7,),
            psm=tmp_path / "no-psm",
            progress=False,
        )
        for f in ("results.json", "gain.png", "time.png", "figure6.png", "report.html"):
            assert (tmp_path / f).is_file()
        mats = res["acquisition_time"]["materials"]
        assert len(mats) == 4 and res["acquisition_time"]["blocks"] == [191, 7]
        for e in mats.values():
            # Multiplexing exposes each capture for about 2/(n+1) of a single light's time.
            ratio = np.asarray(e["time"]["multiplexed"]) / np.asarray(e["time"]["single"])
            assert (ratio < 0.1).all()
            assert e["error"]["single"][0] < e["error"]["single"][1]  # longer exposure, less noise
        assert "skipped" in res["real_photographs"]

    @pytest.mark.skipif(PSM is None, reason="the psm photographs (shared/data/psm) are not here")
    def test_real_photographs(self):
        from linbtf.experiments.multiplex import real_photographs

        r = real_photographs(PSM, objects=("cat", "gray", "owl"), scales=(1.0, 1 / 64))
        assert r["lights"] == 11
        for e in r["objects"].values():
            err = e["error"]
            # at the short exposure, denoising must help the demultiplexed images
            assert err["multiplexed+project"][1] < err["multiplexed"][1]


class TestCli:
    def run(self, *argv):
        from linbtf.cli import main

        return main([str(a) for a in argv])

    def test_pattern(self, tmp_path, capsys):
        assert self.run("multiplex", "pattern", 198, "-o", tmp_path / "p.npy", "--json") == 0
        info = __import__("json").loads(capsys.readouterr().out)
        assert info["blocks"] == [191, 7]
        assert np.array_equal(np.load(tmp_path / "p.npy"), mx.pattern_matrix(198))
        assert self.run("multiplex", "pattern", 10, "-o", tmp_path / "p.txt") == 0
        assert "blocks 7 + 3" in capsys.readouterr().out  # human text by default
        assert np.array_equal(np.loadtxt(tmp_path / "p.txt"), mx.pattern_matrix(10))
        with pytest.raises(SystemExit) as exc:
            self.run("multiplex", "pattern", 0)
        assert exc.value.code == 2

    def test_simulate_and_demux(self, tmp_path, capsys):
        import json

        import linbtf
        from linbtf.basis import Basis
        from linbtf.sampling import dome2

        btf = linbtf.synth.material("wood", 6, sampling=dome2(1), rng=0)
        linbtf.io.write(tmp_path / "w.npz", btf)
        assert (
            self.run(
                "multiplex", "simulate", tmp_path / "w.npz", "-o", tmp_path / "c.npz", "--scale", "0.2", "-q", "--json"
            )
            == 0
        )
        sim = json.loads(capsys.readouterr().out)
        assert sim["lights"] == 198 and sim["views"] == 11 and sim["saturated"] == 0 and sim["channel"] == "Y"
        assert self.run("multiplex", "demux", tmp_path / "c.npz", "-o", tmp_path / "d.npz", "--json") == 0
        dem = json.loads(capsys.readouterr().out)
        images = np.load(tmp_path / "d.npz")["images"]
        assert images.shape == (btf.n, btf.m)
        Y = btf.to_color_model("yuv").matrix("Y").astype(np.float64)
        assert dem["relative_error"] == pytest.approx(np.linalg.norm(images - Y) / np.linalg.norm(Y), rel=1e-5)
        # the error is the noise the camera model predicts: squared error = summed demultiplexed variance
        f = np.load(tmp_path / "c.npz")
        V = mx.demultiplexed_variance(f["patterns"], f["variance"])
        assert dem["relative_error"] ** 2 == pytest.approx(V.sum() / np.sum(Y**2), rel=0.1)
        # denoised by default with auto: never worse than the demultiplexed images
        lin = linbtf.fit(btf.to_color_model("yuv"), 8, channel="Y", color_model="yuv", method="exact")["Y"]
        linbtf.io.write(tmp_path / "bY.npz", Basis(lin.U, lin.S, btf.sampling, channel="Y", color_model="yuv"))
        assert (
            self.run(
                "multiplex",
                "demux",
                tmp_path / "c.npz",
                "-o",
                tmp_path / "e.npz",
                "--basis",
                tmp_path / "bY.npz",
                "--json",
            )
            == 0
        )
        den = json.loads(capsys.readouterr().out)
        assert den["denoised"]["method"] == "auto" and den["relative_error"] <= 1.01 * dem["relative_error"]
        # against the truth: relative error, PSNR and RMSE / PSNR of log Y, of the input and of the output,
        # each recomputed here from the written images (independently of the CLI's helper)
        from linbtf.color import EPS

        def errors(A):
            lt, la = np.log(np.maximum(Y, 0) + EPS), np.log(np.maximum(A, 0) + EPS)
            return {
                "relative_error": np.linalg.norm(A - Y) / np.linalg.norm(Y),
                "psnr_db": 10 * np.log10(np.ptp(Y) ** 2 / np.mean((A - Y) ** 2)),
                "rmse_log": np.sqrt(np.mean((la - lt) ** 2)),
                "psnr_log_db": 10 * np.log10(np.ptp(lt) ** 2 / np.mean((la - lt) ** 2)),
            }

        denoised = np.load(tmp_path / "e.npz")["images"].astype(np.float64)
        for stage, A in (("demultiplexed", images.astype(np.float64)), ("denoised", denoised)):
            for key, want in errors(A).items():
                assert den["against_truth"][stage][key] == pytest.approx(want, rel=1e-4), (stage, key)
        assert den["against_truth"]["demultiplexed"] == pytest.approx(dem["against_truth"]["demultiplexed"])
        assert "denoised" not in dem["against_truth"]
        got = den["against_truth"]
        # denoising never made it worse, in log Y as well (and it changed something: the control)
        assert got["denoised"]["rmse_log"] <= 1.01 * got["demultiplexed"]["rmse_log"]
        assert got["denoised"]["psnr_log_db"] >= got["demultiplexed"]["psnr_log_db"] - 0.1
        assert got["denoised"]["rmse_log"] != got["demultiplexed"]["rmse_log"]
        assert (
            self.run(
                "multiplex", "demux", tmp_path / "c.npz", "-o", tmp_path / "e2.npz", "--basis", tmp_path / "bY.npz"
            )
            == 0
        )
        text = capsys.readouterr().out
        assert "RMSE and PSNR (dB) of log Y" in text and "demultiplexed" in text and "denoised (auto)" in text
        # a log Y basis for linear captures: refused, one line
        logb = linbtf.fit(btf, 8, channel="logY", method="exact")["logY"]
        linbtf.io.write(tmp_path / "bL.npz", Basis(logb.U, logb.S, btf.sampling, channel="logY"))
        assert (
            self.run("multiplex", "demux", tmp_path / "c.npz", "-o", tmp_path / "x.npz", "--basis", tmp_path / "bL.npz")
            == 2
        )
        assert "codes 'logY'" in capsys.readouterr().err
        assert self.run("multiplex", "demux", tmp_path / "c.npz", "-o", tmp_path / "x.npz", "--denoise", "shrink") == 2
        assert "needs --basis" in capsys.readouterr().err
        assert self.run("multiplex", "demux", tmp_path / "w.npz", "-o", tmp_path / "x.npz") == 2


def test_demo_section(tmp_path):
    from linbtf.demo import _multiplex_section
    from linbtf.report import Report
    from linbtf.sampling import preset
    from linbtf.synth import iter_database

    samp = preset("ubo2003")
    mats = list(iter_database(kinds=("wood", "leather"), per_kind=1, size=6, sampling=samp, rng=0))
    rep = Report("t")
    out = _multiplex_section(rep, tmp_path, mats, samp, views=2, k=8)
    assert out["material"] == "leather-00" and out["blocks"] == [79, 1, 1]
    assert (tmp_path / "multiplex.png").read_bytes()[:4] == b"\x89PNG"
    assert out["time_seconds"]["multiplexed"] < 0.2 * out["time_seconds"]["single"]
    err = out["relative_error"]
    assert err["multiplexed+shrink"] < err["multiplexed"] and err["multiplexed+project"] < err["multiplexed"]
    assert "Multiplexed acquisition" in rep.render()


def test_frame_averaging():
    cam = mx.Camera()
    L = np.full((3, 50000), 0.01, np.float32)
    one = mx.acquire(cam, L, exposure=1e-3, rng=0)
    four = mx.acquire(cam, L, exposure=1e-3, frames=4, rng=0)
    assert four.frames == 4 and four.time == pytest.approx(4 * one.time)
    # Variance of a 4-frame mean: a quarter (relative standard error of each estimate ~ 0.4 %).
    assert np.var(four.values - L) / np.var(one.values - L) == pytest.approx(0.25, rel=0.03)
    assert four.variance.mean() == pytest.approx(one.variance.mean() / 4, rel=0.01)
    with pytest.raises(AcquisitionError, match="frames"):
        mx.acquire(cam, L, frames=0)
