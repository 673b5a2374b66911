"""The Mitsuba 3 plugin against independent references.

- a flat patch seen from a measured view under a measured directional light
  renders the model's own reconstruction of that texture (U S V^T of the row,
  decoded by linbtf.color, not by linbtf.render.evaluate);
- a flat Lambert + GGX material of linbtf.synth renders as Mitsuba's own
  ``diffuse`` + ``roughconductor`` of the same parameters;
- the sampler's pdf integrates to 1 and matches its histogram (Mitsuba's own
  chi-square test);
- white furnace: a white Lambertian BTF on a sphere in a unit environment
  renders 1 (and the other cosine convention its known 2/3).

Directional light + ``max_depth = 2`` makes an image noise-free (the light's
sample is deterministic and BSDF-sampled rays escape to black), so those
comparisons need no Monte Carlo tolerance, only float32's.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import linbtf
from linbtf.io.psm import find_shared_data
from linbtf.render import mitsuba as lm
from linbtf.render import scenes

mitsuba = pytest.importorskip("mitsuba", reason="the plugin needs Mitsuba: pip install 'linbtf[mitsuba]'")

LLVM = lm.llvm_library()
needs_llvm = pytest.mark.skipif(
    LLVM is None, reason="llvm_ad_rgb needs LLVM 19 (apt-get install libllvm19); Dr.Jit crashes with LLVM 14/15"
)

#: float32 resolution of Mitsuba's radiance and directions: a few hundred ulps of headroom.
F32_RTOL = 300 * np.finfo(np.float32).eps


@pytest.fixture(scope="module")
def sampling():
    return linbtf.sampling.ubo2003()


@pytest.fixture(scope="module")
def model(sampling):
    btf = linbtf.synth.material("leather", 8, sampling=sampling, rng=3)
    return linbtf.fit(btf, 12)


def _aov(mi, d, aovs):
    """Render AOVs of the scene dict ``d`` (same camera): dict name -> (h, w, c)."""
    d = dict(d, integrator={"type": "aov", "aovs": aovs})
    img = np.asarray(mi.render(mi.load_dict(d), spp=1))
    names = [a.split(":")[0] for a in aovs.split(",")]
    widths = {"uv": 2, "depth": 1, "sh_normal": 3, "position": 3, "dp_du": 3}
    out, c = {}, 0
    for a, name in zip(aovs.split(","), names):
        k = widths[a.split(":")[1]]
        out[name] = img[..., c : c + k]
        c += k
    return out


def _patch_case(mi, model, sampling, row, *, px_per_texel, cosine="auto", spp=4, stochastic=False):
    """Render the patch from row's view under row's light; return image, texel index per pixel, interior mask."""
    light, view = sampling.light[row], sampling.view[row]
    th = lambda v: (np.degrees(np.arccos(np.clip(v[2], -1, 1))), np.degrees(np.arctan2(v[1], v[0])))  # noqa: E731 - a one-line formula beside its use
    h, w = model.shape
    res = (max(h, w) * px_per_texel,) * 2  # the patch is square whatever the texture's aspect
    d = scenes.scene_dict(
        mi,
        lm.bsdf_dict(model, cosine=cosine, filter="nearest", stochastic=stochastic),
        scene="patch",
        light=th(light),
        view=th(view),
        resolution=res,
        spp=spp,
        max_depth=2,
    )
    img = np.asarray(mi.render(mi.load_dict(d), spp=spp))
    a = _aov(mi, d, "uv:uv,d:depth")
    uv, hit = a["uv"], a["d"][..., 0] > 0
    tx = np.clip((uv[..., 0] * w).astype(int), 0, w - 1)
    ty = np.clip((uv[..., 1] * h).astype(int), 0, h - 1)
    texel = tx + w * ty
    # A pixel lies inside one texel when its 8 neighbours' centres do (its footprint is between them).
    interior = hit.copy()
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            sh = np.roll(np.roll(texel, dy, 0), dx, 1)
            shit = np.roll(np.roll(hit, dy, 0), dx, 1)
            interior &= (sh == texel) & shit
    interior[[0, -1], :] = interior[:, [0, -1]] = False
    return img, texel, interior


def _reference_texture(model, row):
    """Row ``row`` of the model's reconstruction as linear RGB (h * w, 3): U S V^T and the colour model."""
    rec = model.reconstruct().to_color_model("rgb")
    return rec.data[:, row, :].T.astype(np.float64)


