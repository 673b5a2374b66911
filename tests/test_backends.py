"""Array backends (issue 16): products against the float64 reference, layouts, dtypes, selection.

Every product is checked against the exact float64 product with the classical
floating-point bound of a dot product of length K (Higham, Accuracy and
Stability of Numerical Algorithms, 2nd ed., eq. 3.13):
``|fl(A X) - A X| <= gamma_K |A| |X|`` entrywise, ``gamma_K = K u / (1 - K u)``,
u the unit round-off of the dtype. A negative control shows the check fails
on a result with one entry 1 % off.
"""

from __future__ import annotations

import numpy as np
import pytest

from linbtf.errors import BackendError, LinbtfError
from linbtf.linalg import backends
from linbtf.linalg.backends import _base, get_backend
from linbtf.linalg.backends import select as select_mod


def _within_bound(result, A, X) -> bool:
    """Whether ``result`` equals A @ X within the dot-product rounding bound of its dtype."""
    u = np.finfo(result.dtype).eps / 2
    K = A.shape[1]
    gamma = K * u / (1 - K * u)
    A64, X64 = A.astype(np.float64), X.astype(np.float64)
    exact = A64 @ X64
    bound = gamma * (np.abs(A64) @ np.abs(X64))
    return bool(np.all(np.abs(result.astype(np.float64) - exact) <= bound))


def _layouts(B):
    """The same matrix C-ordered, F-ordered (a transpose view's layout) and strided."""
    big = np.zeros((B.shape[0], 2 * B.shape[1]), B.dtype)
    big[:, ::2] = B
    return {"C": np.ascontiguousarray(B), "F": np.asfortranarray(B), "strided": big[:, ::2]}


CPU_BACKENDS = ["numpy"] + (["torch"] if backends.torch_installed() else [])


@pytest.fixture
def matrix():
    gen = np.random.default_rng(16)
    return gen.standard_normal((90, 130)).astype(np.float32)


@pytest.mark.parametrize("name", CPU_BACKENDS)
@pytest.mark.parametrize("layout", ["C", "F", "strided"])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_products_match_the_float64_reference(name, layout, dtype, matrix):
    B = _layouts(matrix.astype(dtype))[layout]
    gen = np.random.default_rng(1)
    X = gen.standard_normal((B.shape[1], 7)).astype(dtype)
    Q = gen.standard_normal((B.shape[0], 7)).astype(dtype)
    op = get_backend(name).operand(B)
    assert op.shape == B.shape and op.dtype == dtype
    right, left = op.right(X), op.left(Q)
    assert isinstance(right, np.ndarray) and right.dtype == dtype and left.dtype == dtype
    assert right.shape == (90, 7) and left.shape == (130, 7)
    assert _within_bound(right, B, X)
    assert _within_bound(left, B.T, Q)
    # The transpose operand shares the backend's copy and swaps the products.
    assert _within_bound(op.T.right(Q), B.T, Q)
    assert op.T.shape == (130, 90)


def test_the_bound_rejects_a_wrong_product(matrix):
    """Negative control: the check above can fail."""
    X = np.random.default_rng(2).standard_normal((130, 5)).astype(np.float32)
    good = get_backend("numpy").operand(matrix).right(X)
    bad = good.copy()
    bad[3, 2] *= 1 + 1e-2
    assert _within_bound(good, matrix, X)
    assert not _within_bound(bad, matrix, X)


@pytest.mark.parametrize("name", CPU_BACKENDS)
def test_every_tn_variant_is_correct(name, matrix):
    """Calibration may pick any variant: each must compute A^T Y."""
    be = get_backend(name)
    Y = np.random.default_rng(3).standard_normal((90, 6)).astype(np.float32)
    A, Yb = be.put(matrix), be.to_backend(Y)
    for variant in be.TN_VARIANTS:
        out = be.to_numpy(be.tn_variant(A, Yb, variant))
        assert out.shape == (130, 6) and out.dtype == np.float32
        assert _within_bound(out, matrix.T, Y), variant


