"""Common bases (issue 4): merges against the exact SVD of the stacked data, projection, re-factorisation."""

import numpy as np
import pytest

import linbtf
from linbtf.basis import Basis, merge, projection_errors, train, train_gram
from linbtf.errors import ColorError, ShapeError

F32 = np.finfo(np.float32).eps


@pytest.fixture(scope="module")
def materials(small_sampling):
    return linbtf.synth.database(
        kinds=("wood", "leather", "fabric"), per_kind=2, size=10, sampling=small_sampling, rng=11
    )


@pytest.fixture(scope="module")
def logy(materials):
    return [b.to_color_model("ubo2014").matrix("logY").astype(np.float64) for b in materials]


def _opt(s, k):
    return np.sqrt(np.sum(s[k:] ** 2) / np.sum(s**2))


class TestMerge:
    def test_equals_exact_svd_of_stacked_factors(self, materials):
        models = [linbtf.fit(b, 30, channel="logY", method="exact") for b in materials]
        stacked = np.hstack([m.U * m.S for m in models]).astype(np.float64)
        s = np.linalg.svd(stacked, compute_uv=False)
        basis = train(models, 40, width=10**6)
        np.testing.assert_allclose(basis.S, s[:40], rtol=1e-4)
        np.testing.assert_allclose(basis.U.T @ basis.U, np.eye(40), atol=1e-5)
        captured = np.sum((basis.U.astype(np.float64).T @ stacked) ** 2)
        assert captured == pytest.approx(np.sum(s[:40] ** 2), rel=1e-5)

    def test_tree_with_truncation_is_close_to_exact(self, rng):
        parts = [rng.standard_normal((200, 20)) * np.logspace(0, -2, 20) for _ in range(9)]
        stacked = np.hstack(parts)
        s = np.linalg.svd(stacked, compute_uv=False)
        U, S = merge(parts, 25, width=30)
        err = np.linalg.norm(stacked - U @ (U.T @ stacked)) / np.linalg.norm(stacked)
        assert _opt(s, 25) <= err * (1 + 1e-5) <= 1.05 * _opt(s, 25)

    def test_error_bound_when_material_ranks_truncate(self, materials, logy):
        k, r = 20, 12
        models = [linbtf.fit(b, r, channel="logY", method="exact") for b in materials]
        basis = train(models, k, width=10**6)
        B = np.hstack(logy)
        s = np.linalg.svd(B, compute_uv=False)
        fit_err2 = sum(np.linalg.norm(Bi - m["logY"].reconstruct()) ** 2 for Bi, m in zip(logy, models))
        U = basis.U.astype(np.float64)
        err = np.linalg.norm(B - U @ (U.T @ B))
        opt = np.sqrt(np.sum(s[k:] ** 2))
        # ||(I - P) B|| <= ||(I - P) B~|| + ||B - B~|| <= opt_k(B) + 2 ||B - B~||  (Weyl / Mirsky)
        assert opt * (1 - 1e-6) <= err <= opt + 2 * np.sqrt(fit_err2)
        # negative control: a basis from two of the six materials is worse than the common one
        one = train(models[:2], k)
        U1 = one.U.astype(np.float64)
        assert np.linalg.norm(B - U1 @ (U1.T @ B)) > err

    def test_too_large(self, materials):
        models = [linbtf.fit(materials[0], 5, channel="logY")]
        with pytest.raises(ShapeError, match="training columns"):
            train(models, 6)


class TestGramTraining:
    def test_equals_exact_svd_of_stacked_btfs(self, materials, logy):
        basis = train_gram(materials, 30)
        B = np.hstack(logy)
        s = np.linalg.svd(B, compute_uv=False)
        np.testing.assert_allclose(basis.S, s[:30], rtol=1e-6)
        errs = basis.projection_error(B.astype(np.float32), [10, 30])
        np.testing.assert_allclose(errs, [_opt(s, 10), _opt(s, 30)], rtol=1e-4)
        assert basis.materials == [b.name for b in materials]


