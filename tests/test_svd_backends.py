"""The fast truncated-SVD backends against the exact SVD (issue 3).

Comparisons are mostly sign-free: the error of U S V^T against Eckart-Young's optimum
from the exact spectrum, and orthonormality; tolerances come from float32.
"""

import numpy as np
import pytest

import linbtf
from linbtf.errors import ArgumentError
from linbtf.linalg import choose_method, relative_error, truncated_svd

F32 = np.finfo(np.float32).eps
N, M = 420, 3000
FAST = ("gram", "randomized", "krylov", "empca", "auto")


def _prescribed(spectrum, seed=0, shape=(N, M)):
    rng = np.random.default_rng(seed)
    n, m = shape
    U, _ = np.linalg.qr(rng.standard_normal((n, len(spectrum))))
    V, _ = np.linalg.qr(rng.standard_normal((m, len(spectrum))))
    B = ((U * spectrum) @ V.T).astype(np.float32)
    # the optimum of the float32 matrix actually tested, from its exact float64 spectrum
    s = np.linalg.svd(B.astype(np.float64), compute_uv=False)
    return B, s


SPECTRA = {
    # decays to 1e-3 sigma_1 over the matrix: well above the float32 floor
    "fast": np.exp(-np.arange(N) / 60.0),
    "slow": 1 / np.sqrt(np.arange(1, N + 1)),
    "flat-tail": np.r_[np.logspace(0, -1.5, 100), np.full(N - 100, 10**-1.5)],
}


@pytest.fixture(scope="module", params=sorted(SPECTRA))
def matrix(request):
    return request.param, *_prescribed(SPECTRA[request.param])


def _optimum(s, k):
    return np.sqrt(np.sum(s[k:] ** 2) / np.sum(s**2))


