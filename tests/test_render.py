"""The shared direction interpolation and evaluation (linbtf.render).

References are independent of the code under test: affine functions that
barycentric weights must reproduce exactly, a brute-force nearest point on
the hull polygon, the model's own dense reconstruction and
:func:`linbtf.color.convert`.
"""

from __future__ import annotations

import numpy as np
import pytest

import linbtf
from linbtf.color import COLOR_MODELS, EPS, convert, decode_rgb
from linbtf.errors import ColorError, SamplingError, ShapeError
from linbtf.render import HemisphereInterpolator, PairInterpolator, evaluate, evaluate_rows, project, texture
from linbtf.sampling import Sampling, spherical_to_cartesian

F64 = np.finfo(np.float64).eps


def _random_directions(rng, q, max_theta=np.radians(80)):
    theta = np.arccos(rng.uniform(np.cos(max_theta), 1.0, q))
    phi = rng.uniform(-np.pi, np.pi, q)
    return spherical_to_cartesian(theta, phi)


class TestProject:
    def test_pole_and_ring(self):
        p = project([[0, 0, 1.0], [np.sin(0.5), 0, np.cos(0.5)], [0, -np.sin(0.3), np.cos(0.3)]])
        np.testing.assert_allclose(p, [[0, 0], [0.5, 0], [0, -0.3]], atol=10 * F64)

    def test_refuses_zero_and_nan(self):
        with pytest.raises(SamplingError):
            project([[0, 0, 0.0]])
        with pytest.raises(SamplingError):
            project([[np.nan, 0, 1.0]])


@pytest.fixture(scope="module")
def dome():
    return HemisphereInterpolator(linbtf.sampling.preset("ubo2003").light[:81])


@pytest.fixture(scope="module")
def data():
    s = linbtf.sampling.ubo2003()
    btf = linbtf.synth.material("leather", 8, sampling=s, rng=2)
    return btf, linbtf.fit(btf, 12)


class TestHemisphereInterpolator:
    def test_measured_directions_are_one_hot(self, dome):
        idx, w = dome.weights(dome.directions)
        np.testing.assert_allclose(w.max(axis=1), 1.0, atol=100 * F64)
        assert (idx[np.arange(len(idx)), w.argmax(axis=1)] == np.arange(len(idx))).all()

    def test_reproduces_affine_functions_inside(self, dome):
        # Barycentric weights reproduce every affine function of the projected point exactly.
        rng = np.random.default_rng(0)
        q = _random_directions(rng, 2000, max_theta=np.radians(74))
        idx, w = dome.weights(q)
        assert (w >= 0).all()
        np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=10 * F64)
        a, c = np.array([0.7, -1.3]), 0.25
        f = dome.points @ a + c
        np.testing.assert_allclose(np.sum(w * f[idx], axis=1), project(q) @ a + c, atol=1e3 * F64)

    def test_outside_goes_to_nearest_boundary_point(self, dome):
        rng = np.random.default_rng(1)
        q = spherical_to_cartesian(np.radians(rng.uniform(76, 89, 200)), rng.uniform(-np.pi, np.pi, 200))
        idx, w = dome.weights(q)
        assert (np.count_nonzero(w, axis=1) <= 2).all()
        got = np.sum(w[..., None] * dome.points[idx], axis=1)
        # Brute force: the hull polygon sampled finely along each edge.
        t = np.linspace(0, 1, 2001)[:, None, None]
        a, b = dome.points[dome.hull[:, 0]], dome.points[dome.hull[:, 1]]
        dense = (a + t * (b - a)).reshape(-1, 2)
        p = project(q)
        best = dense[np.argmin(((p[:, None] - dense[None]) ** 2).sum(-1), axis=1)]
        edge = np.max(np.linalg.norm(b - a, axis=1))
        np.testing.assert_allclose(got, best, atol=edge / 2000)
        # Negative control: the boundary point is not the query itself.
        assert np.min(np.linalg.norm(got - p, axis=1)) > 0.01

    def test_single_and_collinear(self):
        one = HemisphereInterpolator([[0, 0, 1.0]])
        idx, w = one.weights(_random_directions(np.random.default_rng(2), 5))
        assert (idx == 0).all() and (w[:, 0] == 1).all()
        line = HemisphereInterpolator(spherical_to_cartesian(np.radians([0, 20, 40]), [0, 0, 0]))
        assert len(line.triangles) == 0
        idx, w = line.weights(spherical_to_cartesian(np.radians([10, 30, 60]), [0, 0, 0]))
        np.testing.assert_allclose(
            np.sum(w * np.radians([0, 20, 40])[idx], axis=1), np.radians([10, 30, 40]), atol=1e3 * F64
        )

    def test_to_dict_round_trip(self, dome):
        d = dome.to_dict()
        assert np.array_equal(np.asarray(d["triangles"]), dome.triangles)
        np.testing.assert_array_equal(np.asarray(d["points"]), dome.points)