def test_bases_record_their_training_prior(materials, logy):
    """train_gram and train record the training coefficients' mean and variance, as coefficient_prior computes them."""
    from linbtf.acquisition.sparse import coefficient_prior

    gram = train_gram(materials, 12)
    mean, var = coefficient_prior(gram, logy)  # from the data itself: the independent reference
    np.testing.assert_allclose(gram.meta["coefficient_mean"], mean, rtol=1e-6, atol=1e-6 * np.abs(mean).max())
    np.testing.assert_allclose(gram.meta["coefficient_var"], var, rtol=1e-4, atol=1e-6 * var.max())
    # through full-rank fits the merge's prior is the data's too (to float32 factors)
    models = [linbtf.fit(b, min(b.n, b.m), channel="logY", method="exact") for b in materials]
    merged = train(models, 12)
    mean, var = coefficient_prior(merged, logy)
    np.testing.assert_allclose(merged.meta["coefficient_mean"], mean, rtol=1e-4, atol=1e-4 * np.abs(mean).max())
    np.testing.assert_allclose(merged.meta["coefficient_var"], var, rtol=1e-3, atol=1e-4 * var.max())
    # negative control: another material's coefficients are not this prior
    other = linbtf.synth.database(kinds=("wood",), per_kind=1, size=10, sampling=materials[0].sampling, rng=99)
    om, _ = coefficient_prior(gram, [other[0].to_color_model("ubo2014").matrix("logY")])
    assert np.abs(om - np.asarray(gram.meta["coefficient_mean"])).max() > 1e-3 * np.abs(om).max()


@pytest.fixture(scope="module")
def basis(materials):
    return train_gram(materials[1:], 40)