# A measured pair with an oblique view and light on different azimuths (ubo2003 rows: light + 81 * view).
PAIRS = [(30 + 81 * 12), (50 + 81 * 3)]


@needs_llvm
@pytest.mark.parametrize("row", PAIRS)
def test_patch_at_a_measured_pair_renders_the_models_texture(model, sampling, row):
    mi = lm.import_mitsuba(variant="llvm_ad_rgb")
    img, texel, interior = _patch_case(mi, model, sampling, row, px_per_texel=8)
    assert interior.sum() > 0.3 * interior.size
    ref = _reference_texture(model, row)
    got, want = img[interior], ref[texel[interior]]
    scale = float(ref.max())
    np.testing.assert_allclose(got, want, rtol=0, atol=F32_RTOL * scale * 10)
    # Negative controls: another pair's texture, the texture mirrored, the other cosine convention.
    other = _reference_texture(model, row + 81 * 7 + 5)
    assert np.abs(got - other[texel[interior]]).max() > 100 * F32_RTOL * scale
    h, w = model.shape
    mirrored = (texel % w) * w + texel // w  # transposed texel grid
    assert np.abs(got - ref[mirrored[interior]]).max() > 100 * F32_RTOL * scale
    img_x, _, _ = _patch_case(mi, model, sampling, row, px_per_texel=8, cosine="excluded")
    np.testing.assert_allclose(img_x[interior], got * sampling.light[row, 2], rtol=1e-5, atol=F32_RTOL * scale * 10)


@needs_llvm
def test_stochastic_filtering_renders_the_texture_at_a_measured_pair_and_the_same_sphere_on_average(model, sampling):
    """The plugin's ``stochastic`` option: exact at a measured pair (one row of weight 1), and a sphere's image
    averaged over seeds equal to the deterministic one (an rgb model: the draws' mean is the blend)."""
    mi = lm.import_mitsuba(variant="llvm_ad_rgb")
    row = PAIRS[0]
    img, texel, interior = _patch_case(mi, model, sampling, row, px_per_texel=8, stochastic=True)
    ref = _reference_texture(model, row)
    np.testing.assert_allclose(img[interior], ref[texel[interior]], rtol=0, atol=F32_RTOL * float(ref.max()) * 10)
    rgb = linbtf.fit(model.reconstruct().to_color_model("rgb"), 8, color_model="rgb")

    def sphere(stochastic, spp, seed):
        d = scenes.scene_dict(
            mi,
            lm.bsdf_dict(rgb, sampler="cosine", scale=2.0, stochastic=stochastic),
            scene="sphere",
            light=(45.0, 30.0),
            resolution=(32, 32),
            spp=spp,
            max_depth=2,
        )
        return np.asarray(mi.render(mi.load_dict(d), spp=spp, seed=seed), dtype=np.float64)

    det = sphere(False, 256, 0)
    sto = np.mean([sphere(True, 256, s) for s in range(4)], axis=0)
    lit = det.mean(axis=2) > 0.05 * det.max()
    bias = abs(sto[lit].mean() - det[lit].mean()) / det[lit].mean()
    rel = np.abs(sto - det)[lit].mean() / det[lit].mean()  # per pixel: the draws' noise at 1,024 spp
    assert bias < 1e-3 and rel < 0.02, (bias, rel)
    # Negative control: the same stochastic render at 1 spp is far noisier than the averaged one.
    one = sphere(True, 1, 7)
    assert np.abs(one - det)[lit].mean() / det[lit].mean() > 5 * rel
    # The plugin says what it renders.
    bsdf = mi.load_dict(lm.bsdf_dict(rgb, stochastic=True))
    assert "stochastic=True" in str(bsdf)


