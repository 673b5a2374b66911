"""Sparse acquisition (linbtf.acquisition.sparse): closed forms, selections, robustness, CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

import linbtf
from linbtf.acquisition import sparse as sp
from linbtf.basis import Basis
from linbtf.errors import AcquisitionError, SamplingError, ShapeError

EPS32 = np.finfo(np.float32).eps


def _orthonormal(rng, n, k):
    Q, _ = np.linalg.qr(rng.standard_normal((n, k)))
    return Q


@pytest.fixture(scope="module")
def problem():
    """A float32 orthonormal basis (n = 150, k = 10), data in its span and data outside it."""
    rng = np.random.default_rng(3)
    n, k, m = 150, 10, 40
    U = _orthonormal(rng, n, k).astype(np.float32)
    X = rng.standard_normal((k, m))
    B_in = (U.astype(np.float64) @ X).astype(np.float32)
    B_out = (B_in + 0.05 * rng.standard_normal((n, m))).astype(np.float32)
    return U, B_in, B_out


def _rel(a, b):
    return float(np.linalg.norm(np.asarray(a, np.float64) - b) / np.linalg.norm(np.asarray(b, np.float64)))


# -- closed forms ---------------------------------------------------------------------------------------


class TestReconstructClosedForms:
    def test_exact_recovery_in_span(self, problem):
        U, B, _ = problem
        for s in (10, 14, 30):
            rows = sp.select(U, s)
            kappa = sp.condition_number(U[rows])
            R = sp.reconstruct(U, rows, B[rows])
            # float32 data and basis: error ~ eps * kappa * a small factor for the products
            assert _rel(R, B) < 50 * EPS32 * kappa

    def test_negative_control_wrong_basis_and_too_few_rows(self, problem):
        U, B, _ = problem
        rng = np.random.default_rng(0)
        other = _orthonormal(rng, *U.shape).astype(np.float32)
        rows = sp.select(U, 20)
        assert _rel(sp.reconstruct(other, rows, B[rows]), B) > 0.3
        # s < k: the minimum-norm solution cannot recover the k coefficients
        rows = sp.select(U, 6)
        assert _rel(sp.reconstruct(U, rows, B[rows]), B) > 0.1

    def test_pinv_equals_lstsq(self, problem):
        U, _, B = problem
        rows = sp.select(U, 25)
        X, *_ = np.linalg.lstsq(U[rows].astype(np.float64), B[rows].astype(np.float64), rcond=None)
        ref = U.astype(np.float64) @ X
        R = sp.reconstruct(U, rows, B[rows], method="pinv")
        assert R.shape == B.shape and R.dtype == np.float32
        assert np.abs(R - ref).max() < 50 * EPS32 * np.abs(ref).max() * sp.condition_number(U[rows])

    def test_tikhonov_closed_form_and_zero_limit(self, problem):
        U, _, B = problem
        rows = sp.select(U, 25)
        A = U[rows].astype(np.float64)
        lam = 0.3
        X = np.linalg.solve(A.T @ A + lam * np.eye(A.shape[1]), A.T @ B[rows].astype(np.float64))
        R = sp.reconstruct(U, rows, B[rows], method="tikhonov", lam=lam)
        assert np.abs(R - U @ X).max() < 100 * EPS32 * np.abs(U @ X).max()
        pinv = sp.reconstruct(U, rows, B[rows], method="pinv")
        R0 = sp.reconstruct(U, rows, B[rows], method="tikhonov", lam=1e-12)
        assert np.abs(R0 - pinv).max() < 100 * EPS32 * np.abs(pinv).max()
        # and lambda = 0.3 is visibly not the pinv (the comparison can tell)
        assert np.abs(R - pinv).max() > 1e-3

    def test_map_equals_posterior_mean(self, problem):
        U, _, B = problem
        rows = sp.select(U, 12)
        A = U[rows].astype(np.float64)
        k = A.shape[1]
        prior = np.linspace(4.0, 0.5, k) ** 2
        noise = 0.01
        post = np.linalg.solve(A.T @ A / noise + np.diag(1 / prior), A.T @ B[rows].astype(np.float64) / noise)
        R = sp.reconstruct(U, rows, B[rows], method="map", noise_var=noise, prior_var=prior)
        assert np.abs(R - U @ post).max() < 200 * EPS32 * np.abs(U @ post).max()
        # a different prior gives a different answer
        R2 = sp.reconstruct(U, rows, B[rows], method="map", noise_var=noise, prior_var=prior[::-1].copy())
        assert np.abs(R2 - R).max() > 1e-3

    def test_map_evidence_recovers_noise(self):
        """Data drawn from the MAP model: maximum marginal likelihood finds the noise variance."""
        rng = np.random.default_rng(5)
        n, k, m, s = 120, 12, 4000, 30
        U = _orthonormal(rng, n, k)
        S = np.geomspace(10, 0.5, k)
        c, noise = 0.7, 0.02
        X = rng.standard_normal((k, m)) * (np.sqrt(c) * S)[:, None]
        rows = np.sort(rng.choice(n, s, replace=False))
        measured = U[rows] @ X + np.sqrt(noise) * rng.standard_normal((s, m))
        R, info = sp.reconstruct(U, rows, measured, method="map", S=S, return_info=True)
        assert info["noise_var"] == pytest.approx(noise, rel=0.1)
        assert info["prior_scale"] == pytest.approx(c, rel=0.1)
        # the posterior mean beats the plain solve on noisy data
        pinv = sp.reconstruct(U, rows, measured, method="pinv")
        assert _rel(R, U @ X) < _rel(pinv, U @ X)

    def test_gcv_and_lcurve_pick_a_sensible_lambda(self):
        rng = np.random.default_rng(8)
        n, k, m, s = 200, 40, 300, 45
        U = _orthonormal(rng, n, k)
        X = rng.standard_normal((k, m)) * np.geomspace(5, 0.05, k)[:, None]
        B = U @ X
        rows = sp.select(U, s)
        noisy = B[rows] + 0.05 * rng.standard_normal((s, m))
        errs = {
            lam: _rel(sp.reconstruct(U, rows, noisy, method="tikhonov", lam=lam), B)
            for lam in np.geomspace(1e-6, 10, 29)
        }
        best = min(errs.values())
        for rule in ("gcv", "lcurve"):
            R, info = sp.reconstruct(U, rows, noisy, method="tikhonov", lam=rule, return_info=True)
            assert info["lambda"] > 0
            assert _rel(R, B) < 1.5 * best
        # negative control: a lambda far too large is much worse than the rules' choice
        assert errs[10.0] > 2 * best

    def test_blocks_and_out(self, problem):
        U, _, B = problem
        rows = sp.select(U, 20)
        S = np.geomspace(3, 1, U.shape[1])
        out = np.full(B.shape, np.nan, dtype=np.float32)
        R = sp.reconstruct(U, rows, B[rows], method="map", S=S, out=out)
        # written in place, and the same numbers as without out= (bit for bit: the same column blocks)
        assert R is out
        assert np.array_equal(out, sp.reconstruct(U, rows, B[rows], method="map", S=S))

    def test_prior_mean_closed_forms(self, problem):
        """Tikhonov and MAP around a prior mean against their normal equations."""
        U, _, B = problem
        rng = np.random.default_rng(5)
        k = U.shape[1]
        x0 = rng.standard_normal(k)
        var = np.geomspace(4, 0.1, k)
        rows = sp.select(U, 7)  # fewer rows than vectors: the prior decides the rest
        A = U[rows].astype(np.float64)
        b = B[rows].astype(np.float64)
        T = np.sqrt(var) / np.sqrt(var).max()
        lam = 0.3
        want = x0[:, None] + np.linalg.solve(A.T @ A + lam * np.diag(1 / T**2), A.T @ (b - (A @ x0)[:, None]))
        got = sp.reconstruct(U, rows, b, method="tikhonov", lam=lam, prior_mean=x0, prior_var=var)
        Uf = U.astype(np.float64)
        assert _rel(got, Uf @ want) < 200 * EPS32
        alpha = 0.05
        C = np.diag(var)
        post = x0[:, None] + C @ A.T @ np.linalg.solve(A @ C @ A.T + alpha * np.eye(len(rows)), b - (A @ x0)[:, None])
        got = sp.reconstruct(U, rows, b, method="map", noise_var=alpha, prior_mean=x0, prior_var=var)
        assert _rel(got, Uf @ post) < 200 * EPS32
        # pinv on the first s vectors, centred: x0 plus the solve of the residual on those vectors
        got, info = sp.reconstruct(U, rows, b, method="pinv", prior_mean=x0, return_info=True)
        X = np.tile(x0[:, None], (1, b.shape[1]))
        X[:7] += np.linalg.solve(A[:, :7], b - (A @ x0)[:, None])
        assert info["basis_size"] == 7 and _rel(got, Uf @ X) < 1e3 * EPS32 * info["kappa"]
        # negative control: the prior mean matters (a zero mean gives another answer)
        assert (
            _rel(
                sp.reconstruct(U, rows, b, method="map", noise_var=alpha, prior_mean=np.zeros(k), prior_var=var),
                Uf @ post,
            )
            > 0.05
        )

    def test_no_collapse_with_few_rows(self, problem):
        """Data with a large common mean, s < k: around the training mean, no method falls to zero."""
        U, _, _ = problem
        rng = np.random.default_rng(7)
        n, k = U.shape
        Uf = U.astype(np.float64)
        mean = np.r_[40.0, rng.standard_normal(k - 1)]
        spread = np.geomspace(1.0, 0.05, k)
        train = Uf @ (mean[:, None] + spread[:, None] * rng.standard_normal((k, 300)))
        test = Uf @ (mean[:, None] + spread[:, None] * rng.standard_normal((k, 50)))
        prior = sp.coefficient_prior(U, [train])
        assert np.allclose(prior[0], mean, atol=0.2) and np.allclose(np.sqrt(prior[1]), spread, rtol=0.25)
        rows = sp.select(U, 4)
        for method in ("tikhonov", "map"):
            err = _rel(
                sp.reconstruct(U, rows, test[rows], method=method, prior_mean=prior[0], prior_var=prior[1]), test
            )
            assert err < 0.05, method
        # negative control: Tikhonov towards zero with GCV (asked for by an explicit zero mean) loses most of
        # the mean, which is why that is no default: without a prior mean, fewer rows than vectors are refused
        assert _rel(sp.reconstruct(U, rows, test[rows], method="tikhonov", prior_mean=np.zeros(k)), test) > 0.3
        for method in ("tikhonov", "map"):
            with pytest.raises(AcquisitionError, match="no prior mean centres the unmeasured part on zero"):
                sp.reconstruct(U, rows, test[rows], method=method, S=np.geomspace(1.0, 0.05, k))
        assert sp.reconstruct(U, sp.select(U, k), test[sp.select(U, k)], method="tikhonov").shape == test.shape
        # pinv's risk rule picks a size no larger than the rows, and is no worse than the mean alone
        R, info = sp.reconstruct(
            U, rows, test[rows], method="pinv", k="risk", prior_mean=prior[0], prior_var=prior[1], return_info=True
        )
        assert 1 <= info["basis_size"] <= 4
        assert _rel(R, test) <= _rel(np.tile(Uf @ prior[0], (50, 1)).T, test) * (1 + 1e-6)


# -- selection ------------------------------------------------------------------------------------------


def _brute_greedy(U, s):
    sel = [int(np.argmax((U.astype(np.float64) ** 2).sum(1)))]
    while len(sel) < s:
        scores = [(sp.condition_number(U[sel + [c]]), c) for c in range(U.shape[0]) if c not in sel]
        sel.append(min(scores)[1])
    return sel


class TestSelect:
    def test_greedy_equals_brute_force(self):
        """The secular-equation scores pick what SVDs of every candidate pick (s < k and s > k)."""
        rng = np.random.default_rng(11)
        U = _orthonormal(rng, 60, 6)
        assert sp.select(U, 12).tolist() == _brute_greedy(U, 12)

    def test_greedy_lowers_kappa_against_random(self, problem):
        U = problem[0]
        rng = np.random.default_rng(1)
        for s in (10, 15, 40):
            greedy = sp.condition_number(U[sp.select(U, s)])
            nielsen = sp.condition_number(U[sp.select(U, s, method="nielsen", rng=2, candidates=30)])
            random = np.median([sp.condition_number(U[rng.choice(U.shape[0], s, replace=False)]) for _ in range(20)])
            assert greedy < random and nielsen < random

    def test_nielsen_swaps_do_not_worsen(self, problem):
        U = problem[0]
        no_swaps = sp.select(U, 12, method="nielsen", rng=4, candidates=20, sweeps=0)
        swaps = sp.select(U, 12, method="nielsen", rng=4, candidates=20, sweeps=3)
        assert sp.condition_number(U[swaps]) <= sp.condition_number(U[no_swaps]) + 1e-12

    def test_prefix_property(self, problem):
        U = problem[0]
        assert sp.select(U, 25)[:15].tolist() == sp.select(U, 15).tolist()

    def test_whole_views_and_lights(self, small_sampling):
        rng = np.random.default_rng(2)
        n = small_sampling.n
        basis = Basis(_orthonormal(rng, n, 8), np.ones(8), small_sampling)
        nl, nv = small_sampling.grid
        for by, size in (("view", nl), ("light", nv)):
            rows = sp.select(basis, 3 * size + 5, groups=by)
            labels = sp.row_groups(small_sampling, by)
            chosen = np.unique(labels[rows])
            assert rows.size == 3 * size and chosen.size == 3
            assert set(rows.tolist()) == set(np.flatnonzero(np.isin(labels, chosen)).tolist())

    def test_noise_gain(self):
        rng = np.random.default_rng(6)
        U = _orthonormal(rng, 80, 5)
        assert sp.noise_gain(U) == pytest.approx(1.0, rel=1e-12)  # everything measured
        rows = sp.select(U, 9)
        A = U[rows]
        e = rng.standard_normal((9, 20000))
        mc = np.sqrt(np.mean(np.sum((np.linalg.pinv(A) @ e) ** 2, axis=0)) / 5)
        assert sp.noise_gain(A) == pytest.approx(mc, rel=0.03)
        assert sp.noise_gain(A) > 1


# -- robustness -------------------------------------------------------------------------------------------


class TestRobustness:
    def test_singular_selection(self, problem):
        U = problem[0].copy()
        U[5] = U[3]  # two angle pairs with the same basis row
        rows = np.array([3, 5, 0, 1, 2, 4, 6, 7, 8, 9])[: U.shape[1]]
        U[rows[2]] = 0.0
        with pytest.raises(AcquisitionError, match="singular"):
            sp.reconstruct(U, rows, np.ones((rows.size, 3)), method="pinv")
        assert sp.condition_number(U[rows]) == np.inf
        # regularised solves cope
        assert np.isfinite(sp.reconstruct(U, rows, np.ones((rows.size, 3)), method="tikhonov", lam=0.1)).all()

    @pytest.mark.parametrize("budget", [0, -3, 151, 2.5, True])
    def test_impossible_budget(self, problem, budget):
        with pytest.raises(AcquisitionError, match="budget"):
            sp.select(problem[0], budget)

    def test_group_larger_than_budget(self, small_sampling):
        basis = Basis(_orthonormal(np.random.default_rng(0), small_sampling.n, 4), np.ones(4), small_sampling)
        with pytest.raises(AcquisitionError, match="no whole group"):
            sp.select(basis, 5, groups="view")

    def test_nan_measurements(self, problem):
        U, B, _ = problem
        rows = sp.select(U, 12)
        bad = B[rows].copy()
        bad[4, 7] = np.nan
        for method in sp.RECONSTRUCT_METHODS:
            with pytest.raises(AcquisitionError, match=f"measured row 4 \\(angle pair {rows[4]}\\), column 7"):
                sp.reconstruct(U, rows, bad, method=method, S=np.ones(U.shape[1]))
        with pytest.raises(AcquisitionError, match="NaN"):
            sp.nearest_fill(
                linbtf.sampling.Sampling(np.tile([0, 0, 1.0], (150, 1)), np.tile([0, 0, 1.0], (150, 1))), rows, bad
            )

    def test_shapes_rows_and_methods(self, problem):
        U, B, _ = problem
        rows = sp.select(U, 12)
        with pytest.raises(ShapeError):
            sp.reconstruct(U, rows, B[rows][:, None])
        with pytest.raises(ShapeError):
            sp.reconstruct(U, rows, B[rows[:-1]])
        with pytest.raises(AcquisitionError, match="more than once"):
            sp.reconstruct(U, np.r_[rows, rows[0]], B[np.r_[rows, rows[0]]])
        with pytest.raises(SamplingError, match="out of range"):
            sp.reconstruct(U, np.r_[rows[:-1], 150], B[rows])
        with pytest.raises(AcquisitionError, match="unknown"):
            sp.reconstruct(U, rows, B[rows], method="lasso")
        with pytest.raises(AcquisitionError, match="singular values"):
            sp.reconstruct(U, rows, B[rows], method="map")  # a bare matrix carries no singular values
        with pytest.raises(AcquisitionError, match="noise variance must be positive"):
            sp.reconstruct(U, rows, B[rows], method="map", S=np.ones(10), noise_var=-0.1)
        with pytest.raises(AcquisitionError, match="lam must be a number"):
            sp.reconstruct(U, rows, B[rows], method="tikhonov", lam="abc")
        with pytest.raises(AcquisitionError, match="unknown"):
            sp.select(U, 5, method="random")

    def test_basis_of_another_channel(self, small_sampling):
        rng = np.random.default_rng(0)
        lin = Basis(_orthonormal(rng, small_sampling.n, 6), np.ones(6), small_sampling, channel="Y", color_model="yuv")
        rows = sp.select(lin, 8)
        B = rng.standard_normal((8, 5))
        with pytest.raises(AcquisitionError, match="codes 'Y' \\(linear.*'logY' \\(log\\)"):
            sp.reconstruct(lin, rows, B, method="map", channel="logY")
        assert sp.reconstruct(lin, rows, B, method="map", channel="Y").shape == (small_sampling.n, 5)

    def test_basis_from_another_sampling(self, small_sampling, wood_small):
        other = linbtf.sampling.Sampling.tensor(small_sampling.light[:19] * [1, -1, 1], small_sampling.light[:19])
        basis = Basis(_orthonormal(np.random.default_rng(0), small_sampling.n, 6), np.ones(6), small_sampling)
        with pytest.raises(SamplingError, match="another|own sampling"):
            sp.select(basis, 10, sampling=other)
        rows = sp.select(basis, 10)
        with pytest.raises(SamplingError, match="own sampling"):
            sp.reconstruct(basis, rows, np.ones((10, 4)), sampling=other)
        foreign = wood_small._replace(sampling=other).subset(rows)
        bases = {ch: Basis(basis.U, basis.S, small_sampling, channel=ch) for ch in ("logY", "U/Y", "V/Y")}
        with pytest.raises(SamplingError, match="directions"):
            sp.reconstruct_btf(bases, rows, foreign)


# -- whole BTFs, baseline, patches, plans -------------------------------------------------------------


def test_reconstruct_btf_exact_in_span(wood_small):
    """Bases of each channel's own full SVD: the planned images determine the whole BTF."""
    conv = wood_small.to_color_model("ubo2014")
    model = linbtf.fit(wood_small, 12, method="exact")
    bases = {ch: Basis(cm.U, cm.S, wood_small.sampling, channel=ch) for ch, cm in model.channels.items()}
    target = model.reconstruct()  # the data projected onto the bases: exactly representable
    rows = sp.select(bases["logY"], 40)
    rec = sp.reconstruct_btf(bases, rows, target.subset(rows), method="pinv")
    assert rec.sampling == wood_small.sampling and rec.color_model == "ubo2014"
    for ch in conv.channels:
        kappa = sp.condition_number(bases[ch].U[rows])
        assert _rel(rec.matrix(ch), target.matrix(ch)) < 100 * EPS32 * kappa
    # a basis per channel is required
    with pytest.raises(AcquisitionError, match="no basis for channel"):
        sp.reconstruct_btf({"logY": bases["logY"]}, rows, target.subset(rows))


