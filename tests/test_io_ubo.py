"""UBO2014 .btf: the reader against hand-built bytes (tests/ubo_bytes.py), the writer against the reader
and the spec, every colour model, laziness, and every bad input the format note lists."""

import json
import struct
import tracemalloc

import numpy as np
import pytest

import linbtf
from linbtf import color, io
from linbtf.errors import FormatError, LinbtfError, NonFiniteError
from linbtf.io import ubo
from linbtf.sampling import Sampling, spherical_to_cartesian

import ubo_bytes as ub

F32 = np.finfo(np.float32).eps
F16 = np.finfo(np.float16).eps
LIGHTS = [(0.0, 0.0), (0.5, 0.25), (1.0, -2.0)]  # (theta, phi), radians, exact in float32
VIEWS = [(0.0, 0.0), (0.75, 1.5)]
W, H = 3, 2
R, Q = len(LIGHTS) * len(VIEWS), W * H


def _factors(rng, k, scale=1.0):
    return rng.normal(size=(R, k)) * scale, rng.normal(size=(Q, k)) * scale, np.arange(k, 0, -1.0)


def _write(tmp_path, raw, name="x.btf"):
    p = tmp_path / name
    p.write_bytes(raw)
    return p


def _expected_sampling():
    lt = np.array(LIGHTS, dtype=np.float32).astype(float)
    vt = np.array(VIEWS, dtype=np.float32).astype(float)
    return Sampling.tensor(spherical_to_cartesian(lt[:, 0], lt[:, 1]), spherical_to_cartesian(vt[:, 0], vt[:, 1]))


# -- reading hand-built files -----------------------------------------------------------------------


@pytest.mark.parametrize("scalar", [2, 4, 8])
def test_dfmf_hand_built(tmp_path, rng, scalar):
    chans = [_factors(rng, k) for k in (2, 3, 1)]
    p = _write(tmp_path, ub.dfmf(chans, LIGHTS, VIEWS, W, H, scalar=scalar))
    f = io.open_btf(p)
    assert f.kind == "dfmf" and f.signature == "!DFMF08FCR" and f.shape == (H, W)
    assert f.sampling.grid == (3, 2) and f.ranks == {"R": 2, "G": 3, "B": 1}
    exp = _expected_sampling()
    np.testing.assert_allclose(f.sampling.light, exp.light, atol=1e-15)
    np.testing.assert_allclose(f.sampling.view, exp.view, atol=1e-15)
    assert f.meta["ppmm"] == 10.0 and f.meta["measurement_setup"] == "hand-built"
    dt = ub.SCALAR[scalar]
    btf = f.to_btf()
    assert btf.color_model == "rgb"
    for c, (U, SxV, S) in enumerate(chans):
        Uq, Vq = U.astype(dt).astype(np.float64), SxV.astype(dt).astype(np.float64)
        Ur, Sr, Vr = f.factors(c)
        np.testing.assert_array_equal(Ur, Uq.astype(np.float32))
        np.testing.assert_array_equal(Sr, S.astype(dt).astype(np.float32))
        ref = Uq @ Vq.T  # the channel's matrix, row = light + nL * view, column = x + W * y
        tol = 4 * F32 * np.abs(Uq).max() * np.abs(Vq).max() * U.shape[1]
        np.testing.assert_allclose(btf.data[c], ref, atol=tol)
        # One texture, one ABRDF, a crop, the blocks: the same numbers.
        np.testing.assert_allclose(f.texture(4)[:, :, c], ref[4].reshape(H, W), atol=tol)
        np.testing.assert_allclose(f.abrdf(2, 1)[:, c], ref[:, 2 + W * 1], atol=tol)
        crop = f.crop(1, 0, 2, 2)
        np.testing.assert_allclose(crop.data[c], ref.reshape(R, H, W)[:, 0:2, 1:3].reshape(R, 4), atol=tol)
    blocks = list(f.blocks(columns=4))
    assert [(a, b) for a, b, _ in blocks] == [(0, 4), (4, 6)]
    np.testing.assert_array_equal(np.concatenate([d for _, _, d in blocks], axis=2), btf.data)