class TestProjection:
    def test_projection_error_matches_numpy(self, basis, materials):
        test = materials[0]
        B = test.to_color_model("ubo2014").matrix("logY").astype(np.float64)
        errs = basis.projection_error(test, [1, 7, 40])
        for k, e in zip([1, 7, 40], errs):
            U = basis.U[:, :k].astype(np.float64)
            assert e == pytest.approx(np.linalg.norm(B - U @ (U.T @ B)) / np.linalg.norm(B), rel=1e-4)
        assert np.all(np.diff(basis.projection_error(test)) <= 1e-12)

    def test_project_reconstruct(self, basis, materials):
        X = basis.project(materials[0])
        assert X.shape == (40, materials[0].m) and X.dtype == np.float32
        B = basis.matrix(materials[0])
        np.testing.assert_allclose(basis.reconstruct(X), basis.U @ (basis.U.T @ B), atol=1e-4)

    @pytest.mark.parametrize("rank", [40, 10])
    def test_refactor_equals_svd_of_projection(self, basis, materials, rank):
        B = basis.matrix(materials[0]).astype(np.float64)
        U = basis.U.astype(np.float64)
        P = U @ (U.T @ B)
        Ue, se, Vte = np.linalg.svd(P, full_matrices=False)
        direct = (Ue[:, :rank] * se[:rank]) @ Vte[:rank]
        cm = basis.refactor(basis.project(materials[0]), rank)
        assert cm.rank == rank
        np.testing.assert_allclose(cm.reconstruct(), direct, atol=200 * F32 * se[0] / np.sqrt(B.shape[1]))
        np.testing.assert_allclose(cm.S, se[:rank], rtol=1e-4)
        np.testing.assert_allclose(cm.U.T @ cm.U, np.eye(rank), atol=1e-5)

    def test_shape_errors(self, basis):
        with pytest.raises(ShapeError):
            basis.project(np.zeros((5, 3)))
        with pytest.raises(ShapeError):
            basis.reconstruct(np.zeros((41, 3)))
        with pytest.raises(ShapeError):
            projection_errors(basis.U, np.zeros((361, 3)), [41])
        with pytest.raises(ShapeError):
            Basis(np.zeros((360, 2)), np.ones(2), basis.sampling)
        U = np.eye(361, 2)
        with pytest.raises(ColorError, match="unknown colour model 'lab'"):
            Basis(U, np.ones(2), basis.sampling, channel="L", color_model="lab")
        with pytest.raises(ColorError, match="no channel 'R'"):
            Basis(U, np.ones(2), basis.sampling, channel="R", color_model="ubo2014")
        # Negative controls: a channel of the model, and any name in custom channels.
        assert Basis(U, np.ones(2), basis.sampling, channel="Y", color_model="yuv").channel == "Y"
        assert Basis(U, np.ones(2), basis.sampling, channel="anything", color_model="custom").S.dtype == np.float32

    def test_sizes_are_rank_errors_and_options_keywords(self, basis, materials):
        """A basis size or rank outside its range is a RankError naming the range (the one rank rule,
        linalg.check_rank); the options of Basis are keyword-only."""
        from linbtf.errors import RankError

        for bad in (0, basis.k + 1, True, 2.0):
            with pytest.raises(RankError, match=rf"k must be an integer in \[1, {basis.k}\]"):
                basis.truncate(bad)
        assert basis.truncate(basis.k).k == basis.k and basis.truncate(1).k == 1  # the range's ends
        X = basis.project(materials[0])
        with pytest.raises(RankError, match=r"rank must be an integer"):
            basis.refactor(X, 0)
        with pytest.raises(RankError, match="training columns"):
            merge([np.eye(20, 3)], 4)
        with pytest.raises(RankError, match=r"k must be an integer in \[1, 361\]"):
            train_gram(materials[:1], 362, color_model="ubo2014")
        with pytest.raises(TypeError, match="positional"):
            Basis(basis.U, basis.S, basis.sampling, "logY")
        # truncate keeps every option (they travel by keyword now)
        t = basis.truncate(2)
        assert (t.channel, t.color_model, t.materials, t.meta) == (
            basis.channel,
            basis.color_model,
            basis.materials,
            basis.meta,
        )


def test_bases_experiment_end_to_end(tmp_path, small_sampling):
    import json

    from linbtf.experiments import bases

    db = linbtf.synth.database(kinds=("wood", "fabric"), per_kind=3, size=8, sampling=small_sampling, rng=1)
    res = bases.run(tmp_path, btfs=db, rank=24, reference_rank=4, rounds=2, k_max=40, progress=False)
    on_disk = json.loads((tmp_path / "results.json").read_text())
    assert (tmp_path / "figure3.png").read_bytes()[:4] == b"\x89PNG"
    assert "figure3.png" in (tmp_path / "report.html").read_text()
    for kind in ("wood", "fabric"):
        e = on_disk["kinds"][kind]
        assert e["test_materials"] == [f"{kind}-00", f"{kind}-01"]
        for which in ("class", "global"):
            errs = [e[which]["error_at_size"][str(k)] for k in res["sizes"]]
            assert all(a >= b - 1e-12 for a, b in zip(errs, errs[1:]))  # more vectors, less error
            k = e[which]["size_matching_reference"]
            ref = e["reference_error"]
            for size in res["sizes"]:
                below = e[which]["error_at_size"][str(size)] <= ref
                assert below == (k is not None and size >= k)
            if k is not None:
                assert e[which]["dimensionality_reduction"] == pytest.approx(1 - k / small_sampling.n)
        # the reference is the test materials' own rank-4 SVD: recompute it independently
        refs = []
        for name in e["test_materials"]:
            B = next(b for b in db if b.name == name).to_color_model("ubo2014").matrix("logY").astype(float)
            s = np.linalg.svd(B, compute_uv=False)
            refs.append(np.sqrt(np.sum(s[4:] ** 2) / np.sum(s**2)))
        assert e["reference_error"] == pytest.approx(np.mean(refs), rel=1e-3)


