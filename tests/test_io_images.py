"""Image sets: angle-named UBO2003/ATRIUM folders and zips, image stacks with a sampling JSON, HDR/EXR."""

import json
import zipfile

import numpy as np
import pytest
from PIL import Image

from linbtf import io
from linbtf.errors import FormatError
from linbtf.color import srgb_decode
from linbtf.sampling import spherical_to_cartesian

F32 = np.finfo(np.float32).eps
LIGHTS = [(0, 0), (15, 0), (15, 60)]  # degrees (theta, phi)
VIEWS = [(0, 0), (30, 90)]
H, W = 3, 4


def _codes(i):
    rng = np.random.default_rng(i)
    c = rng.integers(0, 255, size=(H, W, 3), dtype=np.uint8)
    if i == 2:
        c[1, 2, 0] = 255  # one saturated pixel in image 2
    return c


def _angle_set(folder, ext="png", skip=None, sep=" "):
    folder.mkdir(parents=True, exist_ok=True)
    i = 0
    codes = {}
    for tv, pv in VIEWS:
        for tl, pl in LIGHTS:
            name = sep.join([f"tl{tl:03}", f"pl{pl:03}", f"tv{tv:03}", f"pv{pv:03}"]) + f".{ext}"
            codes[(tl, pl, tv, pv)] = _codes(i)
            if name != skip:
                Image.fromarray(codes[(tl, pl, tv, pv)]).save(folder / name)
            i += 1
    return codes


def _check(btf, codes):
    assert btf.sampling.grid == (3, 2) and btf.shape == (H, W) and btf.color_model == "rgb"
    for v, (tv, pv) in enumerate(VIEWS):
        for li, (tl, pl) in enumerate(LIGHTS):
            r = li + 3 * v
            ref = srgb_decode(codes[(tl, pl, tv, pv)] / 255.0)
            np.testing.assert_allclose(btf.texture(r), ref, rtol=2 * F32, atol=F32)
            np.testing.assert_allclose(btf.sampling.light[r], spherical_to_cartesian(*np.deg2rad([tl, pl])), atol=1e-12)
            np.testing.assert_allclose(btf.sampling.view[r], spherical_to_cartesian(*np.deg2rad([tv, pv])), atol=1e-12)
    assert btf.meta["encoding"] == "srgb-8bit"
    assert btf.meta["saturated_count"] == 1 and btf.meta["saturated"][2, 2 + W * 1]


def test_angle_named_folder(tmp_path):
    codes = _angle_set(tmp_path / "set")
    btf = io.read(tmp_path / "set")  # by content: a folder of angle-named images
    _check(btf, codes)
    _check(io.read_image_set(tmp_path / "set"), codes)


def test_angle_named_zip_with_underscores(tmp_path):
    codes = _angle_set(tmp_path / "set", sep="_")
    z = tmp_path / "set.zip"
    with zipfile.ZipFile(z, "w") as zf:
        for p in sorted((tmp_path / "set").iterdir()):
            zf.write(p, f"inner/{p.name}")
    assert io.detect(z) == "images"
    _check(io.read(z), codes)


def test_missing_angles_and_unequal_sizes(tmp_path):
    _angle_set(tmp_path / "a", skip="tl015 pl060 tv030 pv090.png")
    with pytest.raises(FormatError, match=r"a: missing angles: 1 of 3 x 2 .* first tl015 pl060 tv030 pv090"):
        io.read(tmp_path / "a")
    _angle_set(tmp_path / "b")
    Image.fromarray(np.zeros((5, 5, 3), np.uint8)).save(tmp_path / "b" / "tl015 pl000 tv000 pv000.png")
    with pytest.raises(FormatError, match=r"tl015 pl000 tv000 pv000\.png: image size 5 x 5 differs"):
        io.read(tmp_path / "b")


def _stack(folder, n, sampling, **extra):
    folder.mkdir(parents=True, exist_ok=True)
    names = []
    for i in range(n):
        names.append(f"img{i:03}.png")
        Image.fromarray(_codes(i)).save(folder / names[-1])
    spec = {"format": "linbtf-image-stack", "version": 1, "images": names, "sampling": sampling, **extra}
    (folder / "sampling.json").write_text(json.dumps(spec))
    return names


def test_stack_with_sampling_and_mask(tmp_path):
    light = spherical_to_cartesian(np.deg2rad([0, 20, 40]), 0.0).tolist()
    view = [[0.0, 0.0, 1.0]] * 3
    _stack(tmp_path / "s", 3, None, light=light, view=view, encoding="linear")
    b = io.read(tmp_path / "s")
    np.testing.assert_allclose(b.texture(1), _codes(1) / 255.0, rtol=F32)
    assert b.meta["encoding"] == "linear-8bit"
    np.testing.assert_allclose(b.sampling.light, light, atol=1e-15)
    mask = np.zeros((H, W), np.uint8)
    mask[1, 1:3] = 200
    Image.fromarray(mask).save(tmp_path / "s" / "mask.png")
    spec = json.loads((tmp_path / "s" / "sampling.json").read_text())
    spec["mask"] = "mask.png"
    (tmp_path / "s" / "sampling.json").write_text(json.dumps(spec))
    m = io.read(tmp_path / "s")
    assert m.shape == (1, 2) and list(m.meta["pixels"]) == [1 + W, 2 + W]
    np.testing.assert_array_equal(m.data, b.data[:, :, [1 + W, 2 + W]])