def test_patch_in_scalar_rgb(model, sampling):
    mi = lm.import_mitsuba(variant="scalar_rgb")
    row = 30  # light 30 seen from the normal: 4 x 4 pixels a texel, 2 x 2 of them wholly inside it
    img, texel, interior = _patch_case(mi, model, sampling, row, px_per_texel=4, spp=1)
    assert interior.sum() > 0.1 * interior.size
    ref = _reference_texture(model, row)
    np.testing.assert_allclose(img[interior], ref[texel[interior]], rtol=0, atol=F32_RTOL * float(ref.max()) * 10)


# -- closed form: linbtf.synth's flat Lambert + GGX against Mitsuba's diffuse + roughconductor ------------

ROUGHNESS, ALBEDO = 0.6, 0.35  # GGX alpha = roughness^2 in both (linbtf.synth.surfaces.Surface)


@pytest.fixture(scope="module")
def lambert_ggx():
    """The synth renderer's flat case: no relief (no shadows, no parallax), no ambient, Fresnel f0 = 1."""
    from linbtf.synth.surfaces import Surface

    n = 4
    return Surface(
        height=np.zeros((n, n)),
        albedo=np.full((3, n, n), ALBEDO),
        roughness=np.full((n, n), ROUGHNESS),
        f0=np.ones((3, n, n)),
        ambient=0.0,
    )


def _closed_form(surface, light, view):
    """The synth renderer itself at arbitrary (light, view) pairs (q, 3): (q, 3) RGB, cosine included."""
    from linbtf.synth.shading import render

    pairs = linbtf.sampling.Sampling(light, view, name="pixels")
    return render(surface, pairs)[:, :, 0].T.astype(np.float64)


def _mitsuba_lambert_ggx(alpha, albedo):
    # blendbsdf is (1 - w) a + w b; w = 1/2 and the image doubled is the sum (reflectances must stay <= 1).
    return {
        "type": "blendbsdf",
        "weight": 0.5,
        "bsdf_0": {"type": "diffuse", "reflectance": {"type": "rgb", "value": albedo}},
        "bsdf_1": {"type": "roughconductor", "distribution": "ggx", "alpha": alpha, "material": "none"},
    }


