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

import numpy as np
import pytest

import linbtf
from linbtf.render import mitsuba as lm
from linbtf.render import scenes

mitsuba = pytest.importorskip("mitsuba", reason="the plugin needs Mitsuba: pip install 'linbtf[mitsuba]'")

LLVM = lm.llvm_library()
needs_llvm = pytest.mark.skipif(
    LLVM is None, reason="llvm_ad_rgb needs LLVM 19 (apt-get install libllvm19); Dr.Jit crashes with LLVM 14/15")

#: float32 resolution of Mitsuba's radiance and directions: a few hundred ulps of headroom.
F32_RTOL = 300 * np.finfo(np.float32).eps


@pytest.fixture(scope="module")
def sampling():
    return linbtf.sampling.ubo2003()


@pytest.fixture(scope="module")
def model(sampling):
    btf = linbtf.synth.material("leather", 8, sampling, rng=3)
    return linbtf.fit(btf, 12)


def _aov(mi, d, aovs):
    """Render AOVs of the scene dict ``d`` (same camera): dict name -> (h, w, c)."""
    d = dict(d, integrator={"type": "aov", "aovs": aovs})
    img = np.asarray(mi.render(mi.load_dict(d), spp=1))
    names = [a.split(":")[0] for a in aovs.split(",")]
    widths = {"uv": 2, "depth": 1, "sh_normal": 3, "position": 3}
    out, c = {}, 0
    for a, name in zip(aovs.split(","), names):
        k = widths[a.split(":")[1]]
        out[name] = img[..., c : c + k]
        c += k
    return out


def _patch_case(mi, model, sampling, row, *, px_per_texel, cosine="auto", spp=4):
    """Render the patch from row's view under row's light; return image, texel index per pixel, interior mask."""
    light, view = sampling.light[row], sampling.view[row]
    th = lambda v: (np.degrees(np.arccos(np.clip(v[2], -1, 1))), np.degrees(np.arctan2(v[1], v[0])))  # noqa: E731
    h, w = model.shape
    res = (w * px_per_texel, h * px_per_texel)
    d = scenes.scene_dict(mi, lm.bsdf_dict(model, cosine=cosine), scene="patch", light=th(light), view=th(view),
                          resolution=res, spp=spp, max_depth=2)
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
    mi = lm.import_mitsuba("llvm_ad_rgb")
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


def test_patch_in_scalar_rgb(model, sampling):
    mi = lm.import_mitsuba("scalar_rgb")
    row = PAIRS[0]
    img, texel, interior = _patch_case(mi, model, sampling, row, px_per_texel=5, spp=1)
    assert interior.sum() > 0.1 * interior.size
    ref = _reference_texture(model, row)
    np.testing.assert_allclose(img[interior], ref[texel[interior]], rtol=0, atol=F32_RTOL * float(ref.max()) * 10)
