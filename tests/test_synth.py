import numpy as np
import pytest

import linbtf
from linbtf.errors import ShapeError
from linbtf.sampling import Sampling, spherical_to_cartesian
from linbtf.synth import Surface, render
from linbtf.synth.render import shadow_maps, trace_views

F32 = np.finfo(np.float32).eps


def flat_surface(h=6, w=5, albedo=(0.5, 0.3, 0.2), rough=0.4, f0=0.04, ambient=0.05):
    return Surface(np.zeros((h, w)), np.broadcast_to(np.asarray(albedo)[:, None, None], (3, h, w)).copy(),
                   np.full((h, w), rough), np.full((3, h, w), f0), ambient=ambient)


def ggx_reference(l, v, albedo, rough, f0, ambient):
    """Lambert + GGX (Walter et al. 2007) with Smith G and Schlick F on a flat facet, times cos(theta_l)."""
    n = np.array([0.0, 0.0, 1.0])
    a2 = rough**4
    hv = (l + v) / np.linalg.norm(l + v)
    nl, nv, nh, vh = l @ n, v @ n, hv @ n, hv @ v
    D = a2 / (np.pi * (nh**2 * (a2 - 1) + 1) ** 2)
    G1 = lambda x: 2 * x / (x + np.sqrt(a2 + (1 - a2) * x**2))
    F = f0 + (1 - f0) * (1 - vh) ** 5
    brdf = np.asarray(albedo) / np.pi + D * G1(nl) * G1(nv) * F / (4 * nl * nv)
    return brdf * nl + ambient * np.asarray(albedo) * l[2]


class TestRendererReferences:
    def test_flat_surface_equals_closed_form(self, small_sampling):
        s = flat_surface()
        out = render(s, small_sampling)
        assert out.shape == (3, small_sampling.n, 30) and out.dtype == np.float32
        for r in [0, 7, 100, 200, 360]:
            ref = ggx_reference(small_sampling.light[r], small_sampling.view[r], (0.5, 0.3, 0.2), 0.4, 0.04, 0.05)
            for c in range(3):
                np.testing.assert_allclose(out[c, r], ref[c], rtol=2e-5)

    def test_reciprocity_on_flat_surface(self, small_sampling):
        out = render(flat_surface(), small_sampling)
        nl, nv = small_sampling.grid
        theta = np.arccos(small_sampling.light[:nl, 2])
        for li, vi in [(3, 9), (0, 18), (12, 5)]:
            a = out[:, small_sampling.row(li, vi)] / np.cos(theta[li])
            b = out[:, small_sampling.row(vi, li)] / np.cos(theta[vi])
            np.testing.assert_allclose(a, b, rtol=1e-5)

    def test_texture_is_uniform_on_flat_surface(self, small_sampling):
        out = render(flat_surface(), small_sampling)
        assert np.ptp(out, axis=2).max() < 1e-6


def pillar(height=6.0, size=32):
    h = np.zeros((size, size))
    h[15:18, 15:18] = height
    return h


class TestShadowsAndParallax:
    def test_cast_shadow_falls_away_from_light(self):
        light = spherical_to_cartesian(np.deg2rad(60), 0.0)[None]  # from +x
        vis = shadow_maps(pillar(), light)[0]
        length = 6.0 * np.tan(np.deg2rad(60))  # 10.4 texels behind the pillar
        assert vis[16, 16 - 3] < 0.01 and vis[16, int(16 - length + 2)] < 0.01
        assert vis[16, 16 + 4] == 1.0 and vis[16, int(16 - length - 3)] == 1.0
        assert vis[5, 16 - 5] == 1.0  # another row: lit

    def test_zenith_light_casts_no_shadow(self):
        vis = shadow_maps(pillar(), np.array([[0.0, 0.0, 1.0]]))
        assert np.all(vis == 1)

    def test_parallax_and_masking(self):
        h = pillar()
        view = spherical_to_cartesian(np.deg2rad(60), 0.0)[None]  # camera towards +x
        x, y = trace_views(h, view)
        x = x[0].reshape(32, 32) % 32
        # The pillar top (height 6) is seen displaced away from the camera by 6 tan(60) - offset of the mean.
        shift = (6.0 - h.mean()) * np.tan(np.deg2rad(60))
        seen = x[16, int(round(16 - shift))]
        assert 14.5 <= seen <= 17.5
        # Ground hidden behind the pillar (towards -x) is never the visible point of any texel.
        ground_hits = x[16][(x[16] < 14.5)]
        hidden = (ground_hits > 16 - 6 * np.tan(np.deg2rad(60)) + 1) & (ground_hits < 14.5)
        assert not hidden.any()
        # Negative control: from straight above nothing is displaced.
        x0, _ = trace_views(h, np.array([[0.0, 0.0, 1.0]]))
        np.testing.assert_array_equal(x0[0].reshape(32, 32)[16], np.arange(32))

    def test_shadow_in_rendering(self):
        d = np.array([spherical_to_cartesian(np.deg2rad(60), 0.0)])
        s = Sampling(d, np.array([[0.0, 0.0, 1.0]]))
        surf = flat_surface(32, 32)
        surf.height = pillar()
        out = render(surf, s)[0, 0].reshape(32, 32)
        assert out[16, 9] < 0.3 * out[16, 22]


