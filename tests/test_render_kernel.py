"""The Dr.Jit kernel of the linbtf BSDF against the NumPy evaluation (its tables: test_render_tables.py).

- the kernel (``llvm_ad_rgb`` and ``scalar_rgb``) equals
  :meth:`linbtf.render.material.Material.eval` (the NumPy evaluation through
  :func:`linbtf.render.evaluate`) to float32 at random directions and texture
  coordinates, for every method, a model and a raw BTF, a tensor sampling and
  one whose light sets differ per view; the lobe sampler's pdf and samples
  equal the NumPy sampler's;
- texel filtering: a constant texture is unchanged, a checkerboard tends to
  its mean at coarse mip levels, level 0 with the nearest filter is the NumPy
  evaluation's texel, bilinear taps are the bilinear blend of that texel's
  neighbours;
- :func:`register` changes no Dr.Jit flag.
"""

from __future__ import annotations

import numpy as np
import pytest

import linbtf
from linbtf.render.directions import pair_interpolator
from linbtf.render.tables import KernelTables

F32 = float(np.finfo(np.float32).eps)


def _random_hemisphere(rng, q, zmin=0.02):
    v = rng.normal(size=(q, 3))
    v[:, 2] = np.abs(v[:, 2]) + zmin
    return v / np.linalg.norm(v, axis=1, keepdims=True)


# -- the kernel in Mitsuba's variants -------------------------------------------------------------------

mitsuba = pytest.importorskip("mitsuba", reason="the kernel needs Mitsuba/Dr.Jit: pip install 'linbtf[mitsuba]'")
from linbtf.render import mitsuba as lm

LLVM = lm.llvm_library()
needs_llvm = pytest.mark.skipif(
    LLVM is None, reason="llvm_ad_rgb needs LLVM 19 (apt-get install libllvm19); Dr.Jit crashes with LLVM 14/15"
)


@pytest.fixture(scope="module")
def leather():
    s = linbtf.sampling.ubo2003()
    btf = linbtf.synth.material("leather", 8, sampling=s, rng=3)
    return btf, linbtf.fit(btf, 12)


@pytest.fixture(scope="module")
def turned():
    """Light sets that differ per view (the Dome II turns): the kernel's per-view light lookup and scan."""
    s = linbtf.sampling.dome2(turns=2)
    btf = linbtf.synth.material("fabric", 4, sampling=s, rng=1)
    return btf, linbtf.fit(btf, 6)


def _run_eval(mi, kernel, light, view, uv, cos_out):
    import drjit as dr

    if dr.is_jit_v(mi.Float):
        L = mi.Vector3f(light.T.astype(np.float32))
        V = mi.Vector3f(view.T.astype(np.float32))
        out = kernel.eval(
            L, V, mi.Point2f(uv.T.astype(np.float32)), mi.Float(cos_out.astype(np.float32)), mi.Bool(True)
        )
        return np.stack([np.asarray(c, dtype=np.float64) for c in out], axis=1)
    return np.array(
        [
            [
                float(c)
                for c in kernel.eval(
                    mi.Vector3f(*light[i]), mi.Vector3f(*view[i]), mi.Point2f(*uv[i]), float(cos_out[i]), True
                )
            ]
            for i in range(len(light))
        ]
    )


#: The smooth rows G @ U carry the RBF cardinal functions' cancellation (sum |w_m| over the d + 4 rows
#: reaches ~100 with the smallest ridge weight), so their float32 sums agree to ~100 float32 ulps of the peak.
TOL = {"interpolate": 300 * F32, "nearest": 300 * F32, "smooth": 3000 * F32}