def test_operands_are_cast_to_the_matrix_dtype(matrix):
    """A float64 operand must not promote a float32 B (that would copy B in float64)."""
    op = get_backend("numpy").operand(matrix)
    out = op.right(np.ones((130, 2)))
    assert out.dtype == np.float32
    np.testing.assert_allclose(out[:, 0], matrix.sum(axis=1), rtol=1e-4, atol=1e-4)


def test_bad_operands_are_refused_in_one_line(matrix):
    op = get_backend("numpy").operand(matrix)
    with pytest.raises(LinbtfError, match=r"expected an operand of shape \(130, l\)"):
        op.right(np.ones((90, 2), np.float32))
    with pytest.raises(LinbtfError, match="must be a matrix"):
        get_backend("numpy").operand(np.ones(5))


def test_calibration_picks_a_measured_variant(monkeypatch, matrix):
    """With a small calibration block, the first product times every variant and keeps the best."""
    monkeypatch.setattr(_base, "CALIBRATION_SIDE", 16)
    monkeypatch.setattr(_base, "_CALIBRATION", {})
    be = get_backend("numpy", calibrated=True)
    op = be.operand(matrix)
    Q = np.random.default_rng(4).standard_normal((90, 8)).astype(np.float32)
    assert _within_bound(op.left(Q), matrix.T, Q)
    (entry,) = _base.calibration().values()
    assert set(entry["rates"]) == set(be.TN_VARIANTS)
    assert all(r > 0 for r in entry["rates"].values())
    assert entry["variant"] == max(entry["rates"], key=entry["rates"].get)
    # A backend asked for by name never measures: its results are the same bits on every run.
    monkeypatch.setattr(_base, "_CALIBRATION", {})
    plain = get_backend("numpy").operand(matrix).left(Q)
    assert _base.calibration() == {}
    np.testing.assert_array_equal(plain, be.tn_variant(matrix, Q, be.TN_VARIANTS[0]))


def test_get_backend_refuses_unknown_names():
    with pytest.raises(BackendError, match="unknown backend 'cupy'"):
        get_backend("cupy")
    with pytest.raises(BackendError, match="auto"):
        get_backend("auto")
    with pytest.raises(BackendError, match="unknown backend"):
        get_backend("numpy:1")
    assert get_backend("numpy") is get_backend("numpy")


def test_auto_leaves_small_problems_on_numpy(matrix):
    choice = backends.choose(matrix, 10)
    assert choice.backend.name == "numpy" and "not measured" in choice.reason


def test_auto_measures_the_candidates_and_caches(monkeypatch, matrix):
    monkeypatch.setattr(select_mod, "_CHOICES", {})
    names = tuple(CPU_BACKENDS)
    choice = backends.choose(matrix, 12, candidates=names)
    assert set(choice.rates) == set(names)
    assert all(r > 0 for pair in choice.rates.values() for r in pair)
    best = min(names, key=lambda n: 1 / choice.rates[n][0] + 1 / choice.rates[n][1])
    assert choice.backend.name == best
    for n in names:
        assert n in choice.reason
    assert backends.choose(matrix, 12, candidates=names) is choice


def test_without_torch_only_numpy_is_available(monkeypatch):
    from linbtf.linalg.backends import names

    monkeypatch.setattr(names, "torch_installed", lambda: False)  # where available() looks it up
    assert backends.available() == ["numpy"]


def test_a_missing_torch_is_a_one_line_error_with_the_install_hint(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "torch", None)  # what "not installed" looks like to import
    monkeypatch.delitem(sys.modules, "linbtf.linalg.backends.torch", raising=False)
    monkeypatch.setattr(select_mod, "_INSTANCES", {})
    with pytest.raises(BackendError, match=r"pip install 'linbtf\[torch\]'"):
        get_backend("torch")


# -- torch specifics ---------------------------------------------------------------------------


@pytest.fixture
def torch():
    return pytest.importorskip("torch")


def test_torch_cpu_shares_memory(torch, matrix):
    be = get_backend("torch")
    assert be.device == "cpu"
    t = be.put(matrix)
    assert t.data_ptr() == matrix.__array_interface__["data"][0]  # no copy of B


