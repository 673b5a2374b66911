import numpy as np
import pytest

import linbtf
from linbtf.errors import ArgumentError, ShapeError
from linbtf.sampling import Sampling, spherical_to_cartesian
from linbtf.synth import Surface, render
from linbtf.synth.shading import shadow_maps, trace_views

F32 = np.finfo(np.float32).eps


def flat_surface(h=6, w=5, albedo=(0.5, 0.3, 0.2), rough=0.4, f0=0.04, ambient=0.05):
    return Surface(
        np.zeros((h, w)),
        np.broadcast_to(np.asarray(albedo)[:, None, None], (3, h, w)).copy(),
        np.full((h, w), rough),
        np.full((3, h, w), f0),
        ambient=ambient,
    )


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
        a = linbtf.synth.material("leather", 10, sampling=small_sampling, rng=5)
        b = linbtf.synth.material("leather", 10, sampling=small_sampling, rng=5)
        np.testing.assert_array_equal(a.data, b.data)
        assert a.meta["params"] == b.meta["params"]

    def test_same_kind_differs_across_seeds(self, small_sampling):
        a = linbtf.synth.material("wood", 10, sampling=small_sampling, rng=1)
        b = linbtf.synth.material("wood", 10, sampling=small_sampling, rng=2)
        assert np.linalg.norm(a.data - b.data) > 0.1 * np.linalg.norm(a.data)
        assert a.meta["params"] != b.meta["params"]

    @pytest.mark.parametrize("kind", sorted(linbtf.synth.KINDS))
    def test_physical_range(self, small_sampling, kind):
        b = linbtf.synth.material(kind, 10, sampling=small_sampling, rng=0)
        assert b.color_model == "rgb" and b.data.dtype == np.float32
        assert np.all(np.isfinite(b.data)) and b.data.min() >= 0 and b.data.max() > 0
        assert b.meta["kind"] == kind and b.meta["seed"] == 0

    def test_kinds_differ(self, small_sampling):
        def stats(kind, seed):
            Y = linbtf.synth.material(kind, 24, sampling=small_sampling, rng=seed).data.mean(axis=0)
            t = Y[small_sampling.row(10, 0)]  # light at 60 degrees, view from above
            return Y.max() / np.median(Y), t.std() / t.mean()

        for seed in (0, 1):
            spec_ratio, _ = stats("specular", seed)
            wood_ratio, wood_cv = stats("wood", seed)
            _, relief_cv = stats("relief", seed)
            assert spec_ratio > 10 * wood_ratio  # a highlight dominates a specular material
            assert relief_cv > 2 * wood_cv  # strong relief: deep shadows at grazing light

    def test_database(self, small_sampling):
        db = linbtf.synth.database(kinds=("wood", "fabric"), per_kind=2, size=6, sampling=small_sampling, rng=3)
        assert [b.name for b in db] == ["wood-00", "wood-01", "fabric-00", "fabric-01"]
        # material (fabric, 1) does not depend on what else was asked for
        alone = linbtf.synth.database(kinds=("fabric",), per_kind=2, size=6, sampling=small_sampling, rng=3)
        np.testing.assert_array_equal(alone[1].data, db[3].data)
        other_seed = linbtf.synth.database(kinds=("fabric",), per_kind=1, size=6, sampling=small_sampling, rng=4)
        assert not np.array_equal(other_seed[0].data, db[2].data)

    def test_bad_arguments(self, small_sampling):
        with pytest.raises(ShapeError, match="unknown material kind"):
            linbtf.synth.material("marble", 8, sampling=small_sampling)
        with pytest.raises(ShapeError, match="at least 4 x 4"):
            linbtf.synth.material("wood", 2, sampling=small_sampling)
        with pytest.raises(ShapeError, match="GiB"):
            linbtf.synth.material("wood", 4096, sampling="dome1")
        with pytest.raises(ArgumentError, match="rng"):
            linbtf.synth.material("wood", 8, sampling=small_sampling, rng="seed")

    def test_rectangular_and_preset_names(self):
        b = linbtf.synth.material("fabric", (6, 9), sampling="ubo2003", rng=0)
        assert b.shape == (6, 9) and b.n == 6561


def uv_correlation(btf):
    """corr(U/Y, V/Y) over every angle pair and texel of a material (the issue 17 measure)."""
    from linbtf.color import rgb_to_logyuv

    c = rgb_to_logyuv(btf.data, axis=0)
    return float(np.corrcoef(c[1].ravel(), c[2].ravel())[0, 1])