def test_nearest_fill(small_sampling, rng):
    n = small_sampling.n
    rows = np.sort(rng.choice(n, 30, replace=False))
    measured = rng.standard_normal((2, 30, 5))
    filled = sp.nearest_fill(small_sampling, rows, measured)
    assert filled.shape == (2, n, 5)
    np.testing.assert_array_equal(filled[:, rows], measured)
    sub = small_sampling.subset(rows)
    for r in rng.choice(n, 10, replace=False):
        j = sub.nearest(small_sampling.light[r], small_sampling.view[r])
        np.testing.assert_array_equal(filled[:, r], measured[:, j])


def test_patches_exact_when_the_material_is_in_its_model(wood_small):
    """An apparent BTF trained on the material itself (one cluster, every patch direction kept)
    reconstructs it from a few images up to float32 round-off; one trained on another material cannot."""
    crop = wood_small.crop(0, 0, 6, 6)
    B = crop.to_color_model("ubo2014").matrix("logY")
    U, _, _ = np.linalg.svd(B.astype(np.float64), full_matrices=False)
    basis = Basis(U, np.ones(U.shape[1]), crop.sampling)
    model = sp.train_patches(basis, [(B, crop.shape)], clusters=1, q=15)
    rows = sp.select(basis, 40)
    R, labels = sp.reconstruct_patches(model, rows, B[rows], crop.shape, return_labels=True)
    assert labels.shape == (4, 4) and (labels == 0).all()
    assert _rel(R, B) < 2e-4
    other = linbtf.synth.material("relief", 6, sampling=crop.sampling, rng=3)
    Bo = other.to_color_model("ubo2014").matrix("logY")
    wrong = sp.train_patches(basis, [(Bo, other.shape)], clusters=1, q=15)
    assert _rel(sp.reconstruct_patches(wrong, rows, B[rows], crop.shape), B) > 10 * _rel(R, B)


