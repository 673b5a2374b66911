import numpy as np
import pytest

from linbtf import Btf
from linbtf import color
from linbtf.errors import ColorError, DtypeError, NonFiniteError, SamplingError, ShapeError


@pytest.fixture
def coded(small_sampling):
    """A BTF whose value encodes (channel, row, x, y): 1e5 c + 100 row + 10 y + x."""
    h, w = 3, 4
    n = small_sampling.n
    c, r, y, x = np.meshgrid(np.arange(3), np.arange(n), np.arange(h), np.arange(w), indexing="ij")
    data = (1e5 * c + 100 * r + 10 * y + x).reshape(3, n, h * w)
    return Btf(data, small_sampling, (h, w), name="coded")


class TestLayout:
    def test_dtype_float32(self, coded):
        assert coded.data.dtype == np.float32 and coded.data.shape == (3, 361, 12)

    def test_texture_is_row_with_x_fastest(self, coded):
        t = coded.texture(5)
        assert t.shape == (3, 4, 3)
        assert t[2, 1, 0] == 100 * 5 + 10 * 2 + 1
        assert t[2, 1, 2] == 2e5 + 100 * 5 + 10 * 2 + 1

    def test_abrdf_is_column(self, coded):
        a = coded.abrdf(3, 1)
        assert a.shape == (361, 3)
        np.testing.assert_array_equal(a[:, 0], 100 * np.arange(361) + 10 + 3)
        np.testing.assert_array_equal(a[:, 1], coded.data[1, :, 3 + 4 * 1])

    def test_crop(self, coded):
        c = coded.crop(1, 1, 2, 2)
        assert c.shape == (2, 2) and c.m == 4
        np.testing.assert_array_equal(c.texture(7), coded.texture(7)[1:3, 1:3])

    def test_subset(self, coded):
        s = coded.subset([3, 1])
        np.testing.assert_array_equal(s.data, coded.data[:, [3, 1]])
        np.testing.assert_array_equal(s.sampling.light, coded.sampling.light[[3, 1]])

    def test_matrix_by_name(self, coded):
        np.testing.assert_array_equal(coded.matrix("G"), coded.data[1])
        assert np.shares_memory(coded.matrix(0), coded.data)

    def test_select_channels(self, coded):
        g = coded.select_channels(["G"])
        assert g.channels == ("G",) and g.color_model == "custom"


class TestColorModel:
    def test_round_trip(self, wood_small):
        back = wood_small.to_color_model("ubo2014").to_color_model("rgb")
        scale = wood_small.data.max()
        np.testing.assert_allclose(back.data, wood_small.data, atol=64 * np.finfo(np.float32).eps * scale)

    def test_channels_follow_model(self, wood_small):
        assert wood_small.to_color_model("ubo2014").channels == ("logY", "U/Y", "V/Y")

    def test_negative_rgb_refused(self, small_sampling):
        b = Btf(-np.ones((3, small_sampling.n, 4)), small_sampling, (2, 2))
        with pytest.raises(ColorError, match="negative"):
            b.to_color_model("ubo2014")


class TestValidation:
    def test_wrong_rows(self, small_sampling):
        with pytest.raises(ShapeError, match="361 angle pairs"):
            Btf(np.zeros((3, 360, 4)), small_sampling, (2, 2))

    def test_wrong_columns(self, small_sampling):
        with pytest.raises(ShapeError, match="3 x 2 has 6 texels"):
            Btf(np.zeros((3, 361, 4)), small_sampling, (3, 2))

    def test_channel_names(self, small_sampling):
        with pytest.raises(ShapeError, match="channel names"):
            Btf(np.zeros((2, 361, 4)), small_sampling, (2, 2))
        with pytest.raises(ShapeError, match="do not match colour model"):
            Btf(np.zeros((3, 361, 4)), small_sampling, (2, 2), channels=("a", "b", "c"))
        Btf(np.zeros((2, 361, 4)), small_sampling, (2, 2), channels=("a", "b"), color_model="custom")

    def test_nan_names_location(self, small_sampling):
        data = np.zeros((3, 361, 4))
        data[1, 17, 2] = np.nan
        with pytest.raises(NonFiniteError, match="channel 'G', row 17, column 2"):
            Btf(data, small_sampling, (2, 2), name="x")
        data[1, 17, 2] = np.inf
        with pytest.raises(NonFiniteError, match="channel 'G', row 17, column 2"):
            Btf(data, small_sampling, (2, 2), name="x")
        data[1, 17, 2] = np.finfo(np.float32).max  # negative control: the largest finite float32 is data
        assert Btf(data, small_sampling, (2, 2)).data[1, 17, 2] == np.finfo(np.float32).max

    def test_non_numeric_data(self, small_sampling):
        with pytest.raises(DtypeError, match="numeric"):
            Btf(np.full((3, 361, 4), "a"), small_sampling, (2, 2))
        with pytest.raises(ValueError):  # still a ValueError, as the ShapeError it was
            Btf(np.zeros((3, 361, 4), dtype=object), small_sampling, (2, 2))

    def test_bad_accessors(self, coded):
        with pytest.raises(ShapeError):
            coded.abrdf(4, 0)
        with pytest.raises(ShapeError):
            coded.crop(3, 0, 2, 1)
        with pytest.raises(ShapeError, match="no channel"):
            coded.matrix("Q")
        with pytest.raises(SamplingError, match=r"out of range \[0, 361\): 361\.\.361"):
            coded.texture(361)
        with pytest.raises(SamplingError, match="out of range"):
            coded.texture(-1)
        # Negative control: the last row is in range, and its texture is what the fixture encoded there.
        y, x, c = np.meshgrid(np.arange(3), np.arange(4), np.arange(3), indexing="ij")
        np.testing.assert_array_equal(coded.texture(360), 1e5 * c + 100 * 360 + 10 * y + x)

    def test_unknown_color_model(self, small_sampling):
        with pytest.raises(ColorError, match="unknown colour model 'lab'") as from_btf:
            Btf(np.zeros((3, 361, 4)), small_sampling, (2, 2), color_model="lab")
        with pytest.raises(ColorError, match="unknown colour model 'lab'") as from_convert:
            color.convert(np.zeros((4, 3)), "rgb", "lab")
        assert type(from_btf.value) is type(from_convert.value)