class TestRicherMaterials:
    @pytest.mark.parametrize("kind", sorted(linbtf.synth.KINDS))
    def test_chroma_spreads_over_a_plane(self, small_sampling, kind):
        # Material 1 of a seed-0 database, as the experiments draw it.
        b = linbtf.synth.database(kinds=(kind,), per_kind=2, size=16, sampling=small_sampling, rng=0)[1]
        assert abs(uv_correlation(b)) < 0.9

    def test_one_pigment_and_a_white_highlight_is_a_chroma_line(self, small_sampling):
        # Negative control: what every kind was before issue 17 (corr -1.000000 for wood).
        s = linbtf.synth.make_surface("wood", (16, 16), np.random.default_rng(0))
        s.albedo = s.albedo.mean(axis=(1, 2), keepdims=True) * (0.5 + s.albedo.mean(axis=0, keepdims=True))
        s.f0 = np.full_like(s.f0, 0.04)
        s.interreflection = 0.0
        b = linbtf.Btf(render(s, small_sampling), small_sampling, (16, 16), color_model="rgb")
        assert abs(uv_correlation(b)) > 0.999

    def test_tile_is_a_near_mirror(self):
        for seed in range(3):
            s = linbtf.synth.make_surface("tile", (16, 16), np.random.default_rng(seed))
            c = s.slope_cov
            peak = 0.5 * (c[0] + c[2]) + np.sqrt(0.25 * (c[0] - c[2]) ** 2 + c[1] ** 2)
            alpha2 = s.roughness**4 + peak  # the lobe's widest axis, sub-texel slopes included
            assert alpha2.max() <= 0.05**4 * (1 + 1e-9) and s.roughness.max() <= 0.05
            assert np.ptp(s.height) > 0.3 and s.f0.max() < 0.1  # bumps; a white dielectric highlight
        # Negative control: the specular kind is rougher.
        assert linbtf.synth.make_surface("specular", (16, 16), np.random.default_rng(0)).roughness.min() > 0.05

    def test_kind_ids_fixed_and_distinct(self):
        ids = linbtf.synth.surfaces.KIND_IDS
        assert set(ids) == set(linbtf.synth.KINDS) and len(set(ids.values())) == len(ids)


def anisotropic_ggx(l, v, ax, ay, f0):
    """Anisotropic GGX (Heitz 2014, eq. 85) on a flat facet times cos(theta_l), Smith G1 at alpha^2 = (ax^2 + ay^2)/2."""
    hv = (l + v) / np.linalg.norm(l + v)
    cos_h = hv[2]
    tan2 = (1 - cos_h**2) / cos_h**2
    phi = np.arctan2(hv[1], hv[0])
    D = 1 / (np.pi * ax * ay * cos_h**4 * (1 + tan2 * (np.cos(phi) ** 2 / ax**2 + np.sin(phi) ** 2 / ay**2)) ** 2)
    a2 = 0.5 * (ax**2 + ay**2)
    G1 = lambda x: 2 * x / (x + np.sqrt(a2 + (1 - a2) * x**2))
    F = f0 + (1 - f0) * (1 - hv @ v) ** 5
    return D * G1(l[2]) * G1(v[2]) * F / (4 * v[2])


class TestFootprintAndLobes:
    def test_anisotropic_lobe_equals_closed_form(self, small_sampling):
        s = flat_surface(albedo=(0.0, 0.0, 0.0), rough=0.3, ambient=0.0)
        across, along = 0.6, 0.1
        s.slope_cov = np.broadcast_to(np.array([across**2, 0.0, along**2])[:, None, None], (3, 6, 5)).copy()
        out = render(s, small_sampling)
        ax, ay = np.sqrt(0.3**4 + across**2), np.sqrt(0.3**4 + along**2)
        for r in [7, 100, 200, 250, 360]:
            ref = anisotropic_ggx(small_sampling.light[r], small_sampling.view[r], ax, ay, 0.04)
            np.testing.assert_allclose(out[:, r], ref, rtol=2e-5, atol=1e-7)
        # The highlight stretches across the fibre: light from +x (across) against +y (along), view above,
        # half vectors 30 degrees off the normal.
        nl, _ = small_sampling.grid
        az = np.degrees(np.arctan2(small_sampling.light[:nl, 1], small_sampling.light[:nl, 0])) % 360
        ring = np.isclose(small_sampling.light[:nl, 2], np.cos(np.deg2rad(60)))
        i_x = int(np.flatnonzero(ring & np.isclose(az, 0, atol=1))[0])
        i_y = int(np.flatnonzero(ring & np.isclose(az, 90, atol=1))[0])
        assert out[0, small_sampling.row(i_x, 0), 0] > 20 * out[0, small_sampling.row(i_y, 0), 0]

    def test_footprint_diffuse_equals_supersampled_rendering(self, small_sampling):
        from linbtf.synth.surfaces import SUBSAMPLES as S, footprint

        gen = np.random.default_rng(3)
        h = w = 6
        fine = 0.015 * linbtf.synth.noise.spectral_noise((S * h, S * w), gen, beta=1.0, lowest=0.5 * h)
        kw = dict(albedo=(0.5, 0.3, 0.2), rough=0.4, f0=0.0, ambient=0.0)
        ref_surface = flat_surface(S * h, S * w, **kw)
        ref_surface.height = S * fine  # the same slopes in sub-sample units
        ref = render(ref_surface, small_sampling).reshape(3, -1, h, S, w, S).mean(axis=(3, 5)).reshape(3, -1, h * w)
        coarse = flat_surface(h, w, **kw)
        coarse.height, coarse.normal, coarse.slope_cov = footprint(fine, s=S)
        got = render(coarse, small_sampling)
        point = flat_surface(h, w, **kw)
        point.height = coarse.height  # negative control: the footprint's mean height, point-sampled normals
        naive = render(point, small_sampling)
        rows = [small_sampling.row(li, 0) for li in range(small_sampling.grid[0])]  # view from above
        scale = ref[:, rows].max()
        np.testing.assert_allclose(got[:, rows], ref[:, rows], atol=1e-5 * scale)
        assert np.abs(naive[:, rows] - ref[:, rows]).max() > 100 * np.abs(got[:, rows] - ref[:, rows]).max()

    def test_interreflection_tints_cavities_by_the_neighbours(self, small_sampling):
        s = flat_surface(32, 32, albedo=(0.6, 0.3, 0.1), ambient=0.0, f0=0.0)
        s.height = -pillar(4.0)  # a pit
        s.albedo[:, 10:22, 10:22] = np.array([0.1, 0.3, 0.6])[:, None, None]
        off = render(s, small_sampling)
        s.interreflection = 0.5
        on = render(s, small_sampling)
        added = (on - off)[:, small_sampling.row(0, 0)].reshape(3, 32, 32)  # light and view at the zenith
        assert np.allclose(added[:, 2, 2], 0, atol=1e-7)  # open ground: nothing occluded, no bounce
        pit = added[:, 16, 16]
        assert pit.min() > 0
        bounce = pit / np.array([0.1, 0.3, 0.6])  # divide out the texel's own albedo
        neighbours = linbtf.synth.noise.blur(s.albedo, 2.0)[:, 16, 16]
        np.testing.assert_allclose(bounce / bounce.sum(), neighbours / neighbours.sum(), rtol=1e-4)