@pytest.mark.parametrize("version", [1, 2, 3])
def test_older_meta_versions_are_rgb(tmp_path, rng, version):
    chans = [_factors(rng, 2) for _ in range(3)]
    raw = ub.dfmf(chans, LIGHTS, VIEWS, W, H, version=version, xml=b"<a/>")
    f = io.open_btf(_write(tmp_path, raw))
    assert f.channel_names == ("R", "G", "B") and f.meta["version"] == version
    assert f.meta["xml"] == ("<a/>" if version > 2 else "")


def test_rotations_block(tmp_path, rng):
    rots = [np.eye(3), np.arange(9.0).reshape(3, 3)]
    p = _write(tmp_path, ub.dfmf([_factors(rng, 1)] * 3, LIGHTS, VIEWS, W, H, rotations=rots))
    np.testing.assert_array_equal(io.open_btf(p).rotations, np.stack(rots))


def test_fmf12_with_height_map_and_drr(tmp_path, rng):
    C, k = 3, 2
    U, SxV, S = rng.normal(size=(C * R, k)) * 0.3, rng.normal(size=(Q, k)) * 0.3, np.array([2.0, 1.0])
    hm = np.arange(6.0).reshape(2, 3) / 4
    p = _write(tmp_path, ub.fmf(U, SxV, S, LIGHTS, VIEWS, W, H, height_map=hm, drr=1))
    f = io.open_btf(p)
    assert f.kind == "fmf" and f.fmf["header_version"] == 2 and f.fmf["dynamic_range_reduced"]
    np.testing.assert_array_equal(f.fmf["height_map"], hm.astype(np.float32))
    big = U.astype("<f4").astype(float) @ SxV.astype("<f4").astype(float).T  # rows c + C * pair
    btf = f.to_btf()
    for c in range(C):
        ref = np.exp(big[c::C]) - color.EPS
        np.testing.assert_allclose(btf.data[c], ref, rtol=8 * F32, atol=8 * F32)
    with pytest.raises(FormatError, match="dynamic range reduced"):
        f.to_model()


@pytest.mark.parametrize("sig", [b"!FMF06FCR", b"!FMF06FC"])
def test_older_fmf_headers(tmp_path, rng, sig):
    U, SxV, S = rng.normal(size=(3 * R, 2)), rng.normal(size=(Q, 2)), np.array([2.0, 1.0])
    f = io.open_btf(_write(tmp_path, ub.fmf(U, SxV, S, LIGHTS, VIEWS, W, H, signature=sig)))
    assert f.signature == sig.decode() and f.fmf["header_version"] == 0 and f.rotations.shape == (0, 3, 3)
    ref = U.astype("<f4").astype(float) @ SxV.astype("<f4").astype(float).T
    np.testing.assert_allclose(f.to_btf().data[1], ref[1::3], atol=16 * F32)
    m = f.to_model()  # no dynamic-range reduction: the factors are a linear model
    np.testing.assert_allclose(m.reconstruct().data[2], ref[2::3], atol=64 * F32)


# -- colour models -------------------------------------------------------------------------------


def _encode(rgb, model_id, T=None, mean=None):
    """Independent encoders (the inverses of section 7's decoders), on (3, N) linear RGB."""
    eps = color.EPS
    Minv = np.linalg.inv(np.array([[1, 0, 1.13983], [1, -0.39465, -0.5806], [1, 2.03211, 0]]))
    yuv = Minv @ rgb
    if model_id == 0:
        return rgb
    if model_id == 1:
        return yuv
    if model_id == 3:
        return T @ (rgb - mean[:, None])
    if model_id == 4:
        return np.linalg.inv(np.array([[1, 1, -1], [1, 0, 1], [1, -1, -1.0]])) @ rgb
    if model_id == 9:
        return np.stack([np.log(yuv[0] + eps), yuv[1], yuv[2]])
    if model_id == 10:
        uv = np.sign(yuv[1:]) * (np.log(np.abs(yuv[1:])) - np.log(eps))
        return np.concatenate([np.log(yuv[:1] + eps), uv])
    if model_id == 11:
        return np.stack([np.log(yuv[0] + eps), yuv[1] / (yuv[0] + eps), yuv[2] / (yuv[0] + eps)])
    if model_id == 12:
        return np.log(rgb + eps)
    raise AssertionError(model_id)