@needs_llvm
def test_flat_lambert_ggx_renders_as_mitsubas_diffuse_plus_roughconductor(lambert_ggx):
    mi = lm.import_mitsuba(variant="llvm_ad_rgb")
    s = linbtf.sampling.dome1()
    from linbtf.synth.shading import render

    btf = linbtf.Btf(
        render(lambert_ggx, s), s, lambert_ggx.height.shape, color_model="rgb", meta={"cosine_in_data": True}
    )
    model = linbtf.fit(btf, 1)  # identical texels: rank 1 is exact (in the log-luminance model)
    light = (40.0, 20.0)

    def image(bsdf, double=False):
        d = scenes.scene_dict(mi, bsdf, scene="sphere", light=light, resolution=(64, 64), spp=1, max_depth=2)
        return np.asarray(mi.render(mi.load_dict(d), spp=1), dtype=np.float64) * (2 if double else 1), d

    A, d = image(lm.bsdf_dict(model))
    M = image(_mitsuba_lambert_ggx(ROUGHNESS**2, ALBEDO), double=True)[0]
    # spp = 1 and one seed: the AOVs see the very ray of each pixel, hence its exact local directions.
    a = _aov(mi, d, "p:position,s:dp_du")
    p, dpdu = (a[k].reshape(-1, 3).astype(np.float64) for k in ("p", "s"))
    # The unit sphere's normal is its position (Mitsuba 3.9.1's sh_normal AOV loses its x channel here).
    n = p / np.maximum(np.linalg.norm(p, axis=1, keepdims=True), 1e-30)
    sx = dpdu - n * np.sum(n * dpdu, axis=1, keepdims=True)
    sx /= np.linalg.norm(sx, axis=1, keepdims=True) + 1e-30
    sy = np.cross(n, sx)
    view = np.array([0.0, 0.0, 5.2]) - p
    view /= np.linalg.norm(view, axis=1, keepdims=True)
    lw = scenes.direction(*light)
    frame = np.stack([sx, sy, n], axis=1)  # (q, 3, 3): rows s, t, n
    vl, ll = np.einsum("qij,qj->qi", frame, view), frame @ lw
    cos_lim = np.cos(np.radians(60))  # inside the dome's measured 75 degrees, away from its boundary
    sel = (np.abs(np.linalg.norm(p, axis=1) - 1) < 1e-3) & (vl[:, 2] > cos_lim) & (ll[:, 2] > cos_lim)
    assert sel.sum() > 500
    A, M = A.reshape(-1, 3)[sel], M.reshape(-1, 3)[sel]
    T = _closed_form(lambert_ggx, ll[sel], vl[sel])  # the closed form at each pixel's directions
    I = lm.Material(model).eval(ll[sel], vl[sel], np.zeros((sel.sum(), 2)), ll[sel, 2])  # the plugin, in NumPy
    scale = float(T.max())
    tol = F32_RTOL * scale * 10
    # Mitsuba's own BSDFs compute the closed form; the plugin's render computes its NumPy evaluation.
    np.testing.assert_allclose(M, T, rtol=1e-4, atol=tol)
    np.testing.assert_allclose(A, I, rtol=1e-4, atol=tol)
    # Hence the two renders differ by the interpolation between the dome's directions, and no more.
    assert np.all(np.abs(A - M) <= np.abs(I - T) + 2 * (1e-4 * np.abs(T) + tol))
    interp = np.abs(I - T).mean() / T.mean()
    assert interp < 0.03, f"interpolation error {interp:.3%} of the ubo2014 dome for this lobe"
    # Negative controls: 20 % more alpha or 10 % more albedo are visible well beyond that.
    for alpha, albedo in ((1.2 * ROUGHNESS**2, ALBEDO), (ROUGHNESS**2, 1.1 * ALBEDO)):
        W = image(_mitsuba_lambert_ggx(alpha, albedo), double=True)[0].reshape(-1, 3)[sel]
        assert np.abs(A - W).mean() / T.mean() > 1.5 * interp


# -- the sampler: pdf integrates to 1 and matches the histogram (Mitsuba's chi-square test) --------------


@needs_llvm
@pytest.mark.parametrize("sampler, theta_i", [("lobes", 0.0), ("lobes", 50.0), ("cosine", 50.0)])
def test_sampler_chi_square_and_pdf_normalisation(model, sampler, theta_i):
    lm.import_mitsuba(variant="llvm_ad_rgb")
    import drjit as dr
    from mitsuba import chi2

    wi = scenes.direction(theta_i, 30.0).tolist()
    sample, pdf = chi2.BSDFAdapter("linbtf", lm.bsdf_dict(model, scale=3.0, sampler=sampler), wi=wi, uv=[0.37, 0.61])
    n = 100_000
    test = chi2.ChiSquareTest(
        domain=chi2.SphericalDomain(), sample_func=sample, pdf_func=pdf, sample_dim=3, sample_count=n, res=31, ires=8
    )
    assert test.run(significance_level=0.01), test.messages
    # The tabulated pdf (trapezoid rule on 8 x 8 points per cell) integrates to 1 over the sphere.
    assert abs(float(np.sum(test.pdf)) / n - 1) < 2e-3

    # Negative control: the same samples against a uniform hemisphere pdf are rejected.
    def wrong(wo, *args):
        return dr.select(wo.z > 0, 1 / (2 * np.pi), 0.0)

    bad = chi2.ChiSquareTest(
        domain=chi2.SphericalDomain(), sample_func=sample, pdf_func=wrong, sample_dim=3, sample_count=n, res=31, ires=8
    )
    assert not bad.run(significance_level=0.01, quiet=True)


# -- white furnace ---------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def white_lambert(sampling):
    """A white Lambertian BTF with the light's cosine included: B = cos(theta_l) / pi at every texel."""
    data = np.broadcast_to((sampling.light[:, 2] / np.pi)[None, :, None], (3, sampling.n, 16))
    return linbtf.Btf(np.ascontiguousarray(data), sampling, (4, 4), color_model="rgb", meta={"cosine_in_data": True})