def test_database_seed_is_now_rng(small_sampling):
    """``seed=`` of synth.database/iter_database is ``rng=`` (issue 18): same database, with a DeprecationWarning."""
    opts = dict(kinds=("wood",), per_kind=1, size=6, sampling=small_sampling)
    new = linbtf.synth.database(rng=3, **opts)
    with pytest.warns(DeprecationWarning, match="rng="):
        old = linbtf.synth.database(seed=3, **opts)
    assert np.array_equal(old[0].data, new[0].data)
    assert not np.array_equal(linbtf.synth.database(rng=4, **opts)[0].data, new[0].data)  # the seed matters
    gen = np.random.default_rng(5)
    assert next(linbtf.synth.iter_database(rng=gen, **opts)).data.shape == new[0].data.shape
    with pytest.raises(ArgumentError, match="rng"):
        linbtf.synth.database(rng=-1, **opts)


def test_worley_equals_the_all_seeds_formula_and_its_memory_does_not_grow_with_the_seeds():
    """Cellular noise in seed chunks: the same distances as all seeds at once, in bounded memory.

    All seeds at once needed 8 n_points h w bytes per temporary (15 GB for a 400 x 400 leather,
    which killed the full UBO2014 benchmark); the chunked loop keeps the two nearest so far.
    """
    import tracemalloc

    from linbtf.synth.noise import worley

    def reference(shape, n_points, rng):  # every seed's distance at once, fully sorted
        h, w = shape
        seeds = rng.uniform(0, 1, (n_points, 2)) * (h, w)
        y, x = np.mgrid[0:h, 0:w]
        dy, dx = np.abs(y[None] - seeds[:, 0, None, None]), np.abs(x[None] - seeds[:, 1, None, None])
        d = np.hypot(np.minimum(dy, h - dy), np.minimum(dx, w - dx))
        order = np.argsort(d, axis=0)[:2]
        d2 = np.take_along_axis(d, order, axis=0)
        return d2[0], d2[1], order[0]

    for shape, n in (((24, 40), 2), ((24, 40), 9), ((300, 300), 200)):  # one chunk; and 3 chunks of 93
        got, want = worley(shape, n, np.random.default_rng(3)), reference(shape, n, np.random.default_rng(3))
        for g, r in zip(got, want):
            np.testing.assert_array_equal(g, r)
    peaks = []
    for n in (150, 600):  # 400 x 400: chunks of 52 seeds
        tracemalloc.start()
        worley((400, 400), n, np.random.default_rng(1))
        peaks.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
    assert peaks[1] < 1.3 * peaks[0]  # all seeds at once: 4x
    assert peaks[1] < 600 * 400 * 400 * 8  # below one all-seeds temporary


def test_bilinear_of_layers_equals_indexing_first():
    from linbtf.errors import ShapeError
    from linbtf.synth.noise import bilinear

    g = np.random.default_rng(5)
    field = g.random((9, 13, 17), dtype=np.float32)
    layers = np.array([4, 0, 4, 8, 2])
    x, y = g.uniform(-20, 40, 31), g.uniform(-20, 40, 31)  # periodic wrap both ways
    got = bilinear(field, x, y, layers=layers)
    np.testing.assert_array_equal(got, bilinear(field[layers], x, y))
    assert got.shape == (5, 31) and got.dtype == np.float32
    # Negative control: other layers give other values.
    assert not np.array_equal(got, bilinear(field[layers[::-1]], x, y))
    with pytest.raises(ShapeError, match="layers= needs a"):
        bilinear(field[0], x, y, layers=layers)
