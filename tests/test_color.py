import numpy as np
import pytest

from linbtf import color
from linbtf.errors import ColorError

F32 = np.finfo(np.float32).eps


class TestMatrices:
    def test_inverse_is_exact(self):
        np.testing.assert_allclose(color.RGB_TO_YUV @ color.YUV_TO_RGB, np.eye(3), atol=1e-15)

    def test_close_to_analogue_yuv(self):
        # Independent reference: the usual analogue YUV (BT.601 luma, U = 0.492 (B - Y), V = 0.877 (R - Y)).
        ref_y = [0.299, 0.587, 0.114]
        np.testing.assert_allclose(color.RGB_TO_YUV[0], ref_y, atol=2e-4)
        rgb = np.array([0.2, 0.5, 0.9])
        y = np.dot(ref_y, rgb)
        np.testing.assert_allclose(color.rgb_to_yuv(rgb), [y, 0.492 * (rgb[2] - y), 0.877 * (rgb[0] - y)], atol=2e-3)


class TestRgbToYuv:
    def test_grey_has_no_chroma(self):
        np.testing.assert_allclose(color.rgb_to_yuv([0.3, 0.3, 0.3]), [0.3, 0, 0], atol=1e-15)

    @pytest.mark.parametrize("dtype", [np.float32, np.float64])
    def test_round_trip(self, rng, dtype):
        rgb = rng.uniform(0, 50, (40, 3)).astype(dtype)
        back = color.yuv_to_rgb(color.rgb_to_yuv(rgb))
        assert back.dtype == dtype
        tol = 8 * np.finfo(dtype).eps * 50
        np.testing.assert_allclose(back, rgb, atol=tol)

    def test_nd_input_axis(self, rng):
        rgb = rng.uniform(0, 1, (3, 5, 7))
        a = color.rgb_to_yuv(rgb, axis=0)
        b = np.moveaxis(color.rgb_to_yuv(np.moveaxis(rgb, 0, -1)), -1, 0)
        np.testing.assert_allclose(a, b, rtol=1e-14)

    @pytest.mark.parametrize(
        "bad, msg",
        [
            ([-0.1, 0.2, 0.3], "negative"),
            ([np.nan, 0, 0], "non-finite"),
            ([np.inf, 0, 0], "non-finite"),
            ([1.0, 2.0], "length 3"),
        ],
    )
    def test_bad_input(self, bad, msg):
        with pytest.raises(ColorError, match=msg):
            color.rgb_to_yuv(bad)

    def test_yuv_accepts_negative_chroma_but_not_nan(self):
        color.yuv_to_rgb([0.5, -0.2, 0.1])
        with pytest.raises(ColorError, match="non-finite"):
            color.yuv_to_rgb([0.5, np.nan, 0.1])


class TestLogYuv:
    def test_reference_values(self):
        c = color.rgb_to_logyuv([0.0, 0.0, 0.0])
        np.testing.assert_allclose(c, [np.log(color.EPS), 0, 0], atol=1e-12)
        g = color.rgb_to_logyuv([2.0, 2.0, 2.0])
        np.testing.assert_allclose(g, [np.log(2 + color.EPS), 0, 0], atol=1e-12)
        rgb = np.array([0.2, 0.5, 0.9])
        y, u, v = color.rgb_to_yuv(rgb)
        np.testing.assert_allclose(
            color.rgb_to_logyuv(rgb), [np.log(y + 1e-5), u / (y + 1e-5), v / (y + 1e-5)], rtol=1e-12
        )

    def test_round_trip_float32_hdr(self, rng):
        rgb = (rng.uniform(0, 1, (1000, 3)) ** 3 * 1000).astype(np.float32)
        back = color.logyuv_to_rgb(color.rgb_to_logyuv(rgb))
        assert back.dtype == np.float32
        # log-encoded: relative error of float32 storage times the dynamic range of exp
        scale = np.maximum(rgb.max(axis=1, keepdims=True), 1e-3)
        assert np.max(np.abs(back - rgb) / scale) < 64 * F32

    def test_no_clamping_of_hdr(self):
        rgb = np.array([[40.0, 35.0, 30.0]], dtype=np.float32)
        np.testing.assert_allclose(color.logyuv_to_rgb(color.rgb_to_logyuv(rgb)), rgb, rtol=1e-5)

    def test_bad_input(self):
        with pytest.raises(ColorError, match="negative"):
            color.rgb_to_logyuv([[0.1, -1.0, 0.2]])
        with pytest.raises(ColorError, match="non-finite"):
            color.logyuv_to_rgb([[np.inf, 0, 0]])


class TestConvert:
    @pytest.mark.parametrize("a", ["rgb", "yuv", "ubo2014"])
    @pytest.mark.parametrize("b", ["rgb", "yuv", "ubo2014"])
    def test_round_trip_all_pairs(self, rng, a, b):
        rgb = rng.uniform(0.01, 2, (3, 50))
        x = color.convert(rgb, "rgb", a, axis=0)
        y = color.convert(color.convert(x, a, b, axis=0), b, "rgb", axis=0)
        np.testing.assert_allclose(y, rgb, rtol=1e-9, atol=1e-12)

    def test_unknown_model(self):
        with pytest.raises(ColorError, match="unknown colour model"):
            color.convert([1, 1, 1], "rgb", "lab")

    def test_large_negative_from_decode_is_not_repaired(self):
        with pytest.raises(ColorError, match="negative"):
            color.convert([0.1, -0.5, 0.0], "yuv", "ubo2014")


