"""Coefficient-space comparison (issue 4, part 5): answers known by construction."""

import json

import numpy as np
import pytest
from scipy.spatial.distance import cdist

import linbtf
from linbtf.basis import train_gram
from linbtf.cli import main
from linbtf.similarity import AbrdfIndex, classify, material_distance, pairwise_distances
from linbtf.linalg import kmeans
from linbtf.errors import ArgumentError, ShapeError

KINDS = ("wood", "leather", "fabric")


@pytest.fixture(scope="module")
def db(small_sampling):
    return linbtf.synth.database(kinds=KINDS, per_kind=3, size=10, sampling=small_sampling, rng=5)


@pytest.fixture(scope="module")
def basis(db):
    return train_gram(db, 24)


def test_pairwise_distances_match_cdist(rng):
    a, b = rng.standard_normal((6, 40)), rng.standard_normal((6, 30))
    np.testing.assert_allclose(pairwise_distances(a, b), cdist(a.T, b.T), rtol=1e-9, atol=1e-12)
    with pytest.raises(ShapeError):
        pairwise_distances(a, b[:5])


def test_coefficient_distances_equal_full_space_distances(basis, db):
    X = basis.project(db[0])[:, :50]
    full = basis.reconstruct(X).astype(np.float64)  # the projected ABRDFs, n-dimensional
    np.testing.assert_allclose(pairwise_distances(X, X), cdist(full.T, full.T), rtol=1e-4, atol=1e-4)


class TestMaterialDistance:
    def test_identities(self, rng):
        X = rng.standard_normal((10, 300))
        assert material_distance(X, X) == pytest.approx(0, abs=1e-6)
        assert material_distance(X, X, method="frechet") == pytest.approx(0, abs=1e-5)
        shift = np.zeros((10, 1))
        shift[3] = 2.0
        assert material_distance(X, X + shift, method="frechet", dims=10) == pytest.approx(2.0, rel=1e-6)
        A = np.zeros((6, 50))
        A[:3] = rng.standard_normal((3, 50))
        B = np.zeros((6, 50))
        B[3:] = rng.standard_normal((3, 50))
        assert material_distance(A, B, dims=3) == pytest.approx(np.sqrt(3), rel=1e-9)

    def test_same_material_is_closer_than_another_kind(self, basis, db):
        wood, fabric = basis.project(db[0]), basis.project(db[6])
        half_a, half_b = wood[:, ::2], wood[:, 1::2]
        for method in ("subspace", "frechet"):
            assert material_distance(half_a, half_b, method=method, dims=8) < material_distance(
                half_a, fabric, method=method, dims=8
            )

    def test_unknown_method(self, rng):
        with pytest.raises(ArgumentError, match="unknown material distance"):
            material_distance(np.ones((2, 3)), np.ones((2, 3)), method="cosine")


class TestIndex:
    def test_finds_itself_and_matches_brute_force(self, basis, db):
        index = AbrdfIndex(basis)
        for b in db:
            index.add(b)
        assert index.size == sum(b.m for b in db)
        q = basis.project(db[4])[:, [7, 33]]
        dist, mats, texels = index.query(q, top=3)
        assert mats[0, 0] == db[4].name and texels[0, 0] == 7 and dist[0, 0] == pytest.approx(0, abs=1e-3)
        assert mats[1, 0] == db[4].name and texels[1, 0] == 33
        # brute force over the projected full-dimensional ABRDFs
        allX = np.hstack([basis.project(b) for b in db])
        full = basis.reconstruct(allX).astype(np.float64)
        d = cdist(basis.reconstruct(q).astype(np.float64).T, full.T)
        np.testing.assert_allclose(np.sort(d, axis=1)[:, :3], dist, rtol=1e-3, atol=1e-3)

    def test_empty(self, basis):
        with pytest.raises(ShapeError, match="empty"):
            AbrdfIndex(basis).query(np.zeros((24, 1)))


