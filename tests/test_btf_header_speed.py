"""``.btf`` at the speed of the header (issue 26, item 3): ``info`` reads the header and the sizes only, and
the factors are orthonormalised, where a model is needed, by QR of the two thin factors."""

import json

import numpy as np
import pytest

import linbtf
from linbtf import io
from linbtf.cli import main
from linbtf.io.ubo import decode


@pytest.fixture
def btf_file(tmp_path, wood_small):
    model = linbtf.fit(wood_small, 10, method="exact")
    return io.write_dfmf(tmp_path / "w.btf", model, dtype="single"), model


def test_info_reads_no_factor(btf_file, monkeypatch, capsys):
    path, model = btf_file
    assert main(["info", str(path), "--json"]) == 0
    before = json.loads(capsys.readouterr().out)

    def refuse(*a, **k):
        raise AssertionError("info decoded the factors")

    monkeypatch.setattr(decode, "orthonormal_model", refuse)
    monkeypatch.setattr(io.ubo.UboFile, "factors", refuse)
    assert main(["info", str(path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info == before
    # What info says is what the file holds (the model written), not a guess from the header.
    assert info["kind"] == "model" and info["components"] == model.ranks
    assert (info["height"], info["width"]) == tuple(model.shape) and info["texels"] == model.shape[0] * model.shape[1]
    assert info["sampling"]["angle_pairs"] == model.sampling.n and info["color_model"] == model.color_model
    # Negative control: reading the model does go through the patched function.
    with pytest.raises(AssertionError, match="decoded the factors"):
        io.read(path, kind="model")


def _householder(U, SxV):
    """The former orthonormalisation, written out: numpy's Householder QR of both factors, SVD of the core."""
    Qu, Ru = np.linalg.qr(U.astype(np.float64))
    Qv, Rv = np.linalg.qr(SxV.astype(np.float64))
    a, s, bt = np.linalg.svd(Ru @ Rv.T)
    return Qu @ a, s, Qv @ bt.T


def _compare(cm, U, SxV):
    u, s, v = _householder(U, SxV)
    eps32 = float(np.finfo(np.float32).eps)
    k = s.size
    # S to float32 rounding of the largest; the product and the subspaces (sign-free) likewise.
    np.testing.assert_allclose(cm.S, s, rtol=0, atol=16 * eps32 * s[0])
    np.testing.assert_allclose((cm.U * cm.S) @ cm.V.T, U.astype(np.float64) @ SxV.T.astype(np.float64),
                               rtol=0, atol=64 * eps32 * s[0])
    for got, ref in ((cm.U, u), (cm.V, v)):
        np.testing.assert_allclose(got.T @ got, np.eye(k), atol=64 * eps32)
        if s.size > 1 and s[1] < (1 - 1e-3) * s[0]:  # a distinct leading singular value: the same vector up to sign
            assert abs(abs(float(got[:, 0] @ ref[:, 0])) - 1) < 1e3 * eps32


def test_qr_orthonormalisation_equals_householder(btf_file):
    path, _ = btf_file
    f = io.open_btf(path)
    for c in range(len(f.channel_names)):
        U, _, SxV = f.factors(c)
        _compare(decode.orthonormal_model(U, SxV), U, SxV)


def test_ill_conditioned_and_rank_deficient_factors_fall_back(monkeypatch):
    rng = np.random.default_rng(3)
    n, m, k = 200, 60, 8
    U = rng.standard_normal((n, k))
    U[:, -1] = U[:, 0] + 1e-9 * rng.standard_normal(n)  # nearly dependent columns: Cholesky QR may not
    SxV = rng.standard_normal((m, k)) * np.logspace(0, -12, k)  # singular values over 12 decades: scaled away
    calls = []
    householder = np.linalg.qr

    def spy(A, *a, **kw):
        calls.append(A.shape)
        return householder(A, *a, **kw)

    monkeypatch.setattr(decode.np.linalg, "qr", spy)
    cm = decode.orthonormal_model(U, SxV)
    assert calls == [(n, k)]  # U went to Householder; S x V, badly scaled but well-conditioned, did not
    _compare(cm, U, SxV)
    calls.clear()
    # Negative control: well-conditioned factors take the Cholesky QR (no Householder call).
    good = rng.standard_normal((n, k))
    decode.orthonormal_model(good, SxV)
    assert not calls