@needs_llvm
def test_white_furnace(white_lambert):
    mi = lm.import_mitsuba(variant="llvm_ad_rgb")

    def furnace(cosine):
        d = scenes.scene_dict(
            mi,
            lm.bsdf_dict(white_lambert, cosine=cosine),
            scene="sphere",
            light=None,
            ambient=1.0,
            resolution=(32, 32),
            spp=16,
            max_depth=8,
        )
        d["integrator"]["hide_emitters"] = False  # the furnace: the environment is seen too
        img = np.asarray(mi.render(mi.load_dict(d), spp=16), dtype=np.float64).mean(axis=2)
        hit = _aov(mi, d, "d:depth")["d"][..., 0] > 0
        inner = hit & np.roll(hit, 1, 0) & np.roll(hit, -1, 0) & np.roll(hit, 1, 1) & np.roll(hit, -1, 1)
        px = img[inner]  # pixels wholly on the sphere
        return img, px.mean(), px.std() / np.sqrt(px.size), inner.sum()

    img, mean, sem, count = furnace("auto")
    assert count > 300
    assert np.abs(img - 1).max() < 1e-3 or abs(img.mean() - 1) < 4 * img.std() / np.sqrt(img.size)
    # Energy is conserved and nothing is lost: the sphere vanishes into the unit environment.
    assert abs(mean - 1) < max(4 * sem, 1e-4), (mean, sem)
    # Read as cosine-free, the same data is cos(theta_l) cos(theta_o) / pi: albedo 2/3 (up to the
    # interpolation of cos on the dome and its hold beyond 75 degrees, each under 1 %).
    _, mean_x, sem_x, _ = furnace("excluded")
    assert abs(mean_x - 2 / 3) < 0.02 + 4 * sem_x, (mean_x, sem_x)


# -- options, files and the command line -----------------------------------------------------------------


def test_material_options_and_texel_lookup(model):
    with pytest.raises(lm.RenderError, match="cosine"):
        lm.Material(model, cosine="maybe")
    with pytest.raises(lm.RenderError, match="scale"):
        lm.Material(model, scale=0)
    with pytest.raises(lm.RenderError, match="rank"):
        lm.Material(model, rank=13)
    with pytest.raises(lm.RenderError, match="LinearModel or a Btf"):
        lm.Material(np.zeros(3))
    with pytest.raises(lm.RenderError, match="stochastic must be True or False, got 'yes'"):
        lm.Material(model, stochastic="yes")  # a string (an XML <string>) is not read as a boolean
    assert lm.Material(model, stochastic=np.bool_(True)).stochastic is True
    m = lm.Material(model, scale=2.0)
    h, w = model.shape
    # frac((u, v) * 2): u = 0.3 -> 0.6, v = -0.05 -> 0.9 (wrapped), nearest texel, row-major x + w y.
    assert m.texels(np.array([[0.3, -0.05]]))[0] == int(0.6 * w) + w * int(0.9 * h)
    assert lm.Material(model).cosine_included  # measured data (no flag): included
    flagged = linbtf.model.LinearModel(
        model.channels, model.sampling, model.shape, color_model=model.color_model, meta={"cosine_in_data": False}
    )
    assert not lm.Material(flagged).cosine_included
    assert lm.Material(flagged, cosine="included").cosine_included


def test_llvm_library_honours_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("DRJIT_LIBLLVM_PATH", str(tmp_path / "libLLVM.so"))
    assert lm.llvm_library() == str(tmp_path / "libLLVM.so")