@pytest.mark.parametrize("model_id", [0, 1, 3, 4, 9, 10, 11, 12])
def test_every_color_model_decodes_to_rgb(tmp_path, rng, model_id):
    # HDR data: values well above 1 must come back unclamped.
    rgb = rng.uniform(0.05, 1.0, size=(3, R * Q)) * np.array([[1.0], [1.5], [0.7]])
    rgb[:, 0] = [40.0, 25.0, 60.0]
    T = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    mean = np.array([0.3, 0.2, 0.1])
    c = _encode(rgb, model_id, T, mean).reshape(3, R, Q)
    # Exact factors: U = identity (R x R), SxV = the channel matrix transposed, in double precision.
    chans = [(np.eye(R), c[i].T, np.ones(R)) for i in range(3)]
    p = _write(
        tmp_path,
        ub.dfmf(
            chans,
            LIGHTS,
            VIEWS,
            W,
            H,
            color_model=model_id,
            mean=mean.astype(np.float32),
            matrix=T.astype(np.float32),
            scalar=8,
        ),
    )
    f = io.open_btf(p)
    out = f.to_btf(color="rgb").data.reshape(3, -1)
    # PCA uses the header's float32 matrix and mean; the rest are exact up to float32 output.
    tol = 1e-6 if model_id == 3 else 0
    np.testing.assert_allclose(out, rgb, rtol=8 * F32 + tol, atol=8 * F32 + tol)
    assert out.max() > 50  # the HDR highlight survives
    native = f.to_btf()
    assert native.color_model == {0: "rgb", 1: "yuv", 11: "ubo2014"}.get(model_id, "rgb")
    # Negative control: decoding with another model's formula does not give the data back.
    wrong = color.decode_ubo_rgb(c.reshape(3, -1), 12 if model_id != 12 else 0, mean=mean, matrix=T)
    assert np.abs(wrong - rgb).max() > 1e-2


def test_unknown_color_model(tmp_path, rng):
    p = _write(tmp_path, ub.dfmf([_factors(rng, 1)] * 3, LIGHTS, VIEWS, W, H, color_model=7))
    with pytest.raises(FormatError, match=r"x\.btf: DFMF: unknown colour model 7"):
        io.open_btf(p)


# -- writing -------------------------------------------------------------------------------------


def _small_model():
    s = Sampling.tensor(
        spherical_to_cartesian([0.0, 0.5, 1.0], [0.0, 0.25, -2.0]),
        spherical_to_cartesian([0.0, 0.75], [0.0, 1.5]),
        name="t",
    )
    U = np.arange(R * 2, dtype=np.float32).reshape(R, 2) / 8
    V = np.arange(Q * 2, dtype=np.float32).reshape(Q, 2) / 16
    chans = {
        ch: linbtf.model.ChannelModel(U + i, np.array([2.0, 0.5]), V - i) for i, ch in enumerate(("logY", "U/Y", "V/Y"))
    }
    return linbtf.LinearModel(chans, s, (H, W), color_model="ubo2014", name="t")


@pytest.mark.parametrize("dtype,scalar", [("single", 4), ("half", 2)])
@pytest.mark.parametrize("cosine", [None, False])
def test_writer_bytes_match_the_spec(tmp_path, dtype, scalar, cosine):
    """Byte for byte against the format note; the cosine flag is what the model's data is: 1 where nothing
    is recorded (measured radiance contains it), 0 where meta says the data excludes it."""
    m = _small_model()
    if cosine is not None:
        m.meta["cosine_in_data"] = cosine
    p = io.write_dfmf(tmp_path / "w.btf", m, dtype=dtype)
    from xml.sax.saxutils import quoteattr

    # linbtf's own fields (the XML field is free text in the format): sampling name and metadata travel too.
    xml = (
        f'<linbtf version="{linbtf.__version__}" name="t" color_model="ubo2014" '
        f'channels="logY,U/Y,V/Y" sampling={quoteattr(m.sampling.name)} '
        f"meta={quoteattr(json.dumps(m.meta))}/>"
    ).encode()
    chans = [(cm.U, cm.V * cm.S, cm.S) for cm in m.channels.values()]
    M = np.array([[1, 0, 1.13983], [1, -0.39465, -0.5806], [1, 2.03211, 0]])
    expected = ub.dfmf(
        chans,
        LIGHTS,
        VIEWS,
        W,
        H,
        color_model=11,
        matrix=M,
        names=("logY", "U/Y", "V/Y"),
        scalar=scalar,
        xml=xml,
        cosine=int(cosine is None),
    ).replace(
        b"hand-built".ljust(80, b"\0") + b"sensor".ljust(80, b"\0") + b"led".ljust(80, b"\0") + struct.pack("<f", 10.0),
        bytes(240) + struct.pack("<f", 0.0),
    )
    assert p.read_bytes() == expected