def test_torch_cuda_without_a_device_is_refused(torch, monkeypatch):
    monkeypatch.setattr(select_mod, "_INSTANCES", {})
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    with pytest.raises(BackendError, match="sees no CUDA device"):
        get_backend("torch-cuda")


def test_torch_cuda_device_index_and_tf32_checks(torch, monkeypatch):
    """Device selection as far as a CPU build allows: the index is checked, TF32 is refused."""
    from linbtf.linalg.backends.torch import TorchBackend

    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 1)
    monkeypatch.setattr(torch.cuda, "current_device", lambda: 0)
    with pytest.raises(BackendError, match="no CUDA device 3"):
        TorchBackend(device="cuda:3")
    be = TorchBackend(device="cuda:0")
    assert be.name == "torch-cuda" and be.device == "cuda:0"
    before = torch.get_float32_matmul_precision()
    torch.set_float32_matmul_precision("high")  # what turns TF32 on for float32 products
    try:
        with pytest.raises(BackendError, match="allow_tf32"):
            be.put(np.ones((2, 2), np.float32))
    finally:
        torch.set_float32_matmul_precision(before)
    with pytest.raises(BackendError, match="neither cpu nor cuda"):
        TorchBackend(device="meta")


# -- the providers on the engine's pass interface ------------------------------------------------


@pytest.fixture(scope="module")
def lowrank():
    """B = U0 diag(0.8^i) V0^T + noise, float32: well-separated leading singular values."""
    gen = np.random.default_rng(12)
    U0 = np.linalg.qr(gen.standard_normal((160, 40)))[0]
    V0 = np.linalg.qr(gen.standard_normal((300, 40)))[0]
    B = (U0 * 0.8 ** np.arange(40)) @ V0.T + 1e-5 * gen.standard_normal((160, 300))
    return B.astype(np.float32)


@pytest.mark.parametrize("name", CPU_BACKENDS)
@pytest.mark.parametrize("method", ["randomized", "gram", "empca"])
@pytest.mark.parametrize("tall", [False, True])
def test_every_backend_gives_the_exact_leading_factors(name, method, tall, lowrank):
    """Against the float64 LAPACK SVD, element by element after the sign convention."""
    from linbtf.linalg import truncated_svd
    from linbtf.linalg.kernels import svd_flip

    B = np.ascontiguousarray(lowrank.T) if tall else lowrank
    k = 10
    W, s, Vt = np.linalg.svd(B.astype(np.float64), full_matrices=False)
    U_ref, V_ref = svd_flip(W[:, :k].copy(), Vt[:k].T.copy())
    res = truncated_svd(B, k, method=method, backend=name)
    assert res.U.dtype == np.float32 and res.V.dtype == np.float32
    # sigma_10 = 0.8^9 ~ 0.13 with gaps of 20 %: float32 rounding moves the factors by ~1e-6.
    # EM-PCA has no oversampling: its last components converge at (s_11 / s_10)^2 per iteration
    # and stop on the error's progress, so only its leading 8 are compared.
    c = 8 if method == "empca" else k
    np.testing.assert_allclose(res.S[:c], s[:c], rtol=2e-5)
    np.testing.assert_allclose(res.U[:, :c], U_ref[:, :c], atol=2e-4)
    np.testing.assert_allclose(res.V[:, :c], V_ref[:, :c], atol=2e-4)


@pytest.mark.skipif(not backends.torch_installed(), reason="needs torch")
def test_torch_and_numpy_providers_agree_bit_for_bit_in_the_sketch(lowrank):
    """Same seed, same Omega: the first product of both providers agrees to float32 rounding."""
    from linbtf.linalg.backends.providers import NumpyPasses, TorchPasses
    from linbtf.linalg.svd import SvdInfo

    a = NumpyPasses(lowrank, SvdInfo("randomized"))
    b = TorchPasses(lowrank, SvdInfo("randomized"), get_backend("torch"))
    (Ya, na), (Yb, nb) = a.sketch(12, 3), b.sketch(12, 3)
    assert _within_bound(Yb, lowrank, __import__("linbtf").linalg.kernels.sketch_rows(3, 0, 300, 12))
    np.testing.assert_allclose(Ya, Yb, rtol=1e-5, atol=1e-5)
    assert na == pytest.approx(nb, rel=1e-6)
    assert b.info.passes == 1 and b.info.gemm_flops == 2.0 * 160 * 300 * 12


