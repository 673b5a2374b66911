"""linbtf.workflows.compare and `linbtf compare`: measures against their closed forms, maps, policy."""

import json

import numpy as np
import pytest

import linbtf
from linbtf.cli import main
from linbtf.color import RGB_TO_YUV
from linbtf.errors import ArgumentError, ColorError, RankError, ShapeError
from linbtf.workflows import compare, to_image


@pytest.fixture(scope="module")
def pair(small_sampling):
    rng = np.random.default_rng(3)
    a = rng.uniform(0.05, 1.0, (3, small_sampling.n, 6 * 5))
    b = a * (1 + 0.05 * rng.standard_normal(a.shape))
    b = np.abs(b)
    return (linbtf.Btf(a, small_sampling, (6, 5), name="a"), linbtf.Btf(b, small_sampling, (6, 5), name="b"))


def test_measures_match_their_formulas(pair):
    A, B = pair
    c = compare(A, B)
    a, b = A.data.astype(np.float64), B.data.astype(np.float64)
    for i, ch in enumerate("RGB"):
        assert c.relative_error[ch] == pytest.approx(np.linalg.norm(a[i] - b[i]) / np.linalg.norm(a[i]), rel=1e-6)
        peak = a[i].max() - a[i].min()
        assert c.psnr[ch] == pytest.approx(10 * np.log10(peak**2 / np.mean((a[i] - b[i]) ** 2)), rel=1e-6)
    assert c.relative_error["RGB"] == pytest.approx(np.linalg.norm(a - b) / np.linalg.norm(a), rel=1e-6)
    ya, yb = np.tensordot(RGB_TO_YUV[0], a, 1), np.tensordot(RGB_TO_YUV[0], b, 1)
    ly = np.log(ya + 1e-5) - np.log(yb + 1e-5)
    assert c.rmse_log_y == pytest.approx(np.sqrt(np.mean(ly**2)), rel=1e-5)
    row = 7
    assert c.texture_errors[row] == pytest.approx(
        np.linalg.norm(a[:, row] - b[:, row]) / np.linalg.norm(a[:, row]), rel=1e-5
    )
    assert c.texel_errors.shape == (30,) and c.floored == 0
    # Negative control: a BTF against itself is exact.
    same = compare(A, A)
    assert same.relative_error["RGB"] == 0 and same.rmse_log_y == 0


def test_log_y_rmse_does_not_change_with_exposure(pair):
    A, B = pair
    c1 = compare(A, B)
    c100 = compare(linbtf.Btf(A.data * 100, A.sampling, A.shape), linbtf.Btf(B.data * 100, B.sampling, B.shape))
    # Invariant up to eps = 1e-5 against values >= 0.05 (relative effect < 1e-3).
    assert c100.rmse_log_y == pytest.approx(c1.rmse_log_y, rel=1e-3)
    assert c100.relative_error["RGB"] == pytest.approx(c1.relative_error["RGB"], rel=1e-5)


def test_model_candidate_equals_its_own_error(pair):
    A, _ = pair
    model = linbtf.fit(A, 4, color_model="rgb", method="exact")
    c = compare(A, model)
    own = model.relative_error(A)
    for ch in "RGB":
        assert c.relative_error[ch] == pytest.approx(own[ch], rel=1e-4)
    assert c.rank == 4
    c2 = compare(A, model, rank=2)
    assert c2.relative_error["R"] == pytest.approx(model.truncate(2).relative_error(A)["R"], rel=1e-4)
    with pytest.raises(RankError, match=r"rank must be an integer in \[1, 4\]"):
        compare(A, model, rank=5)
    with pytest.raises(RankError, match="rank"):
        compare(A, model, rank=True)  # a bool is not a rank
    with pytest.raises(ArgumentError, match="not to a BTF"):
        compare(A, A, rank=2)
    with pytest.raises(ArgumentError, match="expected a file, a Btf or a LinearModel, got ndarray"):
        compare(A, A.data)


def test_negative_policy(pair, small_sampling):
    A, _ = pair
    low = linbtf.fit(A, 1, color_model="rgb", method="exact")
    negatives = int((low.reconstruct().data < 0).sum())
    c = compare(A, low)
    assert c.floored == negatives
    bad = A.data.copy()
    bad[1, 5, 7] = -0.25
    with pytest.raises(ColorError, match=r"channel G, row 5, column 7"):
        compare(linbtf.Btf(bad, small_sampling, A.shape, name="neg"), A)


def test_sizes_must_match(pair, small_sampling):
    A, _ = pair
    other = linbtf.Btf(np.ones((3, small_sampling.n, 6)), small_sampling, (2, 3))
    with pytest.raises(ShapeError, match="does not match"):
        compare(A, other)


def test_masked_maps_go_back_into_the_image(small_sampling):
    rng = np.random.default_rng(1)
    pixels = np.array([1, 4, 5, 11])
    A = linbtf.Btf(
        rng.uniform(0.1, 1, (3, small_sampling.n, 4)),
        small_sampling,
        (1, 4),
        meta={"pixels": pixels, "image_shape": [3, 4]},
    )
    img = to_image(np.arange(4.0), A, fill=-1)
    expect = np.full(12, -1.0)
    expect[pixels] = np.arange(4)
    assert np.array_equal(img, expect.reshape(3, 4))


def test_cli_compare_json_and_maps(tmp_path, capsys, pair):
    A, B = pair
    linbtf.io.write(tmp_path / "a.npz", A)
    linbtf.io.write(tmp_path / "b.zarr", B)
    assert (
        main(["compare", str(tmp_path / "a.npz"), str(tmp_path / "b.zarr"), "--json", "-o", str(tmp_path / "maps")])
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert out["relative_error"]["RGB"] == pytest.approx(compare(A, B).relative_error["RGB"], rel=1e-6)
    assert len(out["texture_errors"]) == A.n
    for name in ("relative_error.png", "log_y_error.png"):
        assert (tmp_path / "maps" / name).read_bytes()[:4] == b"\x89PNG"
    assert main(["compare", str(tmp_path / "a.npz"), str(tmp_path / "b.zarr")]) == 0
    assert "RMSE of log Y" in capsys.readouterr().out