def test_round_trip_fitted_model(tmp_path, wood_small):
    m = linbtf.fit(wood_small, 12)
    for dtype, eps in (("single", F32), ("half", F16)):
        p = io.write(tmp_path / f"w-{dtype}.btf", m, dtype=dtype)
        m2 = io.read(p, kind="model")
        assert m2.color_model == "ubo2014" and m2.ranks == m.ranks and m2.shape == m.shape
        np.testing.assert_allclose(m2.sampling.light, m.sampling.light, atol=1e-6)
        ref = m.reconstruct().data
        got = io.read(p).data  # the expanded BTF, stored colour model
        scale = np.abs(ref).max()
        err = np.abs(got - ref).max() / scale
        assert err < 64 * eps, (dtype, err)
        np.testing.assert_allclose(m2.reconstruct().data, got, atol=16 * F32 * scale)
        if dtype == "single":
            # Writing the model that was read reproduces the same BTF.
            back = io.read(io.write_dfmf(tmp_path / "again.btf", m2, dtype="single"))
            np.testing.assert_allclose(back.data, got, atol=16 * F32 * scale)
        else:
            assert err > F32 * 4  # negative control: half precision really is coarser than single


def test_partial_and_custom_models(tmp_path, wood_small):
    m = linbtf.fit(wood_small, 4, channel="logY")
    p = io.write(tmp_path / "y.btf", m)
    m2 = io.read(p, kind="model")
    assert m2.channel_names == ("logY",) and m2.color_model == "ubo2014"
    b = io.read(p)
    assert b.channels == ("logY",) and b.color_model == "custom"
    with pytest.raises(LinbtfError, match="cannot be decoded to RGB"):
        io.open_btf(p).texture(0, color="rgb")
    custom = linbtf.Btf(
        wood_small.data, wood_small.sampling, wood_small.shape, channels=("a", "b", "c"), color_model="custom"
    )
    p = io.write(tmp_path / "c.btf", custom, dtype="single")
    back = io.read(p)
    assert back.channels == ("a", "b", "c") and back.color_model == "custom"  # not mistaken for RGB
    np.testing.assert_allclose(back.data, custom.data, atol=256 * F32 * np.abs(custom.data).max())


def test_raw_btf_full_rank_is_lossless(tmp_path, wood_small):
    p = io.write(tmp_path / "raw.btf", wood_small, dtype="single")
    f = io.open_btf(p)
    assert f.ranks == {ch: min(wood_small.n, wood_small.m) for ch in "RGB"}
    back = f.to_btf()
    np.testing.assert_allclose(back.data, wood_small.data, atol=256 * F32 * np.abs(wood_small.data).max())
    p = io.write(tmp_path / "r5.btf", wood_small, rank=5)
    assert io.open_btf(p).ranks == {"R": 5, "G": 5, "B": 5}


def test_writer_refuses(tmp_path, wood_small):
    m = linbtf.fit(wood_small, 3)
    with pytest.raises(LinbtfError, match="tensor-product"):
        io.write_dfmf(
            tmp_path / "s.btf",
            linbtf.LinearModel(m.channels, m.sampling.subset(np.arange(361)), m.shape, color_model=m.color_model),
        )
    big = linbtf.LinearModel(
        {"R": linbtf.model.ChannelModel(m["logY"].U, np.array([1e6, 1, 1]), m["logY"].V)},
        m.sampling,
        m.shape,
        color_model="rgb",
    )
    with pytest.raises(LinbtfError, match="beyond the half range.*single"):
        io.write_dfmf(tmp_path / "h.btf", big)
    assert not (tmp_path / "h.btf").exists() and not list(tmp_path.glob(".h.btf*"))
    with pytest.raises(LinbtfError, match="'half' or 'single'"):
        io.write_dfmf(tmp_path / "d.btf", m, dtype="double")


# -- laziness ------------------------------------------------------------------------------------