def test_stack_errors_name_the_field(tmp_path):
    _stack(tmp_path / "p", 2, "ubo2003")
    with pytest.raises(FormatError, match=r"sampling\.json: field 'images' lists 2 files but the sampling has 6561"):
        io.read(tmp_path / "p")
    _stack(tmp_path / "q", 2, "nope")
    with pytest.raises(FormatError, match=r"sampling\.json: field 'sampling': unknown sampling preset 'nope'"):
        io.read(tmp_path / "q")
    (tmp_path / "r").mkdir()
    (tmp_path / "r" / "sampling.json").write_text("{not json")
    with pytest.raises(FormatError, match=r"sampling\.json: not valid JSON"):
        io.read(tmp_path / "r")
    (tmp_path / "e").mkdir()
    with pytest.raises(FormatError, match="neither a linbtf store nor an image set"):
        io.read(tmp_path / "e")


def test_exr_and_hdr_unclamped(tmp_path):
    OpenEXR = pytest.importorskip("OpenEXR", reason="the optional extra 'hdr' (pip install 'linbtf[hdr]')")
    cv2 = pytest.importorskip("cv2", reason="the optional extra 'hdr' (pip install 'linbtf[hdr]')")
    rng = np.random.default_rng(3)
    ims = [rng.uniform(0, 4, size=(H, W, 3)).astype(np.float32) for _ in range(6)]
    ims[0][0, 0] = [150.0, 80.0, 20.0]  # HDR highlight
    for fmt in ("exr", "hdr"):
        folder = tmp_path / fmt
        folder.mkdir()
        i = 0
        for tv, pv in VIEWS:
            for tl, pl in LIGHTS:
                name = folder / f"tl{tl:03} pl{pl:03} tv{tv:03} pv{pv:03}.{fmt}"
                if fmt == "exr":
                    with OpenEXR.File(
                        {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}, {"RGB": ims[i]}
                    ) as f:
                        f.write(str(name))
                else:
                    assert cv2.imwrite(str(name), ims[i][:, :, ::-1])
                i += 1
        b = io.read(folder)
        assert b.meta["encoding"] == f"float-{fmt}" and b.meta["saturated_count"] == 0
        for r in range(6):
            if fmt == "exr":  # float32 pixels: exact
                np.testing.assert_array_equal(b.texture(r), ims[r])
            else:
                # Radiance RGBE: 8-bit mantissas under one shared exponent per pixel, so the error is
                # below 2^-7 of the pixel's largest channel.
                bound = ims[r].max(axis=2, keepdims=True) * 2.0**-7
                assert np.all(np.abs(b.texture(r) - ims[r]) <= bound)
        assert b.data.max() > 100


def test_hdr_without_extra_gives_install_hint(tmp_path, monkeypatch):
    import builtins

    real = builtins.__import__

    def no_exr(name, *a, **k):
        if name in ("OpenEXR", "cv2"):
            raise ImportError(name)
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_exr)
    p = tmp_path / "x.exr"
    p.write_bytes(b"\x76\x2f\x31\x01")
    from linbtf.io.images import read_image

    with pytest.raises(FormatError, match=r"x\.exr: reading \.exr needs the OpenEXR package.*linbtf\[hdr\]"):
        read_image(p)


def test_decompression_bomb_refused():
    import struct
    import zlib

    from linbtf.io.images import read_image

    def chunk(t, d):
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xFFFFFFFF)

    # A 100-byte PNG whose header claims 30,000 x 30,000 pixels: refused before any allocation.
    png = (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", struct.pack(">IIBBBBB", 30000, 30000, 8, 2, 0, 0, 0))
        + chunk(b"IDAT", zlib.compress(b""))
        + chunk(b"IEND", b"")
    )
    with pytest.raises(FormatError, match="bomb.png: implausibly large image"):
        read_image("bomb.png", data=png)


def test_non_finite_pixels_are_a_non_finite_error(tmp_path):
    """An HDR image whose pixels hold NaN or Inf is refused as NonFiniteError (values, not the format); the same
    image with finite pixels reads back (negative control)."""
    pytest.importorskip("OpenEXR", reason="the optional extra 'hdr' (pip install 'linbtf[hdr]')")
    from linbtf.errors import FormatError, NonFiniteError
    from linbtf.io.images import read_image
    from linbtf.workflows.export import write_exr

    rgb = np.full((3, 4, 3), 0.25, dtype=np.float32)
    write_exr(tmp_path / "ok.exr", rgb)
    np.testing.assert_array_equal(read_image(tmp_path / "ok.exr")[0], rgb)
    for bad in (np.nan, np.inf):
        rgb[1, 2, 0] = bad
        write_exr(tmp_path / "bad.exr", rgb)
        with pytest.raises(NonFiniteError, match="bad.exr: image holds NaN or Inf") as info:
            read_image(tmp_path / "bad.exr")
        assert not isinstance(info.value, FormatError)