def _agreement(mi, source, method, q, seed=0, **kw):
    rng = np.random.default_rng(seed)
    light, view = _random_hemisphere(rng, q), _random_hemisphere(rng, q)
    uv = rng.uniform(-1.5, 2.5, size=(q, 2))  # wrapped by frac
    mat = lm.Material(source, method=method, sampler="cosine", filter="nearest", scale=1.7, **kw)
    want = mat.eval(light, view, uv, light[:, 2])
    got = _run_eval(mi, lm.kernel_of(mi, mat), light, view, uv, light[:, 2])
    return got, want, mat


@needs_llvm
@pytest.mark.parametrize("which", ["model", "btf"])
@pytest.mark.parametrize("method", ["interpolate", "nearest", "smooth"])
def test_jit_equals_numpy_at_random_directions(leather, which, method):
    mi = lm.import_mitsuba(variant="llvm_ad_rgb")
    btf, model = leather
    got, want, _ = _agreement(mi, model if which == "model" else btf, method, 3000)
    scale = np.abs(want).max()
    np.testing.assert_allclose(got, want, rtol=0, atol=TOL[method] * scale)
    # Negative control: a rank lower by one (model) or the other texel grid (transposed) is far off.
    if which == "model":
        other = lm.Material(model, rank=11, method=method, sampler="cosine", filter="nearest", scale=1.7)
        rng = np.random.default_rng(0)
        light, view = _random_hemisphere(rng, 3000), _random_hemisphere(rng, 3000)
        uv = rng.uniform(-1.5, 2.5, size=(3000, 2))
        assert np.abs(other.eval(light, view, uv, light[:, 2]) - got).max() > 30 * TOL[method] * scale


@needs_llvm
@pytest.mark.parametrize("method", ["interpolate", "nearest"])
def test_jit_equals_numpy_with_light_sets_per_view(turned, method):
    mi = lm.import_mitsuba(variant="llvm_ad_rgb")
    btf, model = turned
    assert len(pair_interpolator(model.sampling).lights) > 1
    for source in (model, btf):
        got, want, _ = _agreement(mi, source, method, 1500, seed=4)
        np.testing.assert_allclose(got, want, rtol=0, atol=TOL[method] * np.abs(want).max())


@pytest.mark.parametrize("variant", ["llvm_ad_rgb", "scalar_rgb"])
def test_per_channel_ranks_each_loop_over_their_own_packets(leather, variant):
    # Ranks 9/1/2: each channel padded to its own multiple of 4 (12, 4, 4 columns), so a lower-rank
    # channel loops over fewer packets; the values are still the NumPy evaluation's.
    if variant == "llvm_ad_rgb" and LLVM is None:
        pytest.skip("llvm_ad_rgb needs LLVM 19")
    mi = lm.import_mitsuba(variant=variant)
    btf, model = leather
    mixed = model.truncate([9, 1, 2])
    tables = KernelTables(mixed)
    assert tables.r4 == {0: 12, 1: 4, 2: 4}
    assert [tables.angular[i].shape[1] for i in range(3)] == [12, 4, 4]
    assert [tables.level0[i].shape[1] for i in range(3)] == [12, 4, 4]
    q = 2000 if variant == "llvm_ad_rgb" else 40
    got, want, _ = _agreement(mi, mixed, "interpolate", q, seed=5)
    scale = np.abs(want).max()
    np.testing.assert_allclose(got, want, rtol=0, atol=TOL["interpolate"] * scale)
    # Negative control: the chroma channels at rank 12 (the padding of the widest) give other colours.
    other = lm.Material(model.truncate([9, 9, 9]), method="interpolate", sampler="cosine", filter="nearest", scale=1.7)
    rng = np.random.default_rng(5)
    light, view = _random_hemisphere(rng, q), _random_hemisphere(rng, q)
    uv = rng.uniform(-1.5, 2.5, size=(q, 2))
    assert np.abs(other.eval(light, view, uv, light[:, 2]) - got).max() > 30 * TOL["interpolate"] * scale