def test_open_reads_header_only(tmp_path, rng):
    k, Qb = 8, 200_000  # 6.4 MB of single-precision SxV per channel
    chans = [(rng.normal(size=(R, k)), np.ones((Qb, k)), np.ones(k))] * 3
    p = _write(tmp_path, ub.dfmf(chans, LIGHTS, VIEWS, 500, 400, scalar=4))
    tracemalloc.start()
    f = io.open_btf(p, cache_bytes=0)  # no cache: one channel's factors at a time
    _, peak_open = tracemalloc.get_traced_memory()
    tracemalloc.reset_peak()
    tex = f.texture(3)
    _, peak_texture = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert tex.shape == (400, 500, 3)
    assert peak_open < 2**18, peak_open  # the header only; the factors take 19 MB
    # One channel's factors at a time (SxV: 6.4 MB), the read buffer (4 bytes + 1 flag per value of a
    # chunk) and the texture (3 x 200,000 float32), plus 1 MB for the rest: under the 19 MB of all factors.
    bound = 4 * Qb * k + 5 * ubo.layout.CHUNK_VALUES + 4 * 3 * Qb + 2**20
    assert peak_texture < bound < 19 * 10**6, (peak_texture, bound)
    np.testing.assert_allclose(tex, np.broadcast_to(chans[0][0][3].astype(np.float32).sum(), tex.shape), rtol=8 * F32)


# -- bad input: every case names the file and the field -------------------------------------------


def _valid(rng):
    return ub.dfmf([_factors(rng, 2)] * 3, LIGHTS, VIEWS, W, H)