class TestPairInterpolator:
    @pytest.mark.parametrize("name", ["ubo2003", "dome1", "dome2"])
    def test_measured_pairs_are_one_hot(self, name):
        s = linbtf.sampling.preset(name)
        rows, w = PairInterpolator(s).weights(s.light, s.view)
        np.testing.assert_allclose(w.max(axis=1), 1.0, atol=1e3 * F64)
        got = rows[np.arange(s.n), w.argmax(axis=1)]
        # Dome II measures some pairs twice (the zenith LED and camera on every turn): same pair, other row.
        np.testing.assert_allclose(s.light[got], s.light, atol=1e-12)
        np.testing.assert_allclose(s.view[got], s.view, atol=1e-12)

    def test_separable_functions_reproduced(self):
        # On a tensor sampling, f(light) + g(view) with f, g affine in the projections is reproduced.
        s = linbtf.sampling.ubo2003()
        pi = PairInterpolator(s)
        rng = np.random.default_rng(3)
        lq, vq = _random_directions(rng, 500, np.radians(70)), _random_directions(rng, 500, np.radians(70))
        rows, w = pi.weights(lq, vq)
        f = project(s.light) @ [1.0, 2.0] + project(s.view) @ [-0.5, 0.3]
        np.testing.assert_allclose(
            np.sum(w * f[rows], axis=1), project(lq) @ [1.0, 2.0] + project(vq) @ [-0.5, 0.3], atol=1e3 * F64
        )

    def test_single_view_sampling(self):
        lights = _random_directions(np.random.default_rng(4), 12, np.radians(60))
        s = Sampling.tensor(lights, [[0, 0, 1.0]])
        rows, w = PairInterpolator(s).weights(lights, [0, 0, 1.0])
        assert (rows[np.arange(12), w.argmax(axis=1)] == np.arange(12)).all()

    def test_nearest_matches_sampling_nearest(self):
        s = linbtf.sampling.ubo2003()
        rng = np.random.default_rng(5)
        lq, vq = _random_directions(rng, 20), _random_directions(rng, 20)
        got = PairInterpolator(s).nearest(lq, vq)
        assert [s.nearest(a, b) for a, b in zip(lq, vq)] == got.tolist()


class TestDecodeRgb:
    def test_full_model_equals_convert(self):
        rgb = np.random.default_rng(6).uniform(0.01, 2, (10, 3))
        for model in COLOR_MODELS:
            vals = convert(rgb, "rgb", model)
            np.testing.assert_allclose(decode_rgb(vals, model, COLOR_MODELS[model]), rgb, rtol=1e-12)

    def test_channel_order(self):
        rgb = np.array([[0.2, 0.5, 0.9]])
        vals = convert(rgb, "rgb", "ubo2014")[:, ::-1]
        np.testing.assert_allclose(decode_rgb(vals, "ubo2014", ("V/Y", "U/Y", "logY")), rgb, rtol=1e-12)

    def test_luminance_alone_is_grey(self):
        y = np.array([0.0, 0.3, 2.0])
        np.testing.assert_allclose(
            decode_rgb(np.log(y + EPS)[:, None], "ubo2014", ("logY",)), np.repeat(y[:, None], 3, axis=1), atol=1e-12
        )
        np.testing.assert_allclose(decode_rgb(y[:, None], "yuv", ("Y",)), np.repeat(y[:, None], 3, 1))

    def test_refuses(self):
        with pytest.raises(ColorError):
            decode_rgb(np.zeros((2, 1)), "ubo2014", ("U/Y",))
        with pytest.raises(ColorError):
            decode_rgb(np.zeros((2, 2)), "ubo2014", ("logY",))
        with pytest.raises(ColorError):
            decode_rgb(np.zeros((2, 3)), "lab", ("L", "a", "b"))