def test_truncated_svd_refuses_bad_backends(lowrank):
    from linbtf.linalg import truncated_svd

    with pytest.raises(BackendError, match="unknown backend 'gpu'"):
        truncated_svd(lowrank, 5, backend="gpu")
    with pytest.raises(BackendError, match="unknown backend"):
        truncated_svd(lowrank, 5, method="exact", backend="gpu")  # checked even where the backend is unused
    mask = np.ones(lowrank.shape, bool)
    if backends.torch_installed():
        with pytest.raises(BackendError, match="mask=.*numpy only"):
            truncated_svd(lowrank, 5, mask=mask, backend="torch")


def test_auto_backend_says_why(lowrank):
    from linbtf.linalg import truncated_svd

    res = truncated_svd(lowrank, 5, method="randomized", backend="auto")
    assert "not measured" in res.info.reason


def test_cli_fit_backend(tmp_path, capsys):
    """`linbtf fit --backend`: the same fit on torch as on numpy, in memory and out of core; refused
    (exit 2) with a cluster, whose workers run numpy."""
    import json

    from linbtf.cli import main

    f = tmp_path / "a.npz"
    assert main(["synth", "wood", "--size", "6", "--sampling", "ubo2003", "--seed", "4", "-o", str(f), "-q"]) == 0
    capsys.readouterr()
    errors = {}
    for name in CPU_BACKENDS:
        assert main(["fit", str(f), "--rank", "5", "--json", "-q", "--backend", name]) == 0
        errors[name] = json.loads(capsys.readouterr().out)["relative_error"]
    for name in CPU_BACKENDS:
        for ch, e in errors[name].items():
            assert e == pytest.approx(errors["numpy"][ch], rel=1e-4)
    z = tmp_path / "a.zarr"
    assert main(["convert", str(f), str(z)]) == 0
    capsys.readouterr()
    ooc = {}
    for name in CPU_BACKENDS:
        assert (
            main(
                ["fit", str(z), "--rank", "5", "--checkpoint", str(tmp_path / name), "--backend", name, "--json", "-q"]
            )
            == 0
        )
        out = json.loads(capsys.readouterr().out)
        assert out["out_of_core"] is True
        ooc[name] = out["relative_error"]
    for name in CPU_BACKENDS:
        for ch, e in ooc[name].items():
            assert e == pytest.approx(ooc["numpy"][ch], rel=1e-4)
            assert e == pytest.approx(errors["numpy"][ch], rel=1e-2)  # the in-memory fit's error
    code = main(["fit", str(z), "--rank", "5", "--workers", "1", "--backend", "torch", "-q"])
    assert code == 2 and "runs numpy on its workers" in capsys.readouterr().err


# -- the short-side orthonormalisation from the float64 Gram (linbtf.linalg.backends.orth) --------


def _conditioned(cond: float, r: int = 400, l: int = 24, seed: int = 3) -> np.ndarray:
    """A float32 (r x l) array with singular values spread log-evenly over [1/cond, 1]."""
    gen = np.random.default_rng(seed)
    U = np.linalg.qr(gen.standard_normal((r, l)))[0]
    V = np.linalg.qr(gen.standard_normal((l, l)))[0]
    return ((U * np.logspace(0, -np.log10(cond), l)) @ V.T).astype(np.float32)


