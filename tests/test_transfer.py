"""linbtf.render.transfer_basis: a basis brought to another sampling's directions."""

from __future__ import annotations

import numpy as np
import pytest

from linbtf.acquisition import sparse as sp
from linbtf.basis import Basis, train_gram
from linbtf.btf import Btf
from linbtf.errors import AcquisitionError, SamplingError, ShapeError
from linbtf.render import transfer_basis
from linbtf.sampling import Sampling, ring_directions

EPS32 = np.finfo(np.float32).eps
VIEW = np.array([[0.0, 0.0, 1.0]])


def _affine_data(lights: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Columns that are affine functions of the light direction: [1, x, y, z] X."""
    return np.c_[np.ones(len(lights)), lights] @ X


@pytest.fixture(scope="module")
def affine():
    """A basis trained at 34 lights on affine data, and 27 other lights to bring it to."""
    src = Sampling.tensor(ring_directions([12, 35, 58, 75], [4, 8, 10, 12]), VIEW)
    dst = Sampling.tensor(ring_directions([20, 47, 68], [6, 9, 12], offsets_deg=[13, 7, 3]), VIEW)
    X = np.random.default_rng(0).standard_normal((4, 500)) * [[3.0], [1.0], [0.5], [0.8]] + [[4.0], [0], [0], [0]]
    B = _affine_data(src.light, X).astype(np.float32)
    basis = train_gram(
        [Btf(B[None], src, (1, B.shape[1]), color_model="custom", channels=("logY",))], 4, color_model="custom"
    )
    return basis, dst, X


def test_same_sampling_by_interpolation_is_the_basis(affine):
    basis, _, _ = affine
    same = transfer_basis(basis, basis.sampling, method="interpolate")
    U = basis.U.astype(np.float64)
    V = same.U.astype(np.float64)
    np.testing.assert_allclose(V @ V.T, U @ U.T, atol=50 * EPS32)
    np.testing.assert_allclose(same.S, basis.S, rtol=50 * EPS32)
    # the moved prior describes the same coefficients: U mean is the training data's mean column
    np.testing.assert_allclose(
        V @ np.asarray(same.meta["coefficient_mean"]), U @ np.asarray(basis.meta["coefficient_mean"]), atol=1e-4
    )
    assert same.meta["transfer_method"] == "interpolate" and same.sampling is basis.sampling


def test_smooth_transfer_reproduces_affine_functions_elsewhere(affine):
    """The smooth representation reproduces affine functions of the light exactly, so the transferred basis
    codes the same materials at the new lights, and its moved prior is theirs (coefficient_prior of the data)."""
    basis, dst, X = affine
    moved = transfer_basis(basis, dst, method="smooth")
    B = _affine_data(dst.light, X)
    err = float(moved.projection_error(B.astype(np.float32), [4])[0])
    assert err < 1e-4
    mean, var = sp.coefficient_prior(moved, [B])
    np.testing.assert_allclose(moved.meta["coefficient_mean"], mean, rtol=1e-4, atol=1e-4 * np.abs(mean).max())
    np.testing.assert_allclose(moved.meta["coefficient_var"], var, rtol=1e-3, atol=1e-4 * var.max())
    # negative control: the nearest training light is no function of the direction between them
    near = transfer_basis(basis, dst, method="nearest")
    assert float(near.projection_error(B.astype(np.float32), [4])[0]) > 100 * err


def test_without_a_prior_none_is_invented(affine):
    basis, dst, _ = affine
    bare = Basis(basis.U, basis.S, basis.sampling, channel="logY", color_model="custom")
    moved = transfer_basis(bare, dst, method="smooth")
    assert "coefficient_mean" not in moved.meta and moved.k == 4 and moved.sampling is dst


def test_bad_input(affine):
    basis, dst, _ = affine
    with pytest.raises(SamplingError, match="Sampling"):
        transfer_basis(basis, dst.light)
    with pytest.raises(ShapeError, match="method"):
        transfer_basis(basis, dst, method="cubic")


def test_psm_transferred_basis_beats_ptm():
    """psm: a basis of five objects at 11 lights, brought to the 12th, reconstructs the sixth object from s of
    its 12 images better than PTM fitted to the same images (benchmarks/transfer.py measures every round)."""
    from linbtf.io import load_psm, psm_objects
    from linbtf.io.psm import default_folder

    folder = default_folder()
    if folder is None:
        pytest.skip("psm photographs not found (shared/data/psm beside the repository)")
    names = [o for o in psm_objects(folder) if o != "chrome"]
    Y = {o: np.ascontiguousarray(load_psm(folder, o).to_color_model("ubo2014").matrix("logY")[:, ::4]) for o in names}
    sampling = load_psm(folder, names[0]).sampling
    keep = np.array([r for r in range(sampling.n) if r != 4])
    src = train_gram(
        [
            Btf(
                Y[o][keep][None],
                sampling.subset(keep),
                (1, Y[o].shape[1]),
                color_model="custom",
                channels=("logY",),
                name=o,
            )
            for o in names[1:]
        ],
        keep.size,
        color_model="custom",
    )
    moved = transfer_basis(src, sampling)
    T = Y[names[0]]
    for s in (6, 9):
        rows = sp.plan_acquisition(moved, s, method="greedy", rng=0).rows
        rec = sp.reconstruct(moved, rows, T[rows], method="tikhonov")
        ptm = sp.ptm_fill(sampling, rows, T[rows])
        err, err_ptm = np.linalg.norm(rec - T), np.linalg.norm(ptm - T)
        assert err < err_ptm, (s, err, err_ptm)
    # negative control: without the moved prior (a bare transferred basis, zero mean) Tikhonov is refused
    # below s = k rather than collapsing
    bare = Basis(moved.U, moved.S, sampling, channel="logY", color_model="custom")
    with pytest.raises(AcquisitionError, match="no prior mean"):
        sp.reconstruct(bare, rows, T[rows], method="tikhonov")


def test_cli_basis_transfer(affine, tmp_path, capsys):
    """`linbtf basis transfer BASIS --to FILE -o OUT`: the library's transfer, written; bad input one line, exit 2."""
    import json

    import linbtf
    from linbtf.cli import main

    basis, dst, X = affine
    linbtf.io.write(tmp_path / "b.npz", basis)
    target = Btf(
        _affine_data(dst.light, X).astype(np.float32)[None],
        dst,
        (1, X.shape[1]),
        color_model="custom",
        channels=("logY",),
    )
    linbtf.io.write(tmp_path / "t.npz", target)
    args = [
        "basis",
        "transfer",
        str(tmp_path / "b.npz"),
        "--to",
        str(tmp_path / "t.npz"),
        "-o",
        str(tmp_path / "m.npz"),
    ]
    assert main([*args, "--method", "smooth", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["angle_pairs"] == dst.n and res["size"] == 4 and res["prior"] is True and res["method"] == "smooth"
    got = linbtf.io.read(tmp_path / "m.npz")
    want = transfer_basis(basis, dst, method="smooth")
    np.testing.assert_allclose(got.U, want.U, atol=1e-6)
    np.testing.assert_allclose(got.meta["coefficient_mean"], want.meta["coefficient_mean"], rtol=1e-6)
    # the written basis codes the target capture (its affine columns) as the library's does
    assert float(got.projection_error(target.matrix("logY"), [4])[0]) < 1e-4
    # an existing output without --force, a missing target, a file that holds no basis: one line, exit 2
    assert main(args) == 2
    assert main([*args[:4], str(tmp_path / "none.npz"), "-o", str(tmp_path / "x.npz")]) == 2
    assert (
        main(
            [
                "basis",
                "transfer",
                str(tmp_path / "t.npz"),
                "--to",
                str(tmp_path / "t.npz"),
                "-o",
                str(tmp_path / "y.npz"),
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert "exists" in err and "not a basis" in err and not (tmp_path / "x.npz").exists()