@pytest.mark.parametrize("k", [16, 64, 256])
@pytest.mark.parametrize("method", FAST)
def test_within_one_percent_of_eckart_young(matrix, method, k):
    name, B, s = matrix
    res = truncated_svd(B, k, method=method, rng=3)
    U, S, V = res
    info = res.info
    assert U.dtype == S.dtype == V.dtype == np.float32
    assert U.shape == (N, k) and S.shape == (k,) and V.shape == (M, k)
    err = relative_error(B, U, S, V)
    assert err <= 1.01 * _optimum(s, k), f"{name}: {method} {info}"
    np.testing.assert_allclose(U.T @ U, np.eye(k), atol=1e-5)
    np.testing.assert_allclose(V.T @ V, np.eye(k), atol=1e-5)
    assert np.all(np.diff(S) <= 1e-6 * S[0])
    if info.method != "exact":
        np.testing.assert_allclose(S[: k // 2], s[: k // 2], rtol=2e-2)


def test_negative_control_no_power_iterations():
    B, s = _prescribed(SPECTRA["slow"])
    for k in (16, 64):
        U, S, V = truncated_svd(B, k, method="randomized", power_iters=0, rng=3)
        assert relative_error(B, U, S, V) > 1.01 * _optimum(s, k)


def test_negative_control_one_em_iteration():
    B, s = _prescribed(SPECTRA["slow"])
    U, S, V = truncated_svd(B, 64, method="empca", max_iter=1, rng=3)
    assert relative_error(B, U, S, V) > 1.01 * _optimum(s, 64)


@pytest.mark.parametrize("k", [16, 64, 256])
@pytest.mark.parametrize("method", FAST)
def test_synthetic_btf(btf_logy, method, k):
    B, s = btf_logy
    U, S, V = truncated_svd(B, k, method=method, rng=1)
    assert relative_error(B, U, S, V) <= 1.01 * _optimum(s, k)
    np.testing.assert_allclose(U.T @ U, np.eye(k), atol=1e-5)
    np.testing.assert_allclose(V.T @ V, np.eye(k), atol=1e-5)


@pytest.fixture(scope="module")
def btf_logy():
    btf = linbtf.synth.material("leather", 24, sampling="ubo2003", rng=2)
    B = np.ascontiguousarray(btf.to_color_model("ubo2014").matrix("logY"))  # 6561 x 576: tall
    return B, np.linalg.svd(B.astype(np.float64), compute_uv=False)


def test_deterministic_for_a_seed():
    B, _ = _prescribed(SPECTRA["slow"])
    a = truncated_svd(B, 20, method="randomized", rng=7)
    b = truncated_svd(B, 20, method="randomized", rng=np.random.default_rng(7))
    c = truncated_svd(B, 20, method="randomized", rng=8)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a[0], c[0])


def test_tall_matrix_is_transposed_consistently():
    B, s = _prescribed(SPECTRA["fast"])
    U, S, V = truncated_svd(np.ascontiguousarray(B.T), 30, method="randomized", rng=0)
    assert U.shape == (M, 30) and V.shape == (N, 30)
    assert relative_error(B.T, U, S, V) <= 1.01 * _optimum(s, 30)


@pytest.mark.parametrize("method", ["exact", "gram", "randomized", "empca"])
def test_signs_follow_svd_flip_and_match_the_exact_svd(method):
    """Every method returns the same factors element by element: U's largest |entry| positive per column."""
    B, s = _prescribed(0.8 ** np.arange(N))  # relative gaps of 20 %: well-determined vectors
    k = 12
    U, S, V = truncated_svd(B, k, method=method, rng=5)
    rows = np.argmax(np.abs(U), axis=0)
    assert np.all(U[rows, np.arange(k)] > 0)
    Ur, Sr, Vtr = np.linalg.svd(B.astype(np.float64), full_matrices=False)
    Ur, Vr = linbtf.linalg.svd_flip(Ur[:, :k].copy(), Vtr[:k].T.copy())
    # Singular vector i is determined to about eps_32 / gap_i ~ 1e-6 here; the iterative methods
    # leave a rotation of order (sigma_l / sigma_k)^(2q+1) on top. EM-PCA stops when the error
    # changes by less than 1e-6 of it, which leaves the vectors off by about its square root.
    tol = 1e-3 if method == "empca" else 1e-4
    np.testing.assert_allclose(U, Ur, atol=tol)
    np.testing.assert_allclose(V, Vr, atol=tol)
    # negative control: without the convention, signs differ from the reference somewhere
    assert not np.allclose(U * np.where(np.arange(k) % 2, -1, 1), Ur, atol=tol)


class TestAdaptiveRank:
    @pytest.mark.parametrize("tol", [0.3, 0.1, 0.03])
    def test_meets_tolerance_with_near_minimal_rank(self, tol):
        B, s = _prescribed(SPECTRA["slow"])
        res = truncated_svd(B, tol=tol, rng=0)
        U, S, V = res
        info = res.info
        err = relative_error(B, U, S, V)
        assert err <= tol * (1 + 1e-4)
        minimal = linbtf.linalg.rank_for_error(s, np.sum(s**2), tol)
        assert minimal <= S.size <= 1.1 * minimal + 2
        assert info.error_estimate == pytest.approx(err, rel=1e-3)

    def test_cap(self):
        B, _ = _prescribed(SPECTRA["slow"])
        U, S, V = truncated_svd(B, 10, tol=0.01, rng=0)
        assert S.size == 10 and V.shape == (M, 10)


class TestMissingEntries:
    def test_recovers_low_rank_matrix(self):
        rng = np.random.default_rng(0)
        truth = (rng.standard_normal((200, 5)) @ rng.standard_normal((5, 900))).astype(np.float32)
        mask = rng.random(truth.shape) > 0.3
        observed = np.where(mask, truth, np.nan)
        U, S, V = truncated_svd(observed, 5, method="empca", mask=mask, rng=1, max_iter=2000)
        model = (U * S) @ V.T
        missing = ~mask
        err = np.linalg.norm((model - truth)[missing]) / np.linalg.norm(truth[missing])
        assert err < 1e-3
        # negative control: treating the unmeasured entries as zeros
        U0, S0, V0 = truncated_svd(np.where(mask, truth, 0), 5, method="exact")
        err0 = np.linalg.norm(((U0 * S0) @ V0.T - truth)[missing]) / np.linalg.norm(truth[missing])
        assert err0 > 100 * err

    def test_mask_errors(self):
        B = np.ones((10, 20), np.float32)
        with pytest.raises(linbtf.ShapeError, match="mask shape"):
            truncated_svd(B, 2, method="empca", mask=np.ones((10, 21), bool))
        with pytest.raises(ArgumentError, match="empca"):
            truncated_svd(B, 2, method="gram", mask=np.ones((10, 20), bool))
        bad = B.copy()
        bad[0, 0] = np.nan
        with pytest.raises(linbtf.errors.NonFiniteError, match="observed entries"):
            truncated_svd(bad, 2, method="empca", mask=np.ones((10, 20), bool))


class TestAuto:
    def test_reports_its_choice(self):
        B, _ = _prescribed(SPECTRA["fast"])
        info = truncated_svd(B, 16, rng=0).info
        assert info.method in ("exact", "gram", "randomized", "krylov") and info.reason

    @pytest.mark.parametrize(
        "shape, k, expect",
        [
            ((100, 200), 90, "exact"),
            ((6561, 65536), 128, "krylov"),
            ((22801, 16384), 512, "krylov"),
            ((600, 10**6), 300, "gram"),
        ],
    )
    def test_choice_regression_pins(self, shape, k, expect):
        """Regression pins of choose_method's current choices (not a check of their optimality:
        benchmarks/svd.py measures that)."""
        assert choose_method(shape, k)[0] == expect

    def test_memory_rules_out_gram(self):
        assert choose_method((600, 10**6), 300, memory=1000)[0] != "gram"

    def test_memory_rules_out_krylov(self):
        # 22,801 x 16,384 at k = 512: the kept long arrays are 22,801 x ~1,023 float32 (93 MB) plus Z_k.
        assert choose_method((22801, 16384), 512)[0] == "krylov"
        assert choose_method((22801, 16384), 512, memory=200 * 2**20)[0] == "krylov"
        assert choose_method((22801, 16384), 512, memory=100 * 2**20)[0] == "randomized"

    def test_bad_options_are_refused_by_name(self):
        B, _ = _prescribed(SPECTRA["fast"])
        for kw, name in [
            ({"power_iters": -1}, "power_iters"),
            ({"power_iters": 1.25}, "power_iters"),
            ({"power_iters": "2"}, "power_iters"),
            ({"oversample": -2}, "oversample"),
            ({"tol": 1.5}, "tol"),
            ({"rng": 1.5}, "rng"),
        ]:
            with pytest.raises(ArgumentError, match=name):
                truncated_svd(B, 5, method="randomized", **kw)


class TestRankDeficient:
    """Data of lower rank than the sketch: the Gram orthonormalisation gives up and Householder takes over."""

    @pytest.mark.parametrize("method", ["randomized", "gram", "empca"])
    def test_rank_deficient_data(self, method):
        rng = np.random.default_rng(1)
        B = (rng.standard_normal((120, 6)) @ rng.standard_normal((6, 900))).astype(np.float32)  # rank 6
        U, S, V = truncated_svd(B, 10, method=method, rng=0)
        np.testing.assert_allclose(U.T @ U, np.eye(10), atol=1e-5)
        np.testing.assert_allclose(V.T @ V, np.eye(10), atol=1e-5)
        s = np.linalg.svd(B.astype(np.float64), compute_uv=False)
        np.testing.assert_allclose(S[:6], s[:6], rtol=1e-5)
        assert np.all(S[6:] <= 1e-5 * s[0])
        assert relative_error(B, U, S, V) < 1e-5


class TestRelativeError:
    def test_expansion_matches_residual_for_any_factors(self, rng):
        B = rng.standard_normal((50, 300)).astype(np.float32)
        U = rng.standard_normal((50, 4))  # not orthonormal
        S = rng.uniform(1, 2, 4)
        Vt = rng.standard_normal((4, 300))
        B64 = B.astype(np.float64)
        direct = np.linalg.norm(B64 - (U * S) @ Vt) / np.linalg.norm(B64)
        assert relative_error(B, U, S, Vt.T) == pytest.approx(direct, rel=1e-10)

    def test_tiny_errors_against_extended_precision(self, rng):
        """The expansion cancels below 1e-6; the error must still match a residual computed in
        80-bit long double (an independent reference), and separate two models 1e-10 apart."""
        B = rng.standard_normal((30, 40))
        U, s, Vt = np.linalg.svd(B, full_matrices=False)
        ld = np.longdouble
        for scale in (0.0, 1e-10):
            S = s * (1 + scale)
            ref = np.sqrt(
                np.sum((B.astype(ld) - (U.astype(ld) * S.astype(ld)) @ Vt.astype(ld)) ** 2) / np.sum(B.astype(ld) ** 2)
            )
            got = relative_error(B, U, S, Vt.T)
            assert abs(got - float(ref)) <= 1e-14
        assert relative_error(B, U, s * (1 + 1e-10), Vt.T) > 5e-11  # negative control: 1e-10 is seen


class TestHalfIterations:
    """An odd number of passes: the range finder may stop after Y = A P with the model A P P^T."""

    def test_every_pass_improves_and_half_steps_count_one_pass(self):
        B, s = _prescribed(SPECTRA["slow"])
        k = 32
        errs = []
        for q in (0, 0.5, 1, 1.5, 2, 2.5):
            res = truncated_svd(B, k, method="randomized", power_iters=q, rng=3)
            U, S, V = res
            assert res.info.passes == 2 * q + 2 and res.info.power_iters == q
            assert isinstance(res.info.power_iters, int) == float(q).is_integer()
            # The factors after a half iteration are as orthonormal as after a whole one.
            np.testing.assert_allclose(U.T @ U, np.eye(k), atol=1e-5)
            np.testing.assert_allclose(V.T @ V, np.eye(k), atol=1e-5)
            err = relative_error(B, U, S, V)
            # The estimate is the returned model's error (its float64 sums against the float32 product).
            assert res.info.error_estimate == pytest.approx(err, rel=1e-3)
            errs.append(err)
        # Each model is at least as good as the one a pass before (to float32 rounding of the products).
        assert all(b <= a * (1 + 1e-4) for a, b in zip(errs, errs[1:])), errs
        # A half iteration is not a whole one: strictly between its neighbours on this slow spectrum.
        assert errs[2] > errs[3] > errs[4]
        assert errs[-1] <= 1.01 * _optimum(s, k)

    def test_half_iteration_singular_values_against_the_exact_ones(self):
        """The singular values converge through the half iterations too: every half step closer."""
        B, s = _prescribed(SPECTRA["fast"])
        dev = [
            np.max(np.abs(truncated_svd(B, 16, method="randomized", power_iters=q, rng=3).S / s[:16] - 1))
            for q in (1, 1.5, 2, 6, 6.5, 8.5)
        ]
        assert dev[0] > dev[1] > dev[2] and dev[3] > dev[4] > dev[5]
        assert dev[5] < 1e-5  # converged: float32 products of a matrix of norm 1
        assert dev[0] > 1e-2  # negative control: one iteration is visibly off on this spectrum

    def test_auto_never_passes_more_than_whole_iterations(self):
        """The automatic stop with the Ys is the whole-iteration rule plus earlier chances to stop."""
        from linbtf.linalg.kernels import converged

        for name in sorted(SPECTRA):
            B, s = _prescribed(SPECTRA[name])
            for k in (16, 64):
                res = truncated_svd(B, k, method="randomized", rng=3)
                hist = res.info.history
                # Replay the whole-iteration rule on the Zs (every other estimate, from the first).
                zs = hist[0::2]
                # Where auto stopped after a Y, the whole-iteration rule had not stopped at any Z so far.
                whole = next((i for i in range(1, len(zs) + 1) if converged(zs[:i])), len(zs) + 1)
                assert res.info.passes <= 2 * (whole - 1) + 2
                U, S, V = res
                assert relative_error(B, U, S, V) <= 1.01 * _optimum(s, k), (name, k, res.info)

    @pytest.mark.parametrize("bad", [1.25, "2", float("nan"), -0.5, True])
    def test_bad_power_iters(self, bad):
        B, _ = _prescribed(SPECTRA["fast"])
        with pytest.raises(ArgumentError, match="power_iters"):
            truncated_svd(B, 4, method="randomized", power_iters=bad)

    def test_adaptive_takes_whole_iterations_only(self):
        B, _ = _prescribed(SPECTRA["fast"])
        with pytest.raises(ArgumentError, match="whole power iterations"):
            truncated_svd(B, tol=0.1, power_iters=1.5)


class TestKrylov:
    """The block Krylov method: its kept Zs give the Rayleigh-Ritz model without another pass."""

    def test_negative_control_one_block(self):
        B, s = _prescribed(SPECTRA["slow"])
        U, S, V = truncated_svd(B, 64, method="krylov", power_iters=0, rng=3)
        assert relative_error(B, U, S, V) > 1.01 * _optimum(s, 64)

    def test_more_blocks_never_worse_and_estimate_is_the_error(self):
        B, s = _prescribed(SPECTRA["slow"])
        errs = []
        for q in range(5):
            res = truncated_svd(B, 32, method="krylov", power_iters=q, rng=3)
            assert res.info.passes == 2 * q + 2 and res.info.method == "krylov"
            err = relative_error(B, *res)
            assert res.info.error_estimate == pytest.approx(err, rel=1e-3)
            errs.append(err)
        assert all(b <= a * (1 + 1e-4) for a, b in zip(errs, errs[1:])), errs
        # With blocks as wide as the sketch (b = l = 52 here) and the same seed, the Krylov space holds the
        # simultaneous iteration's: q blocks at least as good as q power iterations.
        si = relative_error(B, *truncated_svd(B, 32, method="randomized", power_iters=2, rng=3))
        assert errs[2] <= si * (1 + 1e-4)

    def test_space_never_outgrows_the_short_side(self):
        B, s = _prescribed(SPECTRA["slow"][:60], shape=(60, 900))
        res = truncated_svd(B, 40, method="krylov", rng=3)  # blocks of 64 > 60: one block, the whole range
        U, S, V = res
        assert relative_error(B, U, S, V) <= (1 + 1e-4) * _optimum(s, 40) + 1e-6
        np.testing.assert_allclose(U.T @ U, np.eye(40), atol=1e-5)

    def test_refusals(self):
        B, _ = _prescribed(SPECTRA["fast"])
        with pytest.raises(ArgumentError, match="whole blocks"):
            truncated_svd(B, 8, method="krylov", power_iters=1.5)
        from linbtf.scale import outofcore

        with pytest.raises(ArgumentError, match="method must be one of"):
            outofcore.svd(B, 8, method="krylov", progress=False)

    def test_on_torch_cpu_equals_numpy(self):
        pytest.importorskip("torch")
        B, s = _prescribed(SPECTRA["slow"])
        a = truncated_svd(B, 32, method="krylov", rng=3)
        b = truncated_svd(B, 32, method="krylov", rng=3, backend="torch")
        assert b.info.passes == a.info.passes
        np.testing.assert_allclose(b.S, a.S, rtol=1e-4)
        assert relative_error(B, *b) <= 1.01 * _optimum(s, 32)