@needs_llvm
def test_cli_render_writes_png_and_exr(model, tmp_path):
    from linbtf.cli import main

    path = tmp_path / "m.npz"
    linbtf.io.write(path, model)
    assert (
        main(
            [
                "render",
                str(path),
                "-o",
                str(tmp_path / "c.png"),
                "--scene",
                "cloth",
                "--resolution",
                "24,16",
                "--spp",
                "2",
                "--ambient",
                "0.2",
                "--scale",
                "2",
                "--variant",
                "llvm_ad_rgb",
            ]
        )
        == 0
    )
    from PIL import Image

    with Image.open(tmp_path / "c.png") as im:
        assert im.size == (24, 16) and im.mode == "RGB"
        assert np.asarray(im).max() > 0
    assert (
        main(
            [
                "render",
                str(path),
                "-o",
                str(tmp_path / "p.exr"),
                "--scene",
                "patch",
                "--view",
                "30,0",
                "--light",
                "20,90",
                "--resolution",
                "16",
                "--spp",
                "1",
                "--max-depth",
                "2",
            ]
        )
        == 0
    )
    mi = lm.import_mitsuba(variant="llvm_ad_rgb")
    exr = np.asarray(mi.Bitmap(str(tmp_path / "p.exr")))
    assert exr.shape == (16, 16, 3) and np.isfinite(exr).all() and exr.max() > 0


@pytest.mark.parametrize(
    "args, message",
    [
        (["-o", "x.jpg"], "x.jpg: a rendering is written as .png or .exr"),
        (["-o", "x.png", "--light", "95,0"], "theta must lie in"),
        (["-o", "x.png", "--light", "45"], "THETA,PHI"),
        (["-o", "x.png", "--view", "10,0"], "--view applies to the patch scene only"),
        (["-o", "x.png", "--light", "none"], "needs light"),
        (["-o", "x.png", "--rank", "99"], "rank must be an integer"),
        (["-o", "x.png", "--envmap", "missing.exr"], "no such environment map"),
        (["-o", "x.png", "--spp", "0"], "--spp must be >= 1"),
    ],
)
def test_cli_render_refuses_bad_input(model, tmp_path, capsys, args, message):
    from linbtf.cli import main

    path = tmp_path / "m.npz"
    linbtf.io.write(path, model)
    args = [a if not a.startswith("x.") else str(tmp_path / a) for a in args]
    assert main(["render", str(path), *args, "--variant", "scalar_rgb", "--resolution", "4"]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x.png").exists()


def test_cli_render_refuses_a_missing_file(tmp_path, capsys):
    from linbtf.cli import main

    assert main(["render", str(tmp_path / "none.npz"), "-o", str(tmp_path / "x.png")]) == 2
    assert "no such file" in capsys.readouterr().err


# -- real data: the RTI lion (shared/data/rti-lion, for tests only) ------------------------------------

LION = find_shared_data("rti-lion", "dirs.lp") or Path("shared/data/rti-lion")


@needs_llvm
@pytest.mark.skipif(
    not (LION / "dirs.lp").is_file(), reason="the real RTI capture (shared/data/rti-lion) lies beside the checkout only"
)
def test_real_rti_photographs_render_as_themselves():
    """240 photographs from one camera: the patch seen from it under light i renders photograph i's model."""
    from linbtf.io.images import read_image

    lines = (LION / "dirs.lp").read_text().split("\n")[1:241]
    names = [ln.split()[0] for ln in lines]
    lights = np.array([[float(x) for x in ln.split()[1:4]] for ln in lines])
    imgs = np.stack([read_image(LION / n)[0] for n in names])  # (240, 43, 64, 3) linear
    n, h, w, _ = imgs.shape
    s = linbtf.sampling.Sampling(lights, np.tile([0.0, 0.0, 1.0], (n, 1)), name="rti-lion")
    btf = linbtf.Btf(imgs.reshape(n, h * w, 3).transpose(2, 0, 1), s, (h, w), color_model="rgb")
    model = linbtf.fit(btf, 24, color_model="rgb")
    mi = lm.import_mitsuba(variant="llvm_ad_rgb")
    row = int(np.argmax(lights[:, 2] < 0.8))  # an oblique light
    img, texel, interior = _patch_case(mi, model, s, row, px_per_texel=3, spp=1)
    assert interior.sum() > 0.1 * interior.size
    ref = _reference_texture(model, row)
    scale = float(ref.max())
    np.testing.assert_allclose(img[interior], ref[texel[interior]], rtol=0, atol=F32_RTOL * scale * 10)
    # Negative control: the neighbouring photograph's light gives another texture.
    other = _reference_texture(model, row + 1)
    assert np.abs(img[interior] - other[texel[interior]]).max() > 100 * F32_RTOL * scale


def test_a_ubo_btf_file_renders_as_its_model(model, tmp_path):
    """A model written as DFMF .btf and loaded by the plugin: its factors, never a decompressed BTF."""
    path = linbtf.io.write(tmp_path / "m.btf", model, dtype="single")
    mat = lm.load_material(path)
    assert isinstance(mat.source, linbtf.model.LinearModel)
    assert mat.cosine_included  # linbtf.synth data carry the flag into the file's header
    rng = np.random.default_rng(0)
    v = rng.normal(size=(2, 500, 3))
    v[..., 2] = np.abs(v[..., 2]) + 0.1
    light, view = v / np.linalg.norm(v, axis=-1, keepdims=True)
    uv = rng.random((500, 2))
    want = lm.Material(model).eval(light, view, uv, light[:, 2])
    got = mat.eval(light, view, uv, light[:, 2])
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-6 * float(np.abs(want).max()))