def test_kmeans_matches_scipy_on_two_materials(basis, db):
    # Since issue 17 a material's texels spread more (pigments of different lightness) than a wood and a
    # fabric differ, so 2-means splits each material alike rather than separating them; the reference is
    # scipy's k-means on the same texels: the same partition, an objective no larger.
    from scipy.cluster.vq import kmeans2

    X = np.hstack([basis.project(db[0]), basis.project(db[6])]).astype(np.float64)  # a wood and a fabric
    _, labels = kmeans(X, 2, rng=0)
    _, ref = kmeans2(X.T, 2, seed=0, minit="++")

    def inertia(lab):
        return sum(np.sum((X[:, lab == c] - X[:, lab == c].mean(axis=1, keepdims=True)) ** 2) for c in set(lab))

    assert inertia(labels) <= inertia(ref) * (1 + 1e-9)
    assert max(np.mean(labels == ref), np.mean(labels != ref)) > 0.95
    _, again = kmeans(X, 2, rng=0)
    np.testing.assert_array_equal(labels, again)


def test_classify_unseen_materials(db):
    by_kind = {k: [b for b in db if b.meta["kind"] == k] for k in KINDS}
    # Two 10 x 10 training materials per class: 8 vectors are what they share; since issue 17's richer
    # materials, 12 or more also fit the two materials' own detail and fabric's basis then codes leather best.
    bases = {k: train_gram(v[:2], 8) for k, v in by_kind.items()}
    for kind, mats in by_kind.items():
        got, errors = classify(mats[2], bases)
        assert got == kind, errors
    # negative control: with only the wrong classes there is no right answer to find
    wrong = {k: b for k, b in bases.items() if k != "wood"}
    assert classify(by_kind["wood"][2], wrong)[0] != "wood"