class TestMaterials:
    def test_deterministic_from_seed(self, small_sampling):
        a = linbtf.synth.material("leather", 10, small_sampling, rng=5)
        b = linbtf.synth.material("leather", 10, small_sampling, rng=5)
        np.testing.assert_array_equal(a.data, b.data)
        assert a.meta["params"] == b.meta["params"]

    def test_same_kind_differs_across_seeds(self, small_sampling):
        a = linbtf.synth.material("wood", 10, small_sampling, rng=1)
        b = linbtf.synth.material("wood", 10, small_sampling, rng=2)
        assert np.linalg.norm(a.data - b.data) > 0.1 * np.linalg.norm(a.data)
        assert a.meta["params"] != b.meta["params"]

    @pytest.mark.parametrize("kind", sorted(linbtf.synth.KINDS))
    def test_physical_range(self, small_sampling, kind):
        b = linbtf.synth.material(kind, 10, small_sampling, rng=0)
        assert b.color_model == "rgb" and b.data.dtype == np.float32
        assert np.all(np.isfinite(b.data)) and b.data.min() >= 0 and b.data.max() > 0
        assert b.meta["kind"] == kind and b.meta["seed"] == 0

    def test_kinds_differ(self, small_sampling):
        def stats(kind, seed):
            Y = linbtf.synth.material(kind, 24, small_sampling, rng=seed).data.mean(axis=0)
            t = Y[small_sampling.row(10, 0)]  # light at 60 degrees, view from above
            return Y.max() / np.median(Y), t.std() / t.mean()

        for seed in (0, 1):
            spec_ratio, _ = stats("specular", seed)
            wood_ratio, wood_cv = stats("wood", seed)
            _, relief_cv = stats("relief", seed)
            assert spec_ratio > 10 * wood_ratio  # a highlight dominates a specular material
            assert relief_cv > 2 * wood_cv  # strong relief: deep shadows at grazing light

    def test_database(self, small_sampling):
        db = linbtf.synth.database(("wood", "fabric"), per_kind=2, size=6, sampling=small_sampling, seed=3)
        assert [b.name for b in db] == ["wood-00", "wood-01", "fabric-00", "fabric-01"]
        # material (fabric, 1) does not depend on what else was asked for
        alone = linbtf.synth.database(("fabric",), per_kind=2, size=6, sampling=small_sampling, seed=3)
        np.testing.assert_array_equal(alone[1].data, db[3].data)
        other_seed = linbtf.synth.database(("fabric",), per_kind=1, size=6, sampling=small_sampling, seed=4)
        assert not np.array_equal(other_seed[0].data, db[2].data)

    def test_bad_arguments(self, small_sampling):
        with pytest.raises(ShapeError, match="unknown material kind"):
            linbtf.synth.material("marble", 8, small_sampling)
        with pytest.raises(ShapeError, match="at least 4 x 4"):
            linbtf.synth.material("wood", 2, small_sampling)
        with pytest.raises(ShapeError, match="GiB"):
            linbtf.synth.material("wood", 4096, "dome1")
        with pytest.raises(TypeError, match="rng"):
            linbtf.synth.material("wood", 8, small_sampling, rng="seed")

    def test_rectangular_and_preset_names(self):
        b = linbtf.synth.material("fabric", (6, 9), "ubo2003", rng=0)
        assert b.shape == (6, 9) and b.n == 6561