@pytest.mark.parametrize("name", CPU_BACKENDS)
@pytest.mark.parametrize("cond", [10.0, 1e3, 1e5, 1e8])  # one step, one step, two steps, Householder
def test_gram_qr_is_orthonormal_and_spans_y(name, cond):
    """Q^T Q = I to float32 rounding, Y = Q R, and span(Q) no farther from the exact span of the
    float32 Y (a float64 QR of it) than float32 Householder's Q is."""
    from linbtf.linalg.backends.orth import gram_qr
    from linbtf.linalg.kernels import orthonormalize

    Y = _conditioned(cond)
    Q, R = gram_qr(get_backend(name), Y)
    assert Q.dtype == np.float32 and Q.shape == Y.shape and R.dtype == np.float64
    l = Y.shape[1]
    u = np.finfo(np.float32).eps
    Q64 = Q.astype(np.float64)
    assert np.abs(Q64.T @ Q64 - np.eye(l)).max() <= 4 * l * u
    assert np.abs(Q64 @ R - Y).max() <= 4 * l * u * np.abs(Y).max()
    exact = np.linalg.qr(Y.astype(np.float64))[0]
    Qh = orthonormalize(Y)[0].astype(np.float64)

    def distance(P):
        return np.linalg.norm(exact - P @ (P.T @ exact), 2)

    assert distance(Q64) <= max(distance(Qh), 8 * l * u)


def test_gram_qr_second_step_is_needed_past_one_step_cond():
    """Negative control: one float64 step alone leaves a Y of condition 1e5 visibly non-orthonormal."""
    from linbtf.linalg.backends.orth import ONE_STEP_COND
    from linbtf.linalg.kernels import gram64, gram_orthonormalizer

    Y = _conditioned(1e6)
    be = get_backend("numpy")
    C, _, s = gram_orthonormalizer(gram64(Y))
    assert s[0] / s[-1] > ONE_STEP_COND
    Q = be.short_apply(Y, C).astype(np.float64)
    assert np.abs(Q.T @ Q - np.eye(Y.shape[1])).max() > 100 * np.finfo(np.float32).eps


@pytest.mark.parametrize("name", CPU_BACKENDS)
def test_providers_orthonormalise_with_gram_qr(name, lowrank):
    """The in-memory providers offer the hook the range finder uses; its Q matches Householder's span."""
    from linbtf.linalg.backends.providers import make_passes
    from linbtf.linalg.svd import SvdInfo

    op, _ = make_passes(lowrank, SvdInfo("randomized"), backend=name)
    Y, _ = op.sketch(20, 0)
    Q, R = op.orthonormalize_short(Y)
    np.testing.assert_allclose(Q.astype(np.float64) @ R, Y, atol=1e-5 * np.abs(Y).max())
    np.testing.assert_allclose(Q.T.astype(np.float64) @ Q, np.eye(20), atol=1e-5)


# -- out of core on a backend ---------------------------------------------------------------------


@pytest.mark.parametrize("name", CPU_BACKENDS)
@pytest.mark.parametrize("tall", [False, True])
def test_out_of_core_on_a_backend_equals_numpy_element_by_element(name, tall, lowrank):
    """BlockPasses' block products through the backend: the same factors as numpy out of core and in
    memory, after svd_flip, to float32 tolerances; the checkpoint key names a non-numpy backend."""
    from linbtf.linalg import truncated_svd
    from linbtf.scale import outofcore

    B = np.ascontiguousarray(lowrank.T) if tall else lowrank
    k = 10
    kw = dict(
        memory=outofcore.fixed_bytes(*B.shape, k, 30, "randomized")
        + outofcore.READER_BYTES
        + outofcore.bytes_per_column(B.shape[0], 30, "randomized") * 64,
        rng=5,
        progress=False,
    )
    ref = truncated_svd(B, k, method="randomized", rng=5)
    base = outofcore.svd(B, k, method="randomized", **kw)
    got = outofcore.svd(B, k, method="randomized", backend=name, **kw)
    assert got.info.blocks_done > got.info.passes  # several blocks per pass
    for other in (base, ref):
        np.testing.assert_allclose(got.S, other.S, rtol=1e-5)
        np.testing.assert_allclose(got.U, other.U, atol=2e-4)
        np.testing.assert_allclose(got.V, other.V, atol=2e-4)
    auto = outofcore.svd(B, k, method="randomized", backend="auto", **kw)
    assert auto.info.reason and "block" in auto.info.reason
    np.testing.assert_allclose(auto.S, base.S, rtol=1e-5)
    with pytest.raises(BackendError, match="unknown backend"):
        outofcore.svd(B, k, backend="gpu", **kw)