def test_cli_basis_search_classify(tmp_path, db, capsys):
    files = {}
    for b in db:
        files[b.name] = str(linbtf.io.write(tmp_path / f"{b.name}.npz", b))
    for kind in KINDS:
        train = [files[f"{kind}-00"], files[f"{kind}-01"]]
        assert (
            main(
                [
                    "basis",
                    "train",
                    *train,
                    "--size",
                    "8",
                    "--rank",
                    "20",
                    "--name",
                    kind,
                    "-o",
                    str(tmp_path / f"{kind}-basis.npz"),
                    "-q",
                ]
            )
            == 0
        )
    capsys.readouterr()
    assert (
        main(["classify", files["leather-02"], "--bases", *[str(tmp_path / f"{k}-basis.npz") for k in KINDS], "--json"])
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert out["class"] == "leather" and set(out["projection_errors"]) == set(KINDS)
    assert (
        main(["basis", "train", *files.values(), "--size", "24", "--rank", "30", "-o", str(tmp_path / "g.npz"), "-q"])
        == 0
    )
    capsys.readouterr()
    assert (
        main(
            [
                "search",
                files["fabric-01"],
                "--basis",
                str(tmp_path / "g.npz"),
                "--database",
                *files.values(),
                "--x",
                "3",
                "--y",
                "4",
                "--top",
                "2",
                "--json",
            ]
        )
        == 0
    )
    res = json.loads(capsys.readouterr().out)
    assert res["neighbours"][0] == {
        "material": "fabric-01",
        "texel": 3 + 10 * 4,
        "x": 3,
        "y": 4,
        "distance": pytest.approx(0, abs=1e-3),
    }
    assert main(["search", files["fabric-01"], "--basis", files["wood-00"], "--database", files["wood-00"]]) == 2


def test_cli_basis_project(tmp_path, db, capsys):
    files = [str(linbtf.io.write(tmp_path / f"{b.name}.npz", b)) for b in db]
    assert (
        main(
            [
                "basis",
                "train",
                *files[1:],
                "--size",
                "20",
                "--rank",
                "30",
                "-o",
                str(tmp_path / "g.npz"),
                "--method",
                "gram",
                "-q",
            ]
        )
        == 0
    )
    capsys.readouterr()
    assert (
        main(
            [
                "basis",
                "project",
                files[0],
                "--basis",
                str(tmp_path / "g.npz"),
                "--size",
                "15",
                "--json",
                "-o",
                str(tmp_path / "m.npz"),
                "--rank",
                "6",
            ]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    basis = linbtf.io.read(tmp_path / "g.npz")
    B = db[0].to_color_model("ubo2014").matrix("logY").astype(np.float64)
    U = basis.U[:, :15].astype(np.float64)
    expected = np.linalg.norm(B - U @ (U.T @ B)) / np.linalg.norm(B)
    assert out["size"] == 15 and out["relative_error"] == pytest.approx(expected, rel=1e-4)
    model = linbtf.io.read(tmp_path / "m.npz")
    assert model["logY"].S.shape == (6,) and model.meta["basis_size"] == 15
    # The re-factorised model is the rank-6 truncated SVD of the projection U U^T B.
    S_proj = np.linalg.svd(U @ (U.T @ B), compute_uv=False)[:6]
    assert np.allclose(model["logY"].S, S_proj, rtol=1e-4)


def test_chordal_distance_closed_forms(rng):
    from linbtf.similarity import chordal_distance

    t = 0.3
    e1 = np.array([[1.0], [0.0], [0.0]])
    assert chordal_distance(e1, np.array([[np.cos(t)], [np.sin(t)], [0.0]])) == pytest.approx(np.sin(t), rel=1e-12)
    Q, _ = np.linalg.qr(rng.standard_normal((10, 4)))
    R, _ = np.linalg.qr(rng.standard_normal((4, 4)))
    # the span, not the basis, counts; 1 - cos^2 of rounded cosines leaves sqrt(r * a few eps)
    assert chordal_distance(Q, Q @ R) == pytest.approx(0, abs=np.sqrt(64 * np.finfo(float).eps))
    assert chordal_distance(np.eye(6)[:, :3], np.eye(6)[:, 3:]) == pytest.approx(np.sqrt(3), rel=1e-12)
    with pytest.raises(ShapeError):
        chordal_distance(np.eye(3), np.eye(4))


def test_search_names_pixels_of_masked_photographs(tmp_path, db, capsys):
    """--x/--y and the hits are pixels of the image a masked capture came from, not its column numbers."""
    src = db[0]
    H, W = src.shape
    keep = np.flatnonzero((np.arange(H * W) % 3) != 0)  # a mask: two of every three pixels
    masked = linbtf.Btf(
        src.data[:, :, keep],
        src.sampling,
        (1, keep.size),
        name="masked",
        meta={"pixels": keep.tolist(), "image_shape": [H, W]},
    )
    q = linbtf.io.write(tmp_path / "q.npz", masked)
    basis = linbtf.basis.train([linbtf.fit(src, 12)], 8)
    b = linbtf.io.write(tmp_path / "b.npz", basis)
    x, y = 3, 2  # flat 3 + 2 W = 23 for W = 10: inside the mask (23 % 3 != 0)
    assert (x + W * y) % 3 != 0
    assert (
        main(["search", str(q), "--basis", str(b), "--database", str(q), "--x", str(x), "--y", str(y), "--json"]) == 0
    )
    out = json.loads(capsys.readouterr().out)
    top = out["neighbours"][0]
    # the query itself is in the database: its own pixel, at distance 0, named in the image
    assert (top["x"], top["y"], top["distance"]) == (x, y, pytest.approx(0.0, abs=1e-6))
    assert top["texel"] == int(np.flatnonzero(keep == x + W * y)[0])
    # Control: a pixel outside the mask is refused in one line, not read as another column.
    assert main(["search", str(q), "--basis", str(b), "--database", str(q), "--x", "0", "--y", "0"]) == 2
    assert "outside its mask" in capsys.readouterr().err