def test_tonemap_against_the_srgb_standard(rng):
    # IEC 61966-2-1 values: linear 0.0031308 -> 0.04045 (the knee), 0.18 (mid grey) -> 0.46136, 0.5 -> 0.73536.
    known = {0.0: 0.0, 0.0031308: 0.040449936, 0.18: 0.461356129, 0.5: 0.735356983, 1.0: 1.0}
    lin = np.array(list(known))
    np.testing.assert_allclose(color.tonemap(lin, exposure=1.0), list(known.values()), atol=1e-7)
    # The exposure scales before encoding: 0.25 at exposure 2 is linear 0.5.
    assert color.tonemap(np.array([0.25]), exposure=2.0)[0] == pytest.approx(0.735356983, abs=1e-7)
    # By default the 99.5th percentile maps to 1: a constant image is white, a ramp's top 0.5 % clips.
    np.testing.assert_allclose(color.tonemap(np.full((4, 4, 3), 37.0)), 1.0, rtol=0, atol=1e-12)
    ramp = np.linspace(0, 1, 2001)
    out = color.tonemap(ramp)
    top = out[ramp > np.percentile(ramp, 99.5)]
    assert top.size == 10 and np.all(top == top[0]) and top[0] == pytest.approx(1.0, abs=1e-12)  # clipped
    assert out[ramp < 0.99].max() < 0.999
    np.testing.assert_allclose(out[1000], color.tonemap(np.array([0.5 / 0.995]), exposure=1.0)[0], rtol=1e-12)
    # HDR input: monotone, within [0, 1], and not constant (all zeros would satisfy the range alone).
    hdr = np.sort(rng.uniform(0, 100, 1000))
    out = color.tonemap(hdr)
    assert 0 <= out.min() and out.max() <= 1 and np.all(np.diff(out) >= 0) and out.std() > 0.1
    # Negative control: black stays black (no exposure from a zero percentile), not white.
    assert np.all(color.tonemap(np.zeros((2, 2, 3))) == 0.0)
    # And the inverse transfer function undoes the encoding on [0, 1].
    np.testing.assert_allclose(color.srgb_decode(color.tonemap(lin, exposure=1.0)), lin, atol=1e-12)


class TestChunks:
    """The transforms run over cache-sized chunks of columns; the result is the whole-array formula's."""

    N = 3 * color._CHUNK + 123  # several chunks and a short last one

    @pytest.mark.parametrize("dtype", [np.float32, np.float64])
    def test_chunked_equals_the_formula(self, rng, dtype):
        rgb = (rng.uniform(0, 1, (3, self.N)) ** 3 * 100).astype(dtype)
        rgb[:, 5] = 0  # black: the eps offset
        x = rgb.astype(np.float64)
        yuv = color.RGB_TO_YUV @ x
        y = np.maximum(yuv[0], 0) + color.EPS
        ref = np.stack([np.log(y), yuv[1] / y, yuv[2] / y])
        got = color.rgb_to_logyuv(rgb, axis=0)
        assert got.dtype == dtype
        # The same float64 arithmetic per element (a 3-term product may round differently in the BLAS:
        # a few eps64), then one rounding to dtype (which that may move by one unit of dtype).
        tol = max(4 * np.finfo(np.float64).eps, float(np.finfo(dtype).eps))
        np.testing.assert_allclose(got, ref.astype(dtype), rtol=tol, atol=0)
        back = np.exp(got.astype(np.float64)[0])
        ref_rgb = color.YUV_TO_RGB @ np.stack([back - color.EPS, got[1] * back, got[2] * back])
        np.testing.assert_allclose(
            color.logyuv_to_rgb(got, axis=0), ref_rgb.astype(dtype), rtol=tol, atol=tol * float(np.abs(ref_rgb).max())
        )

    def test_colour_last_and_first_agree(self, rng):
        rgb = rng.uniform(0, 2, (self.N // 7, 7, 3))
        last = color.rgb_to_yuv(rgb)
        first = color.rgb_to_yuv(np.ascontiguousarray(np.moveaxis(rgb, -1, 0)), axis=0)
        np.testing.assert_array_equal(np.moveaxis(first, 0, -1), last)

    def test_errors_count_the_whole_input(self, rng):
        rgb = rng.uniform(0, 1, (3, self.N))
        rgb[1, 2] = -0.5
        rgb[0, self.N - 3] = np.nan  # in the last chunk; the count of non-finite values comes first
        with pytest.raises(ColorError, match="1 non-finite"):
            color.rgb_to_logyuv(rgb, axis=0)
        rgb[0, self.N - 3] = 0.1
        rgb[2, 2 * color._CHUNK + 1] = -2.0
        with pytest.raises(ColorError, match=r"2 negative value\(s\), min -2"):
            color.rgb_to_yuv(rgb, axis=0)
        color.yuv_to_rgb(rgb, axis=0)  # negative chroma is not an error of the decoder