@pytest.mark.parametrize("method", ["interpolate", "nearest", "smooth"])
def test_jit_equals_numpy_in_scalar_rgb(leather, method):
    mi = lm.import_mitsuba(variant="scalar_rgb")
    btf, model = leather
    for source in (model, btf):
        got, want, _ = _agreement(mi, source, method, 40, seed=7)
        np.testing.assert_allclose(got, want, rtol=0, atol=TOL[method] * np.abs(want).max())


@pytest.mark.parametrize("variant", ["llvm_ad_rgb", "scalar_rgb"])
def test_jit_equals_numpy_with_the_quadratic_tail(turned, variant, monkeypatch):
    # The smoother fixed to the quadratic tail on every light set (leave-one-out may pick either): the
    # kernel's tail terms x^2, xy, y^2 after the affine ones, per light set. A large ridge weight, so that
    # the tail carries most of the value and the control below can tell the tails apart.
    import importlib

    from linbtf.render.angular import SmoothPairInterpolator

    ev = importlib.import_module("linbtf.render.evaluate")  # the module: linbtf.render.evaluate is the function

    if variant == "llvm_ad_rgb" and LLVM is None:
        pytest.skip("llvm_ad_rgb needs LLVM 19 (apt-get install libllvm19)")
    mi = lm.import_mitsuba(variant=variant)
    btf, model = turned
    q = 1500 if variant == "llvm_ad_rgb" else 40
    for source in (model, btf):
        sp = SmoothPairInterpolator(source.sampling, sigma=0.35, lam=1e2, tail="quadratic")
        assert all(h.smooth and h.tail == "quadratic" for h in sp.lights) and len(sp.lights) > 1
        monkeypatch.setitem(ev._SMOOTH_CACHE, source, sp)
        got, want, _ = _agreement(mi, source, "smooth", q, seed=9)
        np.testing.assert_allclose(got, want, rtol=0, atol=TOL["smooth"] * np.abs(want).max())
        # Negative control: the same coefficients with the affine smoother's NumPy evaluation differ.
        monkeypatch.setitem(ev._SMOOTH_CACHE, source, SmoothPairInterpolator(source.sampling, sigma=0.35, lam=1e2))
        _, affine, _ = _agreement(mi, source, "smooth", q, seed=9)
        assert np.abs(affine - got).max() > 30 * TOL["smooth"] * np.abs(want).max()


@needs_llvm
def test_lobe_sampler_pdf_and_samples_equal_numpy(leather):
    mi = lm.import_mitsuba(variant="llvm_ad_rgb")
    _, model = leather
    mat = lm.Material(model)
    k = lm.kernel_of(mi, mat)
    rng = np.random.default_rng(5)
    q = 4000
    view, light = _random_hemisphere(rng, q), _random_hemisphere(rng, q)
    V, L = mi.Vector3f(view.T.astype(np.float32)), mi.Vector3f(light.T.astype(np.float32))
    pdf = np.asarray(k.lobe_pdf(V, L, mi.Bool(True)), dtype=np.float64)
    want = mat.pdf(view, light)
    # A light within float32 rounding of a triangle edge may land in the neighbour (the pdf steps there).
    close = np.abs(pdf - want) <= 1e-4 * want.max()
    assert close.mean() > 0.995
    u1, u2 = rng.random(q), rng.random((q, 2))
    wl, wp = mat.sample(view, u1, u2)
    out, p = k.lobe_sample(V, mi.Float(u1.astype(np.float32)), mi.Point2f(u2.T.astype(np.float32)), mi.Bool(True))
    got = np.stack([np.asarray(c, dtype=np.float64) for c in out], axis=1)
    same = np.linalg.norm(got - wl, axis=1) < 1e-4
    assert same.mean() > 0.995
    np.testing.assert_allclose(np.asarray(p)[same], wp[same], rtol=1e-3, atol=1e-6 * wp.max())
    # Negative control: other uniforms give other lights.
    assert (np.linalg.norm(got - mat.sample(view, rng.random(q), rng.random((q, 2)))[0], axis=1) < 1e-4).mean() < 0.5