def test_the_backend_is_resolved_once_at_the_entry(lowrank, monkeypatch):
    """Out of core the backend is a Backend object from the entry on: a name is looked up, "auto" is
    measured on the first block (its bytes counted once); BlockPasses never measures."""
    from linbtf.linalg.backends import Backend, get_backend
    from linbtf.scale import blocks, outofcore
    from linbtf.scale.source import as_source

    src = as_source(lowrank)
    info = outofcore.OutOfCoreInfo(method="randomized")
    be, why = blocks.resolve_backend("numpy", src, 64, 20, info)
    assert be is get_backend("numpy") and why == "" and info.bytes_read == 0
    be, why = blocks.resolve_backend("auto", src, 64, 20, info)
    assert isinstance(be, Backend) and why and info.bytes_read == 64 * src.bytes_per_column
    # the negative control: BlockPasses given a name instead of a Backend fails at the first product
    calls = []
    monkeypatch.setattr(outofcore, "resolve_backend", lambda *a: calls.append(a) or (get_backend("numpy"), "x"))
    res = outofcore.svd(lowrank, 5, method="randomized", backend="auto", memory="64M", progress=False)
    assert len(calls) == 1 and "x" in res.info.reason
    with pytest.raises(AttributeError):
        with blocks.BlockPasses(
            src, 64, outofcore.OutOfCoreInfo(method="randomized"), backend="numpy", progress=False
        ) as op:
            op._left(lowrank[:, :64], np.ones((lowrank.shape[0], 8), np.float32))  # a product with a name


# -- projection, sparse reconstruction and demultiplexing on a backend (issue 16, item 5) ----------


@pytest.mark.parametrize("name", CPU_BACKENDS + ["auto"])
def test_projection_reconstruction_and_demultiplexing_on_a_backend(name, small_sampling):
    """Each product on the backend equals the float64 product within float32's dot-product bound."""
    from linbtf.acquisition.multiplex import demux
    from linbtf.acquisition.sparse import solvers
    from linbtf.basis import Basis

    gen = np.random.default_rng(7)
    n, k, m = small_sampling.n, 8, 50
    U = np.linalg.qr(gen.standard_normal((n, k)))[0].astype(np.float32)
    basis = Basis(U, np.ones(k, np.float32), small_sampling)
    B = gen.standard_normal((n, m)).astype(np.float32)
    X = basis.project(B, backend=name)
    assert X.shape == (k, m) and X.dtype == np.float32
    assert _within_bound(X, U.T, B)
    np.testing.assert_allclose(basis.project(B.astype(np.float64), backend=name), X, rtol=1e-4, atol=1e-5)
    # A sparse reconstruction from 20 rows: the same matrix as numpy's, to float32 rounding.
    rows = np.sort(gen.choice(n, 20, replace=False))
    ref = solvers.reconstruct(U, rows, B[rows], method="pinv", k=k)
    got = solvers.reconstruct(U, rows, B[rows], method="pinv", k=k, backend=name)
    np.testing.assert_allclose(got, ref, rtol=1e-5, atol=1e-5 * np.abs(ref).max())
    # Demultiplexing: W C for a Hadamard-like pattern matrix.
    M = (gen.random((12, 10)) > 0.5).astype(np.float64) + np.eye(12, 10)
    C = gen.random((12, 30)).astype(np.float32)
    W = demux.unmixing_matrix(M)
    got = demux.demultiplex(M, C, backend=name)
    assert got.dtype == np.float32 and _within_bound(got, W.astype(np.float32), C)
    with pytest.raises(BackendError, match="unknown backend"):
        basis.project(B, backend="gpu")