def test_plan_round_trip(tmp_path, small_sampling):
    basis = Basis(
        _orthonormal(np.random.default_rng(1), small_sampling.n, 8),
        np.geomspace(5, 1, 8),
        small_sampling,
        meta={"name": "b"},
    )
    p = sp.plan_acquisition(basis, 20)
    assert p.kappa == pytest.approx(sp.condition_number(basis.U[p.rows]))
    assert p.budget == 20 and p.chosen == 20 and p.noise_gain >= 1
    q = sp.Plan.load(p.save(tmp_path / "plan.json"))
    assert q.rows.tolist() == p.rows.tolist() and q.sampling == small_sampling and q.kappa == p.kappa
    # by reference: a small file, loaded with the basis' sampling; another sampling is refused
    ref = p.save(tmp_path / "ref.json", embed_sampling=False)
    assert ref.stat().st_size < (tmp_path / "plan.json").stat().st_size / 2
    assert sp.Plan.load(ref, sampling=small_sampling).rows.tolist() == p.rows.tolist()
    with pytest.raises(AcquisitionError, match="by reference"):
        sp.Plan.load(ref)
    with pytest.raises(SamplingError, match="directions differ"):
        sp.Plan.load(ref, sampling=small_sampling.subset(np.arange(small_sampling.n)[::-1]))
    (tmp_path / "bad.json").write_text('{"format": "linbtf-sparse-plan", "version": 1}')
    with pytest.raises(AcquisitionError, match="lacks"):
        sp.Plan.load(tmp_path / "bad.json")