# -- around the render: passes, progress, Ctrl-C, the scalar_rgb warning -----------------------------------


def test_passes_split_the_samples():
    assert scenes.passes(1) == [1]
    assert scenes.passes(64) == [4] * 16
    p = scenes.passes(37)
    assert sum(p) == 37 and len(p) == 16 and max(p) - min(p) <= 1


@needs_llvm
def test_render_reports_progress_per_pass(model):
    calls = []
    rgb = scenes.render(
        model,
        scene="sphere",
        resolution=(8, 8),
        spp=5,
        variant="llvm_ad_rgb",
        progress=lambda done, total, s: calls.append((done, total)),
    )
    assert [c[0] for c in calls] == [1, 2, 3, 4, 5] and all(c[1] == 5 for c in calls)
    assert rgb.shape == (8, 8, 3) and np.isfinite(rgb).all()


@needs_llvm
def test_ctrl_c_exits_130_and_writes_nothing(model, tmp_path, capsys, monkeypatch):
    import signal

    from linbtf.cli import main

    mi = lm.import_mitsuba(variant="llvm_ad_rgb")
    path = tmp_path / "m.npz"
    linbtf.io.write(path, model)
    original = mi.render

    def interrupted_render(*args, **kw):
        signal.raise_signal(signal.SIGINT)  # Ctrl-C while Mitsuba renders a pass
        return original(*args, **kw)

    monkeypatch.setattr(mi, "render", interrupted_render)
    out = tmp_path / "x.png"
    assert (
        main(["render", str(path), "-o", str(out), "--resolution", "8", "--spp", "4", "--variant", "llvm_ad_rgb"])
        == 130
    )
    err = capsys.readouterr().err
    assert "interrupted" in err and "Traceback" not in err and "RuntimeError" not in err
    assert not out.exists() and not list(tmp_path.glob("*.png*"))


def test_scalar_rgb_warns_with_the_expected_time(model, tmp_path, capsys):
    from linbtf.cli import main

    path = tmp_path / "m.npz"
    linbtf.io.write(path, model)
    out = tmp_path / "s.png"
    assert (
        main(["render", str(path), "-o", str(out), "--resolution", "6", "--spp", "1", "--variant", "scalar_rgb"]) == 0
    )
    err = capsys.readouterr().err
    assert "warning: scalar_rgb" in err and "us each here: 6 x 6 x 1 spp takes about" in err
    assert out.exists()
    # -q: no warning.
    assert (
        main(
            [
                "render",
                str(path),
                "-o",
                str(out),
                "--resolution",
                "6",
                "--spp",
                "1",
                "--variant",
                "scalar_rgb",
                "-q",
                "--force",
            ]
        )
        == 0
    )
    assert "warning" not in capsys.readouterr().err
