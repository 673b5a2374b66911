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


def test_one_protocol_for_btf_btf_file_and_store(tmp_path, coded):
    """Btf, the .btf file handle and the Zarr store answer n, m, C, height, width and channel_index alike
    (BtfLike), each from the one implementation."""
    from linbtf import io
    from linbtf.btf import BtfLike
    from linbtf.io.store import BtfStore, open_store, write_store
    from linbtf.io.ubo import UboFile
    from linbtf.model import fit

    model = fit(coded, 2, color_model="rgb", method="exact")
    path = io.write(tmp_path / "c.btf", model, dtype="single")
    handle = io.open_btf(path)
    zpath = write_store(tmp_path / "c.zarr", coded)
    lazy = open_store(zpath)
    for cls in (Btf, UboFile, BtfStore):  # no holder writes its own copy of the protocol
        for name in ("n", "m", "C", "height", "width", "channel_index"):
            assert name not in vars(cls), f"{cls.__name__} defines its own {name}"
    for obj in (coded, handle, lazy):
        assert isinstance(obj, BtfLike)
        # Independent reference: the fixture's own numbers (361 pairs of small_sampling, 3 x 4 texels, RGB).
        assert (obj.n, obj.m, obj.C, obj.height, obj.width) == (361, 12, 3, 3, 4)
        assert [obj.channel_index(c) for c in ("R", "G", "B", 0, 2)] == [0, 1, 2, 0, 2]
        with pytest.raises(ShapeError, match="no channel 'Q'"):
            obj.channel_index("Q")
        with pytest.raises(ShapeError, match="out of range"):
            obj.channel_index(3)
        with pytest.raises(ShapeError, match="no channel True"):  # a bool is not a position
            obj.channel_index(True)
    with pytest.raises(ShapeError, match=str(path)):  # the file's errors name the file
        handle.channel_index("Q")
    with pytest.raises(ShapeError, match=str(zpath)):  # and the store's the store
        lazy.channel_index("Q")


def test_non_finite_values_in_a_store_are_a_non_finite_error(tmp_path, coded):
    """NaN/Inf written into a store's values (a damaged or hand-edited store) read as NonFiniteError, naming
    the store and the entry; a streamed write of a NaN block is refused with the same type."""
    import zarr

    from linbtf.errors import FormatError
    from linbtf.io.store import create_btf_store, open_store, read_store, write_store
    from linbtf.scale import outofcore

    for bad in (np.nan, np.inf):
        p = write_store(tmp_path / f"{bad}.zarr", coded)
        arr = zarr.open_group(str(p), mode="r+")["data"]
        arr[1, 7, 5] = bad
        with pytest.raises(NonFiniteError, match=rf"{p}.*channel 'G', row 7, column 5") as info:
            read_store(p)
        assert not isinstance(info.value, (ShapeError, FormatError))
        # the lazy paths too: the whole BTF from the handle, and an out-of-core fit of the channel
        with pytest.raises(NonFiniteError):
            open_store(p).to_btf()
        with pytest.raises(NonFiniteError, match="NaN or Inf"), np.errstate(invalid="ignore"):
            outofcore.svd(p, 2, channel="G", memory="64M", progress=False)  # found in a block's products
    # Negative control: the untouched store reads back bit for bit.
    clean = write_store(tmp_path / "clean.zarr", coded)
    np.testing.assert_array_equal(read_store(clean).data, coded.data)
    with create_btf_store(tmp_path / "s.zarr", coded.sampling, coded.shape, channels=coded.channels) as w:
        block = coded.data.copy()
        block[0, 0, 0] = np.inf
        with pytest.raises(NonFiniteError, match="column 0"):
            w.write_columns(0, block)
        w.write_columns(0, coded.data)


def test_options_are_keywords(small_sampling):
    data = np.zeros((3, 361, 4))
    with pytest.raises(TypeError, match="positional"):
        Btf(data, small_sampling, (2, 2), ("a", "b", "c"), "custom")
    b = Btf(data, small_sampling, (2, 2), channels=("a", "b", "c"), color_model="custom")
    assert b.channels == ("a", "b", "c")


def test_write_dfmf_needs_a_model(tmp_path, coded):
    from linbtf.errors import ArgumentError, DtypeError
    from linbtf.io import write_dfmf
    from linbtf.model import fit

    with pytest.raises(ArgumentError, match="needs a LinearModel, got Btf"):
        write_dfmf(tmp_path / "x.btf", coded)
    with pytest.raises(DtypeError, match="'half' or 'single'"):
        write_dfmf(tmp_path / "x.btf", fit(coded, 1, color_model="rgb", method="exact"), dtype="double")
    assert not (tmp_path / "x.btf").exists()  # nothing written for a refused call


def test_in_color_model_is_the_one_conversion_rule(coded):
    """Btf.in_color_model converts as color.convert does, and leaves custom channels alone; fit, the model's
    measures and Basis all pick the channel space through it (no copy of the rule in model.py)."""
    import linbtf.model
    from linbtf.model import fit

    yuv = coded.in_color_model("yuv")
    np.testing.assert_array_equal(yuv.data, color.convert(coded.data, "rgb", "yuv", axis=0).astype(np.float32))
    assert yuv.color_model == "yuv" and coded.in_color_model("rgb") is coded
    custom = coded.select_channels(["G"])
    assert custom.in_color_model("ubo2014") is custom and coded.in_color_model("custom") is coded
    assert not hasattr(linbtf.model, "_in_color_model")
    # fit converts through it: a fit in yuv equals a fit of the converted BTF (exact SVD, deterministic)
    a = fit(coded, 2, color_model="yuv", method="exact")
    b = fit(yuv, 2, color_model="yuv", method="exact")
    for ch in ("Y", "U", "V"):
        np.testing.assert_array_equal(a[ch].S, b[ch].S)
    # negative control: a fit in another colour model is a different model
    c = fit(coded, 2, color_model="rgb", method="exact")
    assert c.channel_names == ("R", "G", "B") and not np.allclose(c["R"].S, a["Y"].S)
    # the measures convert the reference the same way
    assert a.relative_error(coded) == a.relative_error(yuv)
    with pytest.raises(ColorError, match="custom"):
        custom.to_color_model("yuv")  # the rule is not to_color_model's (which refuses custom channels)


def test_crop_keeps_the_columns_place_in_the_source_image(small_sampling):
    """A crop of a whole image is an image of its own; a crop of masked columns keeps their pixels."""
    from linbtf.workflows.layout import image_layout

    data = np.random.default_rng(0).random((3, small_sampling.n, 12), dtype=np.float32)
    whole = Btf(data, small_sampling, (3, 4), meta={"pixels": list(range(12)), "image_shape": [3, 4]})
    cut = whole.crop(1, 1, 2, 2)
    assert image_layout(cut) == ((2, 2), None) and "pixels" not in cut.meta
    masked = Btf(data, small_sampling, (1, 12), meta={"pixels": list(range(20, 32)), "image_shape": [8, 5]})
    part = masked.crop(3, 0, 4, 1)
    shape, pixels = image_layout(part)
    assert shape == (8, 5) and pixels.tolist() == [23, 24, 25, 26]
    np.testing.assert_array_equal(part.data, data[:, :, 3:7])
    # Control: the stale metadata of before (the source's pixels on a smaller crop) is refused by the layout.
    with pytest.raises(ShapeError, match="does not map"):
        image_layout(Btf(data[:, :, :4], small_sampling, (2, 2), meta=dict(whole.meta)))