def test_truncated_everywhere(tmp_path, rng):
    raw = _valid(rng)
    for cut in sorted({1, 5, 10, 11, 14, 100, 300, len(raw) // 2, len(raw) - 1}):
        p = _write(tmp_path, raw[:cut], f"cut{cut}.btf")
        with pytest.raises(FormatError, match=f"cut{cut}.btf"):
            io.open_btf(p)


def test_wrong_signature(tmp_path, rng):
    p = _write(tmp_path, b"!XYZW08FCR" + _valid(rng)[10:])
    with pytest.raises(FormatError, match="x.btf: not a UBO BTF file: signature"):
        io.open_btf(p)
    with pytest.raises(FormatError, match="x.btf: unrecognised content"):
        io.read(p)
    p = _write(tmp_path, b"!PVF06FCR" + bytes(50), "pvf.btf")
    with pytest.raises(FormatError, match="pvf.btf: signature !PVF06FCR .*not supported"):
        io.open_btf(p)


def test_counts_beyond_the_file_fail_before_allocating(tmp_path, rng):
    raw = bytearray(_valid(rng))
    i = raw.index(struct.pack("<II", W, H))
    raw[i : i + 8] = struct.pack("<II", 10**6, 10**6)  # 10^12 texels
    p = _write(tmp_path, bytes(raw))
    tracemalloc.start()
    with pytest.raises(FormatError, match=r"x\.btf: channel 0 \('R'\): columns = .* but W x H = 1,000,000,000,000"):
        io.open_btf(p)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert peak < 2**20
    # Consistent counts that claim more than the file holds: refused against the file size.
    chans = [_factors(rng, 2)] * 3
    raw = ub.dfmf(chans, LIGHTS, VIEWS, W, H)
    body = raw.index(struct.pack("<B", 4) + struct.pack("<III", 2, R, Q))
    bad = raw[:body] + struct.pack("<B", 4) + struct.pack("<III", 2**31, R, Q) + raw[body + 13 :]
    p = _write(tmp_path, bad, "k.btf")
    with pytest.raises(FormatError, match=r"k\.btf: channel 0 \('R'\): S, U and SxV .* needs .* bytes"):
        io.open_btf(p)
    # A view count of 2^32 - 1.
    raw = bytearray(ub.dfmf(chans, LIGHTS, VIEWS, W, H))
    s = raw.index(ub.sampling_block(LIGHTS, VIEWS))
    raw[s : s + 4] = struct.pack("<I", 2**32 - 1)
    with pytest.raises(FormatError, match=r"v\.btf: sampling: 4,294,967,295 views needs"):
        io.open_btf(_write(tmp_path, bytes(raw), "v.btf"))


def test_meta_block_size_mismatch(tmp_path, rng):
    chans = [_factors(rng, 2)] * 3
    good = ub.dfmf(chans, LIGHTS, VIEWS, W, H)
    meta = ub.meta_block()
    raw = good.replace(meta, ub.meta_block(size_delta=4), 1)
    with pytest.raises(FormatError, match=r"x\.btf: meta block: stated size 295 but its fields take 291 bytes"):
        io.open_btf(_write(tmp_path, raw))
    # Too short a block: the channel names run past its stated end.
    raw = good.replace(meta, ub.meta_block(size_delta=-4), 1)
    with pytest.raises(FormatError, match=r"x\.btf: meta block: channel .* (runs past|does not fit in) the block"):
        io.open_btf(_write(tmp_path, raw))
    raw = good.replace(meta, ub.meta_block(size_delta=-191), 1)
    with pytest.raises(FormatError, match=r"x\.btf: meta block: stated size \d+ is below the minimum"):
        io.open_btf(_write(tmp_path, raw))


def test_rows_not_nl_times_nv(tmp_path, rng):
    U, SxV, S = _factors(rng, 2)
    raw = ub.dfmf([(U[:-1], SxV, S)] * 3, LIGHTS, VIEWS, W, H)
    with pytest.raises(FormatError, match=r"x\.btf: channel 0 \('R'\): rows = 5 but nL x nV = 3 x 2 = 6"):
        io.open_btf(_write(tmp_path, raw))


@pytest.mark.parametrize("bad", [np.nan, np.inf])
@pytest.mark.parametrize("scalar", [2, 4])
def test_nan_inf_factors_reported(tmp_path, rng, bad, scalar):
    U, SxV, S = _factors(rng, 2)
    SxV = SxV.copy()
    SxV[4, 1] = bad
    raw = ub.dfmf([_factors(rng, 2), (U, SxV, S), _factors(rng, 2)], LIGHTS, VIEWS, W, H, scalar=scalar)
    f = io.open_btf(_write(tmp_path, raw))  # lazily: the header is fine
    # NaN/Inf values are a NonFiniteError in every container (.npz, .zarr, .btf), not a FormatError
    with pytest.raises(NonFiniteError, match=r"x\.btf: channel 'G': SxV holds 1 non-finite .* row 4, component 1"):
        f.to_btf()
    with pytest.raises(NonFiniteError, match="non-finite") as info:
        io.read(tmp_path / "x.btf")
    assert not isinstance(info.value, FormatError)


def test_trailing_bytes_and_non_tensor_sampling(tmp_path, rng):
    raw = ub.dfmf([_factors(rng, 2)] * 3, LIGHTS, VIEWS, W, H, trailing=b"\0\0")
    with pytest.raises(FormatError, match="x.btf: 2 trailing bytes"):
        io.open_btf(_write(tmp_path, raw))
    good = ub.dfmf([_factors(rng, 2)] * 3, LIGHTS, VIEWS, W, H)
    odd = ub.sampling_block(LIGHTS, VIEWS, per_view_lights=[LIGHTS, LIGHTS[::-1]])
    raw = good.replace(ub.sampling_block(LIGHTS, VIEWS), odd)
    with pytest.raises(FormatError, match="x.btf: sampling: view 1's light list differs"):
        io.open_btf(_write(tmp_path, raw))
    below = ub.sampling_block([(2.0, 0.0)] + LIGHTS[1:], VIEWS)
    raw = good.replace(ub.sampling_block(LIGHTS, VIEWS), below)
    with pytest.raises(FormatError, match="x.btf: sampling: light 0 has theta = 2 rad"):
        io.open_btf(_write(tmp_path, raw))


def test_bad_scalar_size_and_kmax(tmp_path, rng):
    chans = [_factors(rng, 2)] * 3
    raw = ub.dfmf(chans, LIGHTS, VIEWS, W, H, kmax=5)
    with pytest.raises(FormatError, match="largest component count says 5"):
        io.open_btf(_write(tmp_path, raw))
    good = ub.dfmf(chans, LIGHTS, VIEWS, W, H)
    i = good.index(struct.pack("<B", 4) + struct.pack("<III", 2, R, Q))
    raw = good[:i] + b"\x03" + good[i + 1 :]
    with pytest.raises(FormatError, match=r"channel 0 \('R'\): scalar size 3 is not 2"):
        io.open_btf(_write(tmp_path, raw))


def test_info_header(tmp_path, wood_small):
    p = io.write(tmp_path / "w.btf", linbtf.fit(wood_small, 6))
    h = io.open_btf(p).header()
    assert h["format"] == "DFMF" and h["sampling"]["lights"] == 19 and h["width"] == 12
    assert h["color_model"]["id"] == 11 and h["components"] == {"logY": 6, "U/Y": 6, "V/Y": 6}
    import json

    json.dumps(h)  # JSON-ready


def test_read_guards_memory(tmp_path, wood_small):
    p = io.write(tmp_path / "w.btf", linbtf.fit(wood_small, 6))
    with pytest.raises(LinbtfError, match=r"w\.btf: the expanded BTF takes .* linbtf\.io\.open_btf"):
        io.read(p, max_bytes=1000)


def test_factor_cache(tmp_path, rng, monkeypatch):
    p = _write(tmp_path, ub.dfmf([_factors(rng, 2)] * 3, LIGHTS, VIEWS, W, H))
    reads = []
    real = ubo.UboFile._read_array

    def counting(self, *a, **k):
        reads.append(a[-1] if len(a) > 3 else a)
        return real(self, *a, **k)

    monkeypatch.setattr(ubo.UboFile, "_read_array", counting)
    f = io.open_btf(p)
    list(f.blocks(columns=1))
    assert len(reads) == 9  # S, U, SxV of each channel, once for all six blocks
    reads.clear()
    g = io.open_btf(p, cache_bytes=0)
    list(g.blocks(columns=1))
    assert len(reads) == 9 * 6  # negative control: without the cache, every block rereads


@pytest.mark.parametrize("version,flag,expected", [(4, 1, True), (4, 0, False), (1, 0, False)])
def test_the_files_cosine_flag_reaches_meta(tmp_path, rng, version, flag, expected):
    """The header's cosine flag (version 1 has none: excluded, the reader's convention) is the BTF's and the
    model's ``meta["cosine_in_data"]``, which the renderer and the writer read; writing the model back keeps it."""
    from linbtf.btf import cosine_in_data

    raw = ub.dfmf([_factors(rng, 2)] * 3, LIGHTS, VIEWS, W, H, version=version, cosine=flag)
    f = io.open_btf(_write(tmp_path, raw))
    assert f.meta["cosine_in_data"] is expected
    for obj in (f.to_btf(), f.to_model()):
        assert obj.meta["cosine_in_data"] is expected and cosine_in_data(obj.meta) is expected
    again = io.open_btf(io.write_dfmf(tmp_path / "again.btf", f.to_model(), dtype="single"))
    assert again.meta["cosine_in_data"] is expected


def test_compare_and_view_read_a_btf_file_as_its_model_or_its_values(tmp_path, rng):
    """One reader (workflows.comparison.read_appearance): a DFMF's factors as a model, a
    dynamic-range-reduced FMF (its factors model log values) as its BTF."""
    from linbtf.cli import main
    from linbtf.workflows.comparison import read_appearance

    U, SxV, S = rng.normal(size=(3 * R, 2)) * 0.3, rng.normal(size=(Q, 2)) * 0.3, np.array([2.0, 1.0])
    drr = _write(tmp_path, ub.fmf(U, SxV, S, LIGHTS, VIEWS, W, H, drr=1))
    got, _ = read_appearance(drr)
    assert isinstance(got, linbtf.Btf)
    np.testing.assert_allclose(got.data, io.open_btf(drr).to_btf().data, rtol=8 * F32)
    wood = linbtf.synth.material("wood", 4, sampling=io.open_btf(drr).sampling, rng=1)
    dfmf = linbtf.io.write(tmp_path / "m.btf", linbtf.fit(wood, 3).truncate([3, 1, 2]))
    got, _ = read_appearance(dfmf)
    assert isinstance(got, linbtf.LinearModel) and got.ranks == {"logY": 3, "U/Y": 1, "V/Y": 2}
    # view of the DFMF shows the model (before: read as an expanded BTF, refused without --rank)
    assert main(["view", str(dfmf), "--out", str(tmp_path / "v"), "-q"]) == 0
    # Control: the dynamic-range-reduced file is a BTF to the viewer, which asks for the rank to fit
    assert main(["view", str(drr), "--out", str(tmp_path / "w"), "-q"]) == 2
