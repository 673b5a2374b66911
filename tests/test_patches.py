"""Apparent BTFs with their cluster count chosen by held-out error (issue 17, item 3)."""

import numpy as np
import pytest

import linbtf
from linbtf.acquisition.sparse.patches import reconstruct_patches, select_patch_model, train_patches
from linbtf.errors import ShapeError


@pytest.fixture(scope="module")
def wood_data(small_sampling):
    db = linbtf.synth.database(kinds=("wood",), per_kind=4, size=8, sampling=small_sampling, rng=5)
    logs = [(b.to_color_model("ubo2014").matrix("logY").astype(np.float32), b.shape) for b in db]
    B = np.hstack([m for m, _ in logs[:2]]).astype(np.float64)
    U = np.linalg.svd(B, full_matrices=False)[0][:, :12].astype(np.float32)  # a class basis of the training pair
    return U, logs[:2], logs[2:3], logs[3]


def test_select_patch_model_keeps_the_count_with_least_held_out_error(wood_data):
    U, training, validation, _ = wood_data
    rows = np.arange(0, 361, 9)
    model, errors = select_patch_model(U, training, validation, rows, clusters=(1, 2, 4, 1000), q=8, refit=False, rng=0)
    assert sorted(errors) == [1, 2, 4]  # 1000 clusters exceed the 72 training patches: skipped
    best = min(errors, key=errors.get)
    # Reference: the errors recomputed from train_patches + reconstruct_patches directly.
    for c, e in errors.items():
        m = train_patches(U, training, clusters=c, q=8, rng=0)
        B, shape = validation[0]
        R = reconstruct_patches(m, rows, B[rows], shape)
        assert e == pytest.approx(np.linalg.norm(R - B) / np.linalg.norm(B), rel=1e-6)
    ref = train_patches(U, training, clusters=best, q=8, rng=0)
    np.testing.assert_array_equal(model.mean, ref.mean)
    # refit: the winner retrained on training + validation, a different model of the same count
    refit, _ = select_patch_model(U, training, validation, rows, clusters=(best,), q=8, rng=0)
    assert refit.clusters <= best and not np.array_equal(refit.mean, ref.mean)


def test_select_patch_model_bad_input(wood_data):
    U, training, validation, _ = wood_data
    with pytest.raises(ShapeError, match="validation"):
        select_patch_model(U, training, [], np.arange(10))
    with pytest.raises(ShapeError, match="no candidate cluster count"):
        select_patch_model(U, training, validation, np.arange(10), clusters=(0, 10_000))


def test_patches_experiment_end_to_end(tmp_path, small_sampling):
    import json

    from linbtf.experiments import patches

    res = patches.run(
        tmp_path,
        kinds=("wood",),
        train_per_kind=2,
        validation_per_kind=1,
        tests_per_kind=1,
        size=8,
        sampling=small_sampling,
        k=16,
        fractions=(0.1, 0.3),
        clusters=(1, 2),
        patch_q=8,
        candidates=16,
        progress=False,
    )
    on_disk = json.loads((tmp_path / "patches.json").read_text())
    assert on_disk["kinds"]["wood"]["results"][0]["budget"] == round(0.1 * 361)
    for r in res["kinds"]["wood"]["results"]:
        held = {int(c): e for c, e in r["held_out_error_by_clusters"].items()}
        assert r["chosen_clusters"] <= min(held, key=held.get)  # refit may leave a cluster empty, never add one
        assert r["winner"] == ("patch" if r["patch"] < r["map"] else "class basis (map)")
    assert "apparent BTF" in (tmp_path / "report.html").read_text()
    # the former keywords still work, with a warning, and give the same run; an unknown one is refused
    with pytest.warns(DeprecationWarning, match="basis_size"), pytest.warns(DeprecationWarning, match="seed"):
        old = patches.run(
            tmp_path / "old",
            kinds=("wood",),
            train_per_kind=2,
            validation_per_kind=1,
            tests_per_kind=1,
            size=8,
            sampling=small_sampling,
            basis_size=16,
            seed=0,
            fractions=(0.1, 0.3),
            clusters=(1, 2),
            patch_q=8,
            candidates=16,
            progress=False,
        )
    assert old["kinds"] == res["kinds"] and old["config"] == res["config"]
    with pytest.raises(TypeError, match="bassis_size"):
        patches.run(tmp_path / "typo", bassis_size=16)
