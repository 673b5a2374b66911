"""load_psm on the real photographs of ../shared/data/psm, against direct decoding of the files."""

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from linbtf import color
from linbtf.errors import FormatError, InputRepairWarning, LinbtfError
from linbtf.io import load_psm, psm_objects
from linbtf.color import srgb_decode
from linbtf.io.images import read_image

PSM = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "psm"
needs_psm = pytest.mark.skipif(
    not (PSM / "psmImages" / "lights.txt").is_file(),
    reason=f"psm data not found at {PSM} (shared/ beside the repository)",
)
F32 = np.finfo(np.float32).eps


def test_srgb_decode_inverts_encode():
    v = np.linspace(0, 1, 1001)
    np.testing.assert_allclose(color.srgb_encode(srgb_decode(v)), v, atol=1e-12)
    # Negative control: a plain 2.2 gamma is not the sRGB curve.
    assert np.abs(srgb_decode(v) - v**2.2).max() > 1e-3


@needs_psm
def test_objects_listed():
    assert psm_objects(PSM) == ["buddha", "cat", "chrome", "gray", "horse", "owl", "rock"]
    assert psm_objects(PSM / "psmImages") == psm_objects(PSM)


@needs_psm
def test_cat_masked_against_raw_pixels():
    btf = load_psm(PSM, "cat")
    img_dir = PSM / "psmImages" / "cat"
    mask_codes = np.asarray(Image.open(img_dir / "cat.mask.tga"))
    mask = mask_codes.max(axis=2) > 0
    assert btf.meta["image_shape"] == [340, 512]
    np.testing.assert_array_equal(btf.meta["mask"], mask)
    assert btf.m == int(mask.sum()) and btf.shape == (1, btf.m) and btf.n == 12
    ys, xs = np.nonzero(mask)
    np.testing.assert_array_equal(btf.meta["pixels"], xs + 512 * ys)
    lights = np.loadtxt(PSM / "psmImages" / "lights.txt", skiprows=1)
    np.testing.assert_allclose(btf.sampling.light, lights, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(btf.sampling.light, axis=1), 1, atol=4 * np.finfo(float).eps)
    assert np.all(btf.sampling.view == [0, 0, 1]) and btf.sampling.grid == (12, 1)
    for i in (0, 7, 11):
        codes = np.asarray(Image.open(img_dir / f"cat.{i}.tga"))[ys, xs]  # (m, 3)
        # Independent reference: the sRGB formula evaluated per pixel in float64.
        v = codes / 255.0
        ref = np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)
        np.testing.assert_allclose(btf.data[:, i, :].T, ref, rtol=2 * F32, atol=F32)
        np.testing.assert_array_equal(btf.meta["saturated"][i], (codes == 255).any(axis=1))
    assert btf.meta["encoding"] == "srgb-8bit" and btf.meta["encoding_assumed"]
    assert btf.meta["saturated_count"] == int(btf.meta["saturated"].sum())


@needs_psm
def test_chrome_saturation_flags_and_full_image():
    full = load_psm(PSM, "chrome", masked=False)
    assert full.shape == (340, 512) and full.m == 340 * 512
    codes = np.stack([np.asarray(Image.open(PSM / "psmImages" / "chrome" / f"chrome.{i}.tga")) for i in range(12)])
    sat = (codes == 255).any(axis=3).reshape(12, -1)
    np.testing.assert_array_equal(full.meta["saturated"], sat)
    assert full.meta["saturated_count"] == int(sat.sum()) > 100  # the mirror's highlights clip
    masked = load_psm(PSM, "chrome")
    np.testing.assert_array_equal(masked.data, full.data[:, :, masked.meta["pixels"]])
    lin = load_psm(PSM, "chrome", linearize=False, masked=False)
    np.testing.assert_allclose(lin.data, np.moveaxis(codes.reshape(12, -1, 3), 2, 0) / 255.0, rtol=F32)
    assert lin.meta["encoding"] == "linear-8bit"


@needs_psm
def test_every_object_loads():
    for name in psm_objects(PSM):
        b = load_psm(PSM, name)
        assert b.n == 12 and b.m > 10_000 and float(b.data.max()) <= 1.0 and float(b.data.min()) >= 0.0


def _copy_psm(tmp_path, names=("cat",)):
    import shutil

    root = tmp_path / "psm"
    (root / "psmImages").mkdir(parents=True)
    shutil.copy(PSM / "psmImages" / "lights.txt", root / "psmImages")
    for n in names:
        shutil.copy(PSM / "psmImages" / f"{n}.txt", root / "psmImages")
        shutil.copytree(PSM / "psmImages" / n, root / "psmImages" / n)
    return root


@needs_psm
def test_bad_layouts_are_named(tmp_path):
    root = _copy_psm(tmp_path)
    with pytest.raises(FormatError, match="no psm object 'dog'"):
        load_psm(root, "dog")
    with pytest.raises(FormatError, match="not a psm folder"):
        load_psm(tmp_path, "cat")
    img = root / "psmImages" / "cat" / "cat.3.tga"
    Image.open(img).crop((0, 0, 100, 100)).save(img)
    with pytest.raises(FormatError, match=r"cat\.3\.tga: image size 100 x 100 differs"):
        load_psm(root, "cat")
    (root / "psmImages" / "cat" / "cat.3.tga").unlink()
    with pytest.raises(FormatError, match=r"cat\.3\.tga: no such image"):
        load_psm(root, "cat")
    lights = root / "psmImages" / "lights.txt"
    good = lights.read_text()
    lights.write_text("\n".join(good.splitlines()[:-1]))
    # A count line that disagrees is read by its lines (announced); then the image list has one light too few.
    with (
        pytest.warns(InputRepairWarning, match="lights.txt: the first line says 12 lights but 11 lines follow"),
        pytest.raises(FormatError, match=r"cat\.txt: 12 images but .*lights\.txt lists 11 lights"),
    ):
        load_psm(root, "cat")
    lights.write_text(good)
    (root / "psmImages" / "cat.txt").write_text("12\npsmImages/cat/cat.0.tga\n")
    with pytest.raises(LinbtfError, match="cat.txt"):
        load_psm(root, "cat")


def test_read_image_refuses_garbage(tmp_path):
    p = tmp_path / "x.png"
    p.write_bytes(b"\x89PNG\r\n\x1a\n" + b"\x00" * 20)
    with pytest.raises(FormatError, match="x.png: not a readable image"):
        read_image(p)
    with pytest.raises(FormatError, match="unknown encoding"):
        read_image(p, encoding="gamma")


@needs_psm
def test_read_points_to_load_psm():
    from linbtf import io

    with pytest.raises(FormatError, match="psm photograph folder; read one object with linbtf.io.load_psm"):
        io.read(PSM)