class TestEvaluate:
    def test_measured_pairs_equal_reconstruction(self, data):
        btf, model = data
        rec = model.reconstruct().to_color_model("rgb").data  # (3, n, m)
        s = btf.sampling
        tol = 50 * np.finfo(np.float32).eps * np.abs(rec).max()
        for row in (0, 40, 1234, 6000):
            t = texture(model, s.light[row], s.view[row])
            np.testing.assert_allclose(t.reshape(-1, 3), rec[:, row].T, atol=tol)
            e = evaluate(model, s.light[row], s.view[row], np.arange(btf.m))
            np.testing.assert_allclose(e, t.reshape(-1, 3), atol=1e-12 * np.abs(t).max())

    def test_btf_at_measured_pair_is_its_data(self, data):
        btf, _ = data
        s = btf.sampling
        t = texture(btf, s.light[77], s.view[77])
        np.testing.assert_allclose(t, btf.texture(77).astype(np.float64), rtol=1e-6)

    def test_between_pairs_is_the_weighted_mean_in_channel_space(self, data):
        btf, model = data
        l, v = np.array([0.31, 0.22, 0.92]), np.array([-0.12, 0.41, 0.9])
        rows, w = PairInterpolator(btf.sampling).weights(l, v)
        dense = model.reconstruct()  # in the fitted colour model (log Y and chroma)
        ref = decode_rgb(np.einsum("a,cam->mc", w, dense.data[:, rows]), dense.color_model, dense.channels)
        got = texture(model, l, v).reshape(-1, 3)
        np.testing.assert_allclose(got, ref, atol=50 * np.finfo(np.float32).eps * np.abs(ref).max())
        # Negative control: the nearest measured pair is a different image.
        assert np.abs(texture(model, l, v, method="nearest").reshape(-1, 3) - got).max() > 1e-3

    def test_rank(self, data):
        _, model = data
        l, v = np.array([0, 0, 1.0]), np.array([0.2, 0, 0.98])
        full = texture(model, l, v)
        np.testing.assert_allclose(texture(model, l, v, rank=12), full)
        cut = texture(model.truncate(3), l, v)
        np.testing.assert_allclose(texture(model, l, v, rank=3), cut, rtol=1e-6)
        with pytest.raises(ShapeError):
            texture(model, l, v, rank=13)
        with pytest.raises(ShapeError):
            texture(model, l, v, rank=0)

    def test_evaluate_rows_is_evaluate_from_weights(self, data):
        btf, model = data
        rng = np.random.default_rng(7)
        lq, vq = _random_directions(rng, 50), _random_directions(rng, 50)
        tx = rng.integers(0, btf.m, 50)
        rows, w = PairInterpolator(btf.sampling).weights(lq, vq)
        for src in (model, btf):
            np.testing.assert_array_equal(evaluate_rows(src, rows, w, tx, rank=None), evaluate(src, lq, vq, tx))
        with pytest.raises(ShapeError):
            evaluate_rows(model, rows[:, :3], w, tx)

    def test_bad_texels(self, data):
        _, model = data
        with pytest.raises(ShapeError):
            evaluate(model, [0, 0, 1.0], [0, 0, 1.0], [64])
        with pytest.raises(ShapeError):
            evaluate(model, [0, 0, 1.0], [0, 0, 1.0], [0.5])


def test_mean_luminance_refuses_what_is_neither_a_model_nor_a_btf():
    from linbtf.errors import ArgumentError
    from linbtf.render.importance import mean_luminance

    with pytest.raises(ArgumentError, match="LinearModel or a Btf"):
        mean_luminance(np.zeros((4, 3)))