def test_plan_below_the_basis_size(small_sampling):
    """budget < k: any rows of the whole basis score kappa 1; the plan uses the first budget vectors."""
    rng = np.random.default_rng(2)
    basis = Basis(_orthonormal(rng, small_sampling.n, 12), np.geomspace(5, 1, 12), small_sampling)
    p = sp.plan_acquisition(basis, 6)
    assert p.k == 6 and p.budget == 6 and p.basis["k"] == 12
    A = basis.U[p.rows, :6].astype(np.float64)
    assert p.kappa == pytest.approx(sp.condition_number(A)) and p.kappa > 1 + 1e-3
    assert p.noise_gain == pytest.approx(sp.noise_gain(A))
    # rows chosen for the whole basis are no better (here: worse) for the 6 vectors the solve can determine
    whole = sp.select(basis, 6)
    assert sp.condition_number(basis.U[whole, :6].astype(np.float64)) > p.kappa
    # with groups the rows chosen can be fewer than the budget, and the plan says both
    g = sp.plan_acquisition(basis, 30, groups="light")
    assert g.budget == 30 and g.chosen <= 30 and g.summary()["rows_chosen"] == g.chosen
    assert g.k == min(12, g.chosen)


def test_cli_plan_and_reconstruct(tmp_path, wood_small, capsys, channel_basis_files):
    from linbtf import io
    from linbtf.cli import main

    model = linbtf.fit(wood_small, 12, method="exact")
    paths = channel_basis_files(model)
    target = model.reconstruct()
    io.write(tmp_path / "full.npz", target)
    plan = tmp_path / "p.json"
    assert main(["sparse", "plan", "--basis", str(paths[0]), "--budget", "30", "-o", str(plan), "-q", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["budget"] == 30 and summary["rows_chosen"] == 30 and summary["kappa"] > 1
    saved = json.loads(plan.read_text())
    assert "sampling" not in saved and saved["sampling_ref"]["n"] == wood_small.n  # by reference
    # human text by default
    assert (
        main(["sparse", "plan", "--basis", str(paths[0]), "--budget", "6", "-o", str(tmp_path / "p6.json"), "-q"]) == 0
    )
    text = capsys.readouterr().out
    assert "kappa(M U)" in text and "first 6 of the basis' 12 vectors" in text
    assert (
        main(
            [
                "sparse",
                "reconstruct",
                "--plan",
                str(plan),
                "--basis",
                *map(str, paths),
                "--measured",
                str(tmp_path / "full.npz"),
                "--method",
                "pinv",
                "-o",
                str(tmp_path / "r.npz"),
                "--json",
            ]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    rec = io.read(tmp_path / "r.npz")
    assert _rel(rec.matrix("logY"), target.matrix("logY")) < 1e-4
    assert out["relative_error"]["logY"] == pytest.approx(_rel(rec.matrix("logY"), target.matrix("logY")), rel=1e-3)
    # ... and the measures of `linbtf compare`: RMSE of log Y from the decoded RGB of both (the format's formulas)
    from linbtf.color import EPS, RGB_TO_YUV, convert

    def log_y(b):
        rgb = convert(b.data.astype(np.float64), b.color_model, "rgb", axis=0)
        return np.log(np.maximum(np.tensordot(RGB_TO_YUV[0], rgb, axes=(0, 0)), 0) + EPS)

    rmse = float(np.sqrt(np.mean((log_y(rec) - log_y(target)) ** 2)))
    assert out["comparison"]["rmse_log_y"] == pytest.approx(rmse, rel=1e-3, abs=1e-6)
    assert out["comparison"]["rmse_log_y"] < 1e-3  # a plan of 30 rows codes a rank-12 BTF of 12 vectors
    # the naive baseline, now a library function: every image is one of the measured ones
    assert (
        main(
            [
                "sparse",
                "reconstruct",
                "--plan",
                str(plan),
                "--basis",
                *map(str, paths),
                "--measured",
                str(tmp_path / "full.npz"),
                "--method",
                "naive",
                "-o",
                str(tmp_path / "n.npz"),
            ]
        )
        == 0
    )
    capsys.readouterr()
    naive = io.read(tmp_path / "n.npz")
    p = sp.Plan.load(plan, sampling=wood_small.sampling)
    assert np.array_equal(naive.data, sp.nearest_fill(p.sampling, p.rows, target.subset(p.rows).data))

    # bad input: one error line, exit status 2 (from argparse or from the library)
    def status(argv):
        try:
            return main(argv)
        except SystemExit as exc:
            return exc.code

    assert status(["sparse", "plan", "--basis", str(paths[0]), "--budget", "0"]) == 2
    assert "budget" in capsys.readouterr().err
    assert (
        status(["sparse", "plan", "--basis", str(paths[0]), "--budget", "5000", "-o", str(tmp_path / "x.json"), "-q"])
        == 2
    )
    assert "budget of 5000" in capsys.readouterr().err
    assert (
        status(
            [
                "sparse",
                "reconstruct",
                "--plan",
                str(plan),
                "--basis",
                str(paths[0]),
                "--measured",
                "x.npz",
                "--method",
                "tikhonov",
                "--lam",
                "abc",
                "-o",
                "y.npz",
            ]
        )
        == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert "abc" in err[-1] and "Traceback" not in "".join(err)
    for bad in (["--method", "map", "--lam", "0.1"], ["--method", "map", "--basis-size", "3"]):
        assert (
            main(
                [
                    "sparse",
                    "reconstruct",
                    "--plan",
                    str(plan),
                    "--basis",
                    *map(str, paths),
                    "--measured",
                    str(tmp_path / "full.npz"),
                    "-o",
                    str(tmp_path / "z.npz"),
                    *bad,
                ]
            )
            == 2
        )
        assert "applies to" in capsys.readouterr().err
    assert main(["sparse", "plan", "--basis", str(paths[0]), "--budget", "6", "--sweeps", "3"]) == 2
    assert "nielsen" in capsys.readouterr().err


def test_experiment_small(tmp_path):
    """The experiment end to end in a tiny configuration: files, and numbers that agree with each other."""
    from linbtf.experiments import sparse as exp

    res = exp.run(
        tmp_path,
        kinds=("relief",),
        train_per_kind=2,
        size=6,
        fractions=(0.02, 0.06),
        k=24,
        candidates=16,
        clusters=2,
        patch_q=16,
        psm=None,
        rti=None,
        rng=0,
        progress=False,
    )
    assert res["config"]["basis_size"] == 24 and res["config"]["rng"] == 0
    for f in ("results.json", "error_curves.png", "kappa.png", "textures.png", "report.html"):
        assert (tmp_path / f).stat().st_size > 500
    on_disk = json.loads((tmp_path / "results.json").read_text())
    assert set(on_disk["synthetic"]["kinds"]) == set(res["synthetic"]["kinds"]) == {"relief"}
    for kind, e in on_disk["synthetic"]["kinds"].items():
        assert e["budgets"] == [131, 394]
        for mth in exp.METHODS:
            assert len(e["curves"][mth]) == 2
        # every basis method's estimate lies in span U: none can beat the projection onto it (the floor)
        for mth in ("pinv", "tikhonov", "map", "patch"):
            assert min(v for v in e["curves"][mth] if v is not None) >= e["projection_error"] * (1 - 1e-3)
        assert e["kappa_greedy"][-1] < e["kappa_random"][-1]


def test_experiment_workers_give_the_same_results(tmp_path):
    """The parts run side by side (workers=2) give the numbers of the serial run, bit for bit."""
    from linbtf.errors import ArgumentError
    from linbtf.experiments import sparse as exp

    def strip(d):  # everything but the timings
        if isinstance(d, dict):
            return {k: strip(v) for k, v in d.items() if k != "seconds"}
        return [strip(v) for v in d] if isinstance(d, list) else d

    opts = dict(
        kinds=("relief", "wood"),
        train_per_kind=2,
        size=6,
        fractions=(0.02,),
        k=16,
        candidates=8,
        clusters=2,
        patch_q=8,
        psm=None,
        rti=None,
        progress=False,
    )
    one = exp.run(tmp_path / "one", workers=1, **opts)
    two = exp.run(tmp_path / "two", workers=2, **opts)
    assert list(two["synthetic"]["kinds"]) == ["relief", "wood"]
    assert strip(one) == strip(two)
    other = exp.run(tmp_path / "three", workers=1, rng=1, **opts)  # negative control: the seed shows
    assert strip(other["synthetic"]) != strip(one["synthetic"])
    with pytest.raises(ArgumentError, match="workers"):
        exp.run(tmp_path / "x", workers=0, **opts)


def test_experiment_former_keywords(tmp_path):
    """basis_size= and seed= still work, each with a DeprecationWarning naming k= and rng=; others are refused."""
    from linbtf.experiments import sparse as exp

    from linbtf.errors import ArgumentError

    # workers=0 stops the run once the keywords are read (cheap)
    with pytest.warns(DeprecationWarning) as caught, pytest.raises(ArgumentError, match="workers"):
        exp.run(tmp_path, kinds=("relief",), basis_size=24, seed=3, workers=0, psm=None, rti=None, progress=False)
    said = " ".join(str(w.message) for w in caught)
    assert "use k=" in said and "use rng=" in said
    with pytest.raises(TypeError, match="unexpected"):  # negative control: an unknown keyword
        exp.run(tmp_path, kinds=("relief",), bogus=1, seed=3, psm=None, rti=None, progress=False)


# -- one-view baselines: PTM and hemispherical harmonics ---------------------------------------------------


def _hemisphere_lights(d, seed=0):
    rng = np.random.default_rng(seed)
    v = rng.standard_normal((d, 3))
    v[:, 2] = np.abs(v[:, 2]) + 0.05
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _one_view(light):
    return linbtf.sampling.Sampling(
        light, np.tile([0.0, 0.0, 1.0], (len(light), 1)), grid=(len(light), 1), name="one-view"
    )


def test_hsh_basis_is_orthonormal_on_the_hemisphere():
    """Gauss-Legendre in cos(theta) times a uniform phi grid: the integrals of H_i H_j are the identity."""
    t, w = np.polynomial.legendre.leggauss(24)
    ct, wt = 0.5 * (t + 1), 0.5 * w  # cos(theta) in [0, 1]
    phi = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    C, P = np.meshgrid(ct, phi, indexing="ij")
    st = np.sqrt(1 - C**2)
    light = np.stack([st * np.cos(P), st * np.sin(P), C], axis=-1).reshape(-1, 3)
    weight = (wt[:, None] * np.full(phi.size, 2 * np.pi / phi.size)[None]).reshape(-1)
    for order in (2, 3):
        H = sp.hsh_basis(light, order)
        assert H.shape[1] == order**2
        G = H.T @ (H * weight[:, None])
        assert np.abs(G - np.eye(order**2)).max() < 1e-10


def test_ptm_and_hsh_fills():
    light = _hemisphere_lights(40)
    samp = _one_view(light)
    rng = np.random.default_rng(1)
    rows = np.arange(0, 40, 3)  # 14 measured lights
    for name, F, fill in (
        ("ptm", sp.ptm_basis(light), sp.ptm_fill),
        ("hsh2", sp.hsh_basis(light, 2), lambda *a: sp.hsh_fill(*a, order=2)),
        ("hsh3", sp.hsh_basis(light, 3), lambda *a: sp.hsh_fill(*a, order=3)),
    ):
        B = F @ rng.standard_normal((F.shape[1], 25))  # data the model codes exactly
        R = fill(samp, rows, B[rows])
        assert _rel(R, B) < 1e3 * EPS32, name
        # negative control: data outside the model is not reproduced at the unmeasured lights
        other = B + rng.standard_normal(B.shape)
        assert _rel(fill(samp, rows, other[rows]), other) > 0.1, name
    with pytest.raises(AcquisitionError, match="at least 6"):
        sp.ptm_fill(samp, rows[:5], B[rows[:5]])
    with pytest.raises(AcquisitionError, match="at least 9"):
        sp.hsh_fill(samp, rows[:8], B[rows[:8]], order=3)
    multi = linbtf.sampling.Sampling.tensor(light[:5], light[:4])
    with pytest.raises(SamplingError, match="several view"):
        sp.ptm_fill(multi, np.arange(8), np.ones((8, 3)))


def test_baselines_through_fill_btf(small_sampling):
    light = _hemisphere_lights(30, seed=2)
    samp = _one_view(light)
    rng = np.random.default_rng(0)
    F = sp.ptm_basis(light)
    data = np.stack([F @ rng.uniform(0.1, 1, (6, 12)) for _ in range(3)]).astype(np.float32)
    btf = linbtf.btf.Btf(np.abs(data), samp, (3, 4), color_model="rgb", name="ptm-data")
    rows = np.arange(0, 30, 2)
    out = sp.fill_btf(btf.subset(rows), samp, rows, method="ptm")
    assert out.n == 30 and out.channels == btf.channels
    assert np.allclose(out.data, sp.ptm_fill(samp, rows, btf.data[:, rows]))
    with pytest.raises(AcquisitionError, match="unknown baseline"):
        sp.fill_btf(btf.subset(rows), samp, rows, method="spline")


# -- real data: the targets of issue 15 ----------------------------------------------------------------------

BASIS_METHODS = ("pinv", "tikhonov", "map")


def _logy(btf):
    return np.ascontiguousarray(btf.to_color_model("ubo2014").matrix("logY"), dtype=np.float64)


def test_psm_leave_one_object_out_never_collapses():
    """psm, each object held out, a basis of the other five: every budget from 3 lights beats the nearest image.

    Mean relative log Y error over the six rounds (every 16th pixel of each mask, to stay fast). Each of
    Tikhonov, MAP and the plain solve on its risk-chosen size stays within the issue's 1.2x of the best of
    the three at every budget. Negative controls: the plain solve's former size rule (the risk weighed
    with the marginal likelihood's noise alone: 1.22x at 8 lights) and Tikhonov towards zero both break it.
    """
    from linbtf.basis import train_gram
    from linbtf.btf import Btf
    from linbtf.io import load_psm, psm_objects
    from linbtf.io.psm import default_folder

    folder = default_folder()
    if folder is None:
        pytest.skip("psm photographs not found (shared/data/psm beside the repository)")
    names = [o for o in psm_objects(folder) if o != "chrome"]
    btfs = {nm: load_psm(folder, nm) for nm in names}
    Y = {nm: _logy(b)[:, ::16] for nm, b in btfs.items()}
    samp = btfs[names[0]].sampling
    budgets = range(3, samp.n)
    err = {m: np.zeros(len(budgets)) for m in (*BASIS_METHODS, "naive", "pinv-evidence")}
    for nm in names:
        train = [Y[o] for o in names if o != nm]
        U = train_gram(
            [
                Btf(b[None].astype(np.float32), samp, (1, b.shape[1]), color_model="custom", channels=("logY",))
                for b in train
            ],
            samp.n,
            channel="logY",
            color_model="custom",
        )
        mean, var = sp.coefficient_prior(U, train)
        T = Y[nm]
        for i, s in enumerate(budgets):
            rows = sp.plan_acquisition(U, s).rows
            for m in BASIS_METHODS:
                opts = {"k": "risk", "return_info": True} if m == "pinv" else {}
                R = sp.reconstruct(U, rows, T[rows], method=m, prior_mean=mean, prior_var=var, **opts)
                if m == "pinv":
                    R, info = R
                    # the former rule: the noise of the marginal likelihood alone
                    old = sp.reconstruct(
                        U,
                        rows,
                        T[rows],
                        method=m,
                        prior_mean=mean,
                        prior_var=var,
                        k="risk",
                        noise_var=info["alpha_evidence"],
                    )
                    err["pinv-evidence"][i] += _rel(old, T) / len(names)
                err[m][i] += _rel(R, T) / len(names)
            err["naive"][i] += _rel(sp.nearest_fill(samp, rows, T[rows]), T) / len(names)
    best = np.min([err[m] for m in BASIS_METHODS], axis=0)
    for m in BASIS_METHODS:
        assert (err[m] < err["naive"]).all(), (m, err[m], err["naive"])
        assert (err[m] <= 1.2 * best).all(), (m, err[m] / best)
    # negative control: the same bound catches the former size rule (1.22x at 8 lights when measured)
    assert (err["pinv-evidence"] > 1.2 * best).any(), err["pinv-evidence"] / best
    # negative control: Tikhonov with neither a prior mean nor prior variances (a bare matrix: the identity
    # penalty towards zero, the old default) collapses towards log Y = 0 below s = k
    U = train_gram(
        [
            Btf(Y[o][None].astype(np.float32), samp, (1, Y[o].shape[1]), color_model="custom", channels=("logY",))
            for o in names[1:]
        ],
        samp.n,
        channel="logY",
        color_model="custom",
    )
    rows = sp.plan_acquisition(U, 6).rows
    T = Y[names[0]]
    zero = np.zeros(U.k)
    assert _rel(sp.reconstruct(U.U, rows, T[rows], method="tikhonov", prior_mean=zero), T) > 2 * err["tikhonov"][3]
    with pytest.raises(AcquisitionError, match="no prior mean"):  # so without a prior it is refused
        sp.reconstruct(U.U, rows, T[rows], method="tikhonov")


def test_rti_lion_half_the_pixels():
    """rti-lion: half the pixels train the basis, the other half is reconstructed from s of the 240 lights."""
    from linbtf.experiments.sparse import rti_part
    from linbtf.io.psm import find_shared_data

    folder = find_shared_data("rti-lion", "dirs.lp")
    if folder is None:
        pytest.skip("rti-lion not found (shared/data/rti-lion beside the repository)")
    res = rti_part(folder, k=64, rng=0, budgets=(3, 4, 6, 9, 12, 24))
    c = {m: np.array(res["curves"][m]) for m in (*BASIS_METHODS, "naive")}
    best = np.min([c[m] for m in BASIS_METHODS], axis=0)
    for m in BASIS_METHODS:
        assert (c[m] < c["naive"]).all() and (c[m] <= 1.2 * best).all(), m
    # the one-view baselines are there where the lights determine them (PTM: 6 coefficients)
    assert res["curves"]["ptm"][:2] == [None, None] and all(v is not None for v in res["curves"]["ptm"][2:])