def test_bases_experiment_resumes(tmp_path, small_sampling, monkeypatch):
    from linbtf.experiments import bases

    db = linbtf.synth.database(kinds=("wood", "fabric"), per_kind=3, size=8, sampling=small_sampling, rng=1)
    kw = dict(btfs=db, rank=24, reference_rank=4, rounds=2, k_max=40, progress=False, resume=True)
    full = bases.run(tmp_path, **kw)
    (next((tmp_path / "parts").glob("round-1-*.npz"))).unlink()  # interrupted in round 1

    def no_fit(*args, **kwargs):
        raise AssertionError("a finished fit was computed again")

    monkeypatch.setattr(bases, "fit", no_fit)
    again = bases.run(tmp_path, **kw)
    assert {k: v for k, v in again.items() if k != "seconds"} == {k: v for k, v in full.items() if k != "seconds"}
    # Negative control: without resume the fits are computed (and fail here).
    with pytest.raises(AssertionError, match="computed again"):
        bases.run(tmp_path / "fresh", **{**kw, "resume": False})


def test_open_questions_end_to_end(tmp_path, small_sampling):
    import json

    from linbtf.experiments import open_questions

    db = linbtf.synth.database(kinds=("wood", "fabric"), per_kind=4, size=8, sampling=small_sampling, rng=2)
    res = open_questions.run(tmp_path, btfs=db, rank=20, rounds=2, sizes=(8, 24), progress=False)
    on_disk = json.loads((tmp_path / "open_questions.json").read_text())
    assert (tmp_path / "open_questions.png").exists() and (tmp_path / "report.html").exists()
    ts = on_disk["training_size"]
    assert ts["materials"][0] == 1 and ts["materials"][-1] == 6
    # more training materials never hurt much, and all of them beat a single one
    assert ts["error"]["24"][-1] < ts["error"]["24"][0]
    # wood and fabric are far apart: the clusters are exactly the kinds (the labels are the reference)
    assert on_disk["clustering"]["cluster_purity"] == 1.0
    for a in on_disk["clustering"]["assignments"]:
        assert sorted(a["cluster_members"]) == sorted(
            b.name for b in db if b.meta["kind"] == a["kind"] and b.name != a["test"]
        )
    assert on_disk["scale"]["factors"] == [1, 2, 4]
    ranks = on_disk["scale"]["rank_for_reference"]
    # a 4x-downsampled 8 x 8 sample has 4 texels, so at most rank 4; full resolution at most 64
    assert all(1 <= r <= 4 for r in ranks["4"]) and all(1 <= r <= 64 for r in ranks["1"])
    assert max(ranks["1"]) > max(ranks["4"])
    assert res["scale"]["test_materials"] == ["wood-00", "fabric-00"]


def test_open_questions_resumes_from_finished_parts(tmp_path, small_sampling, monkeypatch):
    import json

    from linbtf.errors import ArgumentError
    from linbtf.experiments import bases, open_questions

    db = linbtf.synth.database(kinds=("wood", "fabric"), per_kind=3, size=8, sampling=small_sampling, rng=2)
    kw = dict(btfs=db, rank=12, rounds=2, sizes=(4, 12), progress=False, resume=True)
    full = open_questions.run(tmp_path, **kw)
    parts = tmp_path / "parts"
    assert sorted(p.name for p in parts.glob("fit-*.npz")) == sorted(f"fit-{b.name}.npz" for b in db)
    # An interrupted run: round 1 of the clustering and the scale experiment never finished.
    (parts / "clustering-r1.json").unlink()
    (parts / "scale.json").unlink()
    # A finished part is read, not recomputed: mark one value of it.
    marked = json.loads((parts / "training-size-r0.json").read_text())
    marked["1"][0] = 123.0
    (parts / "training-size-r0.json").write_text(json.dumps(marked))

    def no_fit(*args, **kwargs):
        raise AssertionError("a finished fit was computed again")

    monkeypatch.setattr(bases, "fit", no_fit)
    again = open_questions.run(tmp_path, **kw)
    assert again["clustering"] == full["clustering"] and again["scale"] == full["scale"]
    r1 = json.loads((parts / "training-size-r1.json").read_text())["1"][0]
    assert again["training_size"]["error"]["4"][0] == pytest.approx((123.0 + r1) / 2)
    # Another configuration into the same folder is refused, not mixed in.
    with pytest.raises(ArgumentError, match="differs in rank"):
        open_questions.run(tmp_path, **{**kw, "rank": 10})
    monkeypatch.undo()
    fresh = open_questions.run(tmp_path, **{**kw, "resume": False})  # starts over: the mark is gone
    assert fresh["training_size"] == full["training_size"]


