import numpy as np

from linbtf import Btf
from linbtf.report import render_sphere
from linbtf.report.figures import abrdf_image
from linbtf.sampling import Sampling


def test_abrdf_image_grid(small_sampling):
    img = abrdf_image(np.arange(small_sampling.n), small_sampling)
    assert img.shape == (19, 19) and img[2, 5] == 5 + 19 * 2


def test_abrdf_image_list():
    s = Sampling.from_angles(np.full(5, 0.3), np.arange(5.0), np.zeros(5), np.zeros(5))
    img = abrdf_image(np.arange(5), s)
    assert img.shape == (2, 3) and np.isnan(img[-1, -1])


def test_sphere_of_constant_btf(small_sampling):
    btf = Btf(np.full((3, small_sampling.n, 4), 0.25), small_sampling, (2, 2))
    img = render_sphere(btf, light=(0, 0, 1), size=32)
    inside = np.hypot(*np.meshgrid(np.linspace(-1, 1, 32), np.linspace(-1, 1, 32))) < 0.9
    np.testing.assert_allclose(img[inside], 0.25, rtol=1e-6)
    assert img[0, 0].sum() == 0  # outside the sphere


def test_sphere_shows_lookup_by_light(small_sampling):
    # value = cos(theta_l) of the sampled light: the rendered sphere must darken towards the terminator
    data = np.repeat(small_sampling.light[:, 2][None, :, None], 3, axis=0).repeat(4, axis=2)
    img = render_sphere(Btf(data, small_sampling, (2, 2)), light=(0, 0, 1), size=64)[..., 0]
    assert img[32, 32] > 0.9 and img[32, 60] < img[32, 32]
