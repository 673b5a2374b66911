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
    np.testing.assert_allclose(
        (cm.U * cm.S) @ cm.V.T, U.astype(np.float64) @ SxV.T.astype(np.float64), rtol=0, atol=64 * eps32 * s[0]
    )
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


@pytest.mark.parametrize("rank", [2, 4])  # 2 <= k / 4: the leading triplets alone (eigh); 4: the full SVD's
def test_to_model_at_a_rank_is_the_leading_triplets(btf_file, rank):
    from linbtf.errors import RankError

    path, _ = btf_file
    f = io.open_btf(path)
    full, part = f.to_model(), f.to_model(rank=rank)
    eps32 = float(np.finfo(np.float32).eps)
    for ch, cm in part.channels.items():
        ref = full.channels[ch]
        assert cm.rank == rank
        np.testing.assert_allclose(cm.S, ref.S[:rank], rtol=16 * eps32)
        # The best rank-r model of the stored one: the same product, and the same vectors up to sign.
        np.testing.assert_allclose(
            (cm.U * cm.S) @ cm.V.T,
            (ref.U[:, :rank] * ref.S[:rank]) @ ref.V[:, :rank].T,
            rtol=0,
            atol=64 * eps32 * float(ref.S[0]),
        )
        for got, want in ((cm.U, ref.U[:, :rank]), (cm.V, ref.V[:, :rank])):
            np.testing.assert_allclose(got.T @ got, np.eye(rank), atol=64 * eps32)
            np.testing.assert_allclose(np.abs(np.sum(got * want, axis=0)), 1, atol=1e3 * eps32)
    for bad in (0, 11, 2.5, True):
        with pytest.raises(RankError, match=r"rank must be an integer in \[1, 10\]"):
            f.to_model(rank=bad)


def test_leading_svd_refuses_what_squaring_would_spoil():
    rng = np.random.default_rng(1)
    Q1, _ = np.linalg.qr(rng.standard_normal((40, 40)))
    Q2, _ = np.linalg.qr(rng.standard_normal((40, 40)))
    spread = (Q1 * np.logspace(0, -8, 40)) @ Q2.T
    a, s, b = decode._leading_svd(spread, 5)
    np.testing.assert_allclose(s, np.logspace(0, -8, 40)[:5], rtol=1e-10)
    np.testing.assert_allclose(np.abs(np.sum(a * Q1[:, :5], axis=0)), 1, atol=1e-10)
    assert decode._leading_svd(spread, 30) is None  # s_30 / s_1 = 2e-6: the full SVD instead


def test_render_material_of_a_btf_at_a_rank(btf_file):
    pytest.importorskip("mitsuba")
    from linbtf.render.mitsuba import load_material

    path, _ = btf_file
    mat = load_material(path, rank=3)
    ref = io.open_btf(path).to_model(rank=3)
    assert mat.source.ranks == ref.ranks == {ch: 3 for ch in ref.channels} and mat.rank == 3


def test_synth_to_btf_shows_the_fit(tmp_path, capsys, monkeypatch):
    # The .btf's full-rank fit is the long part of `synth -o x.btf`: it has a progress bar on a terminal
    # (stderr taken for one here; tests/test_cli_progress_interrupt.py runs a real pseudo-terminal); -q silences it.
    import sys

    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    assert main(["synth", "fabric", "--size", "4", "--sampling", "ubo2003", "-o", str(tmp_path / "a.btf")]) == 0
    err = capsys.readouterr().err
    assert "fit fabric" in err and "channel/s" in err and "written in" in err
    assert main(["synth", "fabric", "--size", "4", "--sampling", "ubo2003", "-o", str(tmp_path / "b.btf"), "-q"]) == 0
    assert "fit fabric" not in capsys.readouterr().err


@pytest.mark.parametrize("cond, choleskys, householder", [(1e1, 1, False), (1e4, 2, False), (1e10, 1, True)])
def test_qr_paths_are_orthogonal_to_float64_rounding(monkeypatch, cond, choleskys, householder):
    # A factor of a given condition number, its columns mixed so that scaling them does not undo it.
    rng = np.random.default_rng(7)
    n, k = 300, 12
    Q0, _ = np.linalg.qr(rng.standard_normal((n, k)))
    W, _ = np.linalg.qr(rng.standard_normal((k, k)))
    A = (Q0 * np.logspace(0, -np.log10(cond), k)) @ W
    counts = {"cholesky": 0, "qr": 0}
    chol, qr = np.linalg.cholesky, np.linalg.qr
    monkeypatch.setattr(
        decode.np.linalg, "cholesky", lambda G: counts.__setitem__("cholesky", counts["cholesky"] + 1) or chol(G)
    )
    monkeypatch.setattr(decode.np.linalg, "qr", lambda M: counts.__setitem__("qr", counts["qr"] + 1) or qr(M))
    R, apply = decode._qr(A)
    Q = apply(np.eye(k))
    assert counts == {"cholesky": choleskys, "qr": int(householder)}
    eps = float(np.finfo(np.float64).eps)
    # Orthogonal far below float32 in every regime (one pass: eps * cond(G) by design), and exact.
    assert np.abs(Q.T @ Q - np.eye(k)).max() < (1e-9 if choleskys == 1 else 1e3 * eps)
    assert np.abs(Q @ R - A).max() < 1e3 * eps * np.abs(A).max()
    assert np.allclose(np.tril(R, -1), 0)  # R upper triangular: the QR, not any factorisation