def test_cluster_purity_by_hand():
    from linbtf.experiments.open_questions import cluster_purity

    kind_of = {"w1": "wood", "w2": "wood", "w3": "wood", "f1": "fabric", "f2": "fabric", "f3": "fabric"}
    assert cluster_purity({1: ["w1", "w2", "w3"], 2: ["f1", "f2", "f3"]}, kind_of) == 1.0
    # Negative controls: clusters that ignore the kinds score the largest kind's share, not 1.
    assert cluster_purity({1: ["w1", "f1", "w2"], 2: ["f2", "w3", "f3"]}, kind_of) == pytest.approx(4 / 6)
    assert cluster_purity({1: list(kind_of)}, kind_of) == 0.5
    assert cluster_purity({1: ["w1", "w2", "f1"], 2: ["w3"], 3: ["f2", "f3"]}, kind_of) == pytest.approx(5 / 6)
    with pytest.raises(ShapeError):
        cluster_purity({1: []}, kind_of)


def test_downsample_log_y_averages_radiance():
    from linbtf.experiments.open_questions import downsample_log_y

    Y = np.array([[1.0, 3.0, 2.0, 2.0], [1.0, 3.0, 2.0, 2.0]])  # 2 x 2 texels per row, h = w = 2
    B = np.log(Y + 1e-5)
    out = downsample_log_y(B, (2, 2), 2)
    np.testing.assert_allclose(np.exp(out) - 1e-5, [[2.0], [2.0]], rtol=1e-5)
    with pytest.raises(ShapeError):
        downsample_log_y(B, (2, 2), 3)


def test_train_refuses_what_is_not_a_fit(small_sampling):
    from linbtf.basis import train
    from linbtf.errors import ArgumentError, LinbtfError

    with pytest.raises(ArgumentError, match="got ndarray"):
        train([np.eye(361, 2)], 1)
    assert issubclass(ArgumentError, LinbtfError)


def test_train_basis_files_takes_k(tmp_path, materials):
    """The file workflow's basis size is ``k`` (``basis_size=`` deprecated): the basis equals basis.train of the
    same fits (the independent path), and a colour model without the channel is a ColorError."""
    import warnings

    from linbtf.workflows.training import train_basis_files

    files = [linbtf.io.write(tmp_path / f"{b.name}.npz", b) for b in materials[:2]]
    got = train_basis_files(files, 3, rank=8)
    ref = train([linbtf.fit(b, 8, channel="logY") for b in materials[:2]], 3)
    np.testing.assert_array_equal(got.U, ref.U)
    with pytest.warns(DeprecationWarning, match="basis_size"):
        old = train_basis_files(files, basis_size=3, rank=8)
    np.testing.assert_array_equal(old.U, ref.U)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # negative control: the new spelling does not warn
        assert train_basis_files(files, k=2, rank=8).k == 2
    with pytest.raises(ColorError, match="has channels"):
        train_basis_files(files, 3, channel="logY", color_model="rgb")