@needs_llvm
def test_register_changes_no_drjit_flag():
    import drjit as dr

    before = {f: dr.flag(f) for f in (dr.JitFlag.SymbolicLoops, dr.JitFlag.SymbolicCalls)}
    lm.import_mitsuba(variant="llvm_ad_rgb")
    lm.register(mi=mitsuba)
    assert {f: dr.flag(f) for f in before} == before
    assert dr.flag(dr.JitFlag.SymbolicLoops) and dr.flag(dr.JitFlag.SymbolicCalls)


# -- texel filtering ----------------------------------------------------------------------------------


def _rgb_btf(texels: np.ndarray, sampling) -> linbtf.Btf:
    """An rgb BTF whose every row is the texture ``texels`` (h, w, 3) times the light's cosine."""
    h, w, _ = texels.shape
    data = texels.reshape(h * w, 3).T[:, None, :] * sampling.light[None, :, 2, None]
    return linbtf.Btf(
        np.ascontiguousarray(data, dtype=np.float32), sampling, (h, w), color_model="rgb", meta={"cosine_in_data": True}
    )


def _kernel_at(mi, source, filter, uv, level=None, scale=1.0):
    import drjit as dr

    mat = lm.Material(source, sampler="cosine", filter=filter, scale=scale)
    k = lm.kernel_of(mi, mat)
    q = len(uv)
    light = np.tile([0.3, 0.2, 0.93], (q, 1))
    light /= np.linalg.norm(light, axis=1, keepdims=True)
    view = np.tile([0.0, 0.0, 1.0], (q, 1))
    L, V = mi.Vector3f(light.T.astype(np.float32)), mi.Vector3f(view.T.astype(np.float32))
    lev = None if level is None else mi.Float(np.full(q, level, dtype=np.float32))
    assert dr.is_jit_v(mi.Float)
    out = k.eval(L, V, mi.Point2f(uv.T.astype(np.float32)), L.z, mi.Bool(True), level=lev)
    return np.stack([np.asarray(c, dtype=np.float64) for c in out], axis=1), mat, light, view


@needs_llvm
def test_filters_keep_a_constant_texture_and_average_a_checkerboard():
    mi = lm.import_mitsuba(variant="llvm_ad_rgb")
    s = linbtf.sampling.ubo2003()
    rng = np.random.default_rng(3)
    uv = rng.random((2000, 2))
    flat = _rgb_btf(np.full((8, 8, 3), 0.4), s)
    for filt, level in (("nearest", None), ("bilinear", None), ("mipmap", 0.0), ("mipmap", 1.6), ("mipmap", 3.0)):
        got, _, light, _ = _kernel_at(mi, flat, filt, uv, level)
        np.testing.assert_allclose(got, np.broadcast_to(0.4 * light[:, 2, None], got.shape), rtol=50 * F32)
    # A 16 x 16 board of 4 x 4-texel squares: mip level 2 (4 x 4 texels) still resolves the squares, level 3
    # (2 x 2 texels, each 2 x 2 squares) is their mean, exactly; between, the trilinear blend halves the contrast.
    checker = ((np.indices((16, 16)) // 4).sum(axis=0) % 2).astype(float)
    colours = np.where(checker[..., None] > 0, [0.9, 0.2, 0.1], [0.1, 0.3, 0.7])
    board = _rgb_btf(colours, s)
    mean = colours.reshape(-1, 3).mean(axis=0)
    contrast = np.abs(colours.reshape(-1, 3) - mean).max()
    errs = {}
    for level in (0.0, 1.0, 2.0, 2.5, 3.0, 4.0):
        got, _, light, _ = _kernel_at(mi, board, "mipmap", uv, level)
        errs[level] = np.abs(got / light[:, 2, None] - mean).max()
    assert errs[3.0] < 50 * F32 and errs[4.0] < 50 * F32
    assert min(errs[0.0], errs[1.0], errs[2.0]) > 0.9 * contrast
    assert abs(errs[2.5] - 0.5 * errs[2.0]) < 0.05 * contrast
    # Negative control: the bilinear filter at level 0 keeps the board's contrast.
    got, _, light, _ = _kernel_at(mi, board, "bilinear", uv)
    assert np.abs(got / light[:, 2, None] - mean).max() > 0.3


@needs_llvm
def test_mip_level_0_nearest_is_the_numpy_texel_and_bilinear_blends_neighbours(leather):
    mi = lm.import_mitsuba(variant="llvm_ad_rgb")
    s = linbtf.sampling.ubo2003()
    rng = np.random.default_rng(8)
    tex = rng.random((8, 8, 3))
    btf = _rgb_btf(tex, s)
    uv = rng.random((1000, 2))
    got, _, light, view = _kernel_at(mi, btf, "nearest", uv, scale=1.3)
    want = lm.Material(btf, sampler="cosine", filter="nearest", scale=1.3).eval(light, view, uv, light[:, 2])
    np.testing.assert_allclose(got, want, rtol=0, atol=300 * F32 * want.max())
    got, _, _, _ = _kernel_at(mi, btf, "mipmap", uv, level=0.0, scale=1.3)  # level 0 of the mip filter: bilinear
    # Bilinear reference: texel centres at half-integers, wrapped.
    t = (uv * 1.3) % 1.0
    fu, fv = t[:, 0] * 8 - 0.5, t[:, 1] * 8 - 0.5
    x0, y0 = np.floor(fu).astype(int), np.floor(fv).astype(int)
    a, b = (fu - x0)[:, None], (fv - y0)[:, None]
    T = lambda x, y: tex[y % 8, x % 8]
    ref = (
        (1 - a) * (1 - b) * T(x0, y0)
        + a * (1 - b) * T(x0 + 1, y0)
        + (1 - a) * b * T(x0, y0 + 1)
        + a * b * T(x0 + 1, y0 + 1)
    ) * light[:, 2, None]
    np.testing.assert_allclose(got, ref, rtol=0, atol=300 * F32 * ref.max())
    assert np.abs(got - want).max() > 0.05  # bilinear is not nearest


@needs_llvm
def test_a_distant_checkerboard_renders_as_its_mean_with_mipmaps():
    """Tiled 40 times on a 24 px sphere a 16 x 16 board is far below a pixel: the mip filter renders the
    board's mean colour (as a constant texture of that colour), bilinear aliases."""
    from linbtf.render import scenes

    s = linbtf.sampling.ubo2003()
    checker = ((np.indices((16, 16)) // 4).sum(axis=0) % 2).astype(float)
    colours = np.where(checker[..., None] > 0, [0.9, 0.2, 0.1], [0.1, 0.3, 0.7])
    board = _rgb_btf(colours, s)
    flat = _rgb_btf(np.broadcast_to(colours.reshape(-1, 3).mean(axis=0), colours.shape), s)

    def image(source, filt):
        return scenes.render(
            source,
            scene="sphere",
            resolution=(24, 24),
            spp=2,
            max_depth=2,
            variant="llvm_ad_rgb",
            filter=filt,
            scale=40.0,
            sampler="cosine",
        )

    ref = image(flat, "mipmap")
    lit = ref.mean(axis=2) > 0.05 * ref.max()
    centre = np.zeros_like(lit)
    centre[6:18, 6:18] = True  # facing the camera: the footprint model's foreshortening is mild there
    sel = lit & centre
    assert sel.sum() > 50
    mip = np.abs(image(board, "mipmap") - ref)[sel].mean() / ref[sel].mean()
    bil = np.abs(image(board, "bilinear") - ref)[sel].mean() / ref[sel].mean()
    assert mip < 0.1 and bil > 3 * mip, (mip, bil)


def test_the_kernel_is_one_code_for_every_jit_backend():
    """No CUDA device here: what the CPU can check of the cuda_ad_rgb path. The kernel names no backend (its
    types come from the variant's mi.Float), and the CUDA backend has every type it takes from there."""
    import importlib
    import inspect

    from linbtf.render import kernel

    def backend_names(source: str) -> list[str]:
        code = "\n".join(line.split("#")[0] for line in source.splitlines())
        return [b for b in ("dr.llvm", "drjit.llvm", "dr.cuda", "drjit.cuda") if b in code]

    assert backend_names(inspect.getsource(kernel.Kernel)) == []
    # Negative control: a kernel line that names a backend is caught.
    assert backend_names("        A = dr.llvm.ad.Array4f  # packets") == ["dr.llvm"]
    for backend in ("drjit.llvm.ad", "drjit.cuda.ad"):
        mod = importlib.import_module(backend)
        assert all(hasattr(mod, name) for name in ("Array4f", "Float", "UInt32", "Bool"))


# -- stochastic filtering: one row and one texel per query ------------------------------------------------


def _draws(mi, kernel, light, view, uv, n, xi=None, level=None):
    """The kernel's values at each query repeated n times: (q, n, 3); ``xi`` (2, q * n) or the query hash;
    ``level``: the mip level of every query (the mipmap filter)."""
    L = mi.Vector3f(np.repeat(light, n, 0).T.astype(np.float32))
    V = mi.Vector3f(np.repeat(view, n, 0).T.astype(np.float32))
    UV = mi.Point2f(np.repeat(uv, n, 0).T.astype(np.float32))
    if xi is not None:
        xi = (mi.Float(xi[0].astype(np.float32)), mi.Float(xi[1].astype(np.float32)))
    lev = None if level is None else mi.Float(np.full(len(light) * n, level, dtype=np.float32))
    out = kernel.eval(L, V, UV, L.z, mi.Bool(True), xi=xi, level=lev)
    return np.stack([np.asarray(c, dtype=np.float64) for c in out], axis=1).reshape(len(light), n, 3)


@needs_llvm
def test_pick_draws_each_item_in_proportion_to_its_weight():
    mi = lm.import_mitsuba(variant="llvm_ad_rgb")
    s = linbtf.sampling.ubo2003()
    k = lm.kernel_of(mi, lm.Material(linbtf.synth.material("leather", 4, sampling=s, rng=0), sampler="cosine"))
    w = [0.3, 0.0, 0.45, 0.05, 0.2, 0.0]
    n = 100_000
    u = mi.Float(((np.arange(n) + 0.5) / n).astype(np.float32))  # stratified: the counts are exact to +-1
    items = [mi.UInt32(j) for j in range(len(w))]
    chosen, total = k.pick(items, [mi.Float(x) for x in w], u)
    counts = np.bincount(np.asarray(chosen), minlength=len(w))
    np.testing.assert_allclose(counts, np.array(w) / sum(w) * n, atol=2)
    assert counts[1] == counts[5] == 0  # weight 0: never drawn, not even at the end of the sum
    np.testing.assert_allclose(np.asarray(total), sum(w), rtol=F32)
    # Negative control: equal weights give other counts.
    chosen, _ = k.pick(items, [mi.Float(1.0) for _ in w], u)
    assert np.abs(np.bincount(np.asarray(chosen), minlength=len(w)) - counts).max() > n / 10


@needs_llvm
def test_query_hash_is_uniform_and_the_same_for_the_same_query():
    mi = lm.import_mitsuba(variant="llvm_ad_rgb")
    s = linbtf.sampling.ubo2003()
    k = lm.kernel_of(mi, lm.Material(linbtf.synth.material("leather", 4, sampling=s, rng=0), stochastic=True))
    rng = np.random.default_rng(2)
    q = 200_000
    light, view = _random_hemisphere(rng, q), _random_hemisphere(rng, q)
    uv = rng.random((q, 2))
    args = (mi.Vector3f(light.T.astype(np.float32)), mi.Vector3f(view.T.astype(np.float32)), mi.Point2f(uv.T))
    a, b = (np.asarray(x, dtype=np.float64) for x in k.query_random(*args))
    for x in (a, b):
        assert x.min() >= 0 and x.max() < 1
        # Kolmogorov-Smirnov distance to U(0, 1): 1.63 / sqrt(q) is its 1 % critical value.
        xs = np.sort(x)
        assert np.abs(xs - (np.arange(q) + 0.5) / q).max() < 1.63 / np.sqrt(q)
    assert abs(np.corrcoef(a, b)[0, 1]) < 5 / np.sqrt(q)
    a2, _ = (np.asarray(x) for x in k.query_random(*args))
    np.testing.assert_array_equal(a2, a.astype(np.float32))
    # Negative control: the same (uv, light) under another view gives other numbers.
    other = mi.Vector3f(view[::-1].T.astype(np.float32))
    assert (np.asarray(k.query_random(args[0], other, args[2])[0]) == a2).mean() < 0.001


@needs_llvm
@pytest.mark.parametrize(
    "which, filt, level, method",
    [
        ("model", "bilinear", None, "interpolate"),
        ("btf", "bilinear", None, "interpolate"),
        ("btf", "mipmap", 1.5, "interpolate"),
        ("one view", "bilinear", None, "smooth"),
    ],
)
def test_stochastic_mean_is_the_deterministic_value_for_linear_channels(leather, which, filt, level, method):
    """rgb channels (the colour decoding is linear): the mean of the draws is the barycentric value over the
    bilinear texels (or the 8 taps of two mip levels); for the smooth method of one-view data, its value."""
    mi = lm.import_mitsuba(variant="llvm_ad_rgb")
    btf, _ = leather
    assert btf.color_model == "rgb"
    rng = np.random.default_rng(11)
    q, n = 60, 4000
    light, view = _random_hemisphere(rng, q), _random_hemisphere(rng, q)
    if which == "one view":  # the 81 lights of ubo2003's first view, as a photograph's capture
        first = np.flatnonzero(np.all(btf.sampling.view == btf.sampling.view[0], axis=1))
        source = linbtf.fit(btf.subset(first), 12, color_model="rgb")
        view = np.broadcast_to(btf.sampling.view[0], light.shape).copy()
    else:
        source = linbtf.fit(btf, 12, color_model="rgb") if which == "model" else btf
    uv = rng.random((q, 2))
    kw = dict(sampler="cosine", scale=1.7, filter=filt, method=method)
    det = lm.kernel_of(mi, lm.Material(source, **kw))
    want = _draws(mi, det, light, view, uv, 1, level=level)[:, 0]
    sto = lm.kernel_of(mi, lm.Material(source, stochastic=True, **kw))
    xi = rng.random((2, q * n))
    got = _draws(mi, sto, light, view, uv, n, xi, level=level)
    mean, se = got.mean(axis=1), got.std(axis=1) / np.sqrt(n)
    assert (se > 0).mean() > 0.9  # the draws do differ
    z = np.abs(mean - want) / (se + 100 * F32 * np.abs(want).max())
    assert z.max() < 5.5, z.max()
    # Negative control: draws that favour the first items (u**2) are biased by many standard errors.
    biased = _draws(mi, sto, light, view, uv, n, xi**2, level=level).mean(axis=1)
    assert (np.abs(biased - want) / (se + 1e-12)).max() > 20


@needs_llvm
def test_stochastic_is_exact_at_measured_pairs_and_texel_centres(leather):
    """Weight 1 on one row and one texel: every draw is the measured value; in the log model too."""
    mi = lm.import_mitsuba(variant="llvm_ad_rgb")
    btf, model = leather
    s = btf.sampling
    rng = np.random.default_rng(12)
    rows = rng.choice(s.n, 40, replace=False)
    h, w = btf.shape
    tx, ty = rng.integers(0, w, 40), rng.integers(0, h, 40)
    uv = np.column_stack([(tx + 0.5) / w, (ty + 0.5) / h])
    light, view = s.light[rows], s.view[rows]
    for source in (model, btf):
        want = lm.Material(source, sampler="cosine", filter="nearest").eval(light, view, uv, light[:, 2])
        sto = lm.kernel_of(mi, lm.Material(source, sampler="cosine", stochastic=True))
        got = _draws(mi, sto, light, view, uv, 16, rng.random((2, 40 * 16)))
        np.testing.assert_allclose(got, np.broadcast_to(want[:, None], got.shape), rtol=0, atol=300 * F32 * want.max())


@needs_llvm
def test_stochastic_log_model_of_a_lambertian_surface_is_exact_everywhere():
    """Each drawn row is divided by its own light cosine: rho / pi * cos(theta_o) at any light and view."""
    mi = lm.import_mitsuba(variant="llvm_ad_rgb")
    s = linbtf.sampling.ubo2003()
    rho = np.array([0.7, 0.4, 0.2])
    tex = np.broadcast_to(rho / np.pi, (4, 4, 3))
    model = linbtf.fit(_rgb_btf(np.array(tex), s), 3, color_model="ubo2014")
    rng = np.random.default_rng(13)
    q = 500
    light, view, uv = _random_hemisphere(rng, q, zmin=0.3), _random_hemisphere(rng, q, zmin=0.3), rng.random((q, 2))
    sto = lm.kernel_of(mi, lm.Material(model, sampler="cosine", cosine="included", stochastic=True))
    got = _draws(mi, sto, light, view, uv, 8)
    want = rho / np.pi * light[:, 2, None]
    np.testing.assert_allclose(got, np.broadcast_to(want[:, None], got.shape), rtol=1e-4)
    # Negative control: the linear model of the same data divides each draw by the blend of all the rows'
    # cosines (exact in expectation, not per draw), so its draws scatter about the value.
    rgb = linbtf.fit(_rgb_btf(np.array(tex), s), 3, color_model="rgb")
    lin = _draws(
        mi, lm.kernel_of(mi, lm.Material(rgb, sampler="cosine", cosine="included", stochastic=True)), light, view, uv, 8
    )
    assert np.abs(lin / want[:, None] - 1).max() > 100 * 1e-4


@pytest.mark.parametrize("method", ["interpolate", "smooth"])
def test_stochastic_scalar_rgb_equals_llvm(leather, method):
    """The same hash and the same draw in both variants."""
    if LLVM is None:
        pytest.skip("llvm_ad_rgb needs LLVM 19")
    btf, model = leather
    rng = np.random.default_rng(14)
    q = 30
    light, view, uv = _random_hemisphere(rng, q), _random_hemisphere(rng, q), rng.random((q, 2))
    out = {}
    for variant in ("llvm_ad_rgb", "scalar_rgb"):
        mi = lm.import_mitsuba(variant=variant)
        mat = lm.Material(model, sampler="cosine", method=method, scale=1.7, stochastic=True)
        out[variant] = _run_eval(mi, lm.kernel_of(mi, mat), light, view, uv, light[:, 2])
    np.testing.assert_allclose(
        out["scalar_rgb"], out["llvm_ad_rgb"], rtol=0, atol=TOL[method] * np.abs(out["llvm_ad_rgb"]).max()
    )
    # Negative control: the deterministic kernel gives other values (the draws are not the blend).
    det = _run_eval(
        mi,
        lm.kernel_of(mi, lm.Material(model, sampler="cosine", method=method, scale=1.7)),
        light,
        view,
        uv,
        light[:, 2],
    )
    assert np.abs(det - out["scalar_rgb"]).max() > 30 * TOL[method] * np.abs(det).max()
