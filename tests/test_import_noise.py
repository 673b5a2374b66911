"""Captures with calibration noise (issue 26, item 1): lights a hair below the horizon and count lines that
disagree with their lines are read, announced by a warning that counts them; what cannot be meant stays a
one-line error naming the file and line. Fixtures are built like the real files that were refused."""

import warnings
from pathlib import Path

import numpy as np
import pytest

from linbtf.cli import main
from linbtf.color import srgb_decode
from linbtf.errors import FormatError, InputRepairWarning
from linbtf.io.photographs import HORIZON_TOLERANCE_DEG, import_photographs, read_directions
from linbtf.io.psm import load_psm

cv2 = pytest.importorskip("cv2")

H, W = 4, 6
# The third light as in the refused capture: 0.07 degrees below the horizon.
LIGHTS = np.array([[0.3, 0.1, 0.9], [-0.2, 0.4, 0.8], [0.962735, 0.270443, -0.001191]])
OK_LIGHTS = np.vstack([LIGHTS[:2], [[0.962735, 0.270443, 0.5]]])  # the third light well above the horizon
DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def _codes(k, seed=0):
    return np.random.default_rng(seed).integers(0, 256, size=(k, H, W, 3), dtype=np.uint8)


def _write(path, rgb):
    assert cv2.imwrite(str(path), np.ascontiguousarray(rgb[:, :, ::-1]))


def _horizon(v):
    """The clamped direction by hand: the same azimuth, z = 0."""
    v = np.array([v[0], v[1], 0.0])
    return v / np.hypot(v[0], v[1])


def _lp_folder(tmp_path, lights=LIGHTS, count=None, extra=()):
    """An RTI folder: ``count`` on the first line (default: the number of lines), then one line per light
    naming ``img{i}.png``, then ``extra`` lines naming images that are not written."""
    folder = tmp_path / "rti"
    folder.mkdir()
    codes = _codes(len(lights))
    lines = [str(len(lights) + len(extra) if count is None else count)]
    for i, (c, v) in enumerate(zip(codes, lights)):
        _write(folder / f"img{i}.png", c)
        lines.append(f"img{i}.png {v[0]} {v[1]} {v[2]}")
    lines += list(extra)
    (folder / "dirs.lp").write_text("\n".join(lines) + "\n")
    return folder, codes


def _unit(v):
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def test_a_light_just_below_the_horizon_is_clamped_with_a_counted_warning(tmp_path):
    folder, codes = _lp_folder(tmp_path)
    with pytest.warns(
        InputRepairWarning,
        match=r"dirs\.lp: 1 of 3 light directions within 1 degree below the "
        r"horizon clamped to it \(z = 0\), first at line 4",
    ):
        btf = import_photographs(folder)
    expect = _unit(LIGHTS)
    expect[2] = _horizon(LIGHTS[2])
    np.testing.assert_allclose(btf.sampling.light, expect, atol=1e-15)
    assert btf.sampling.light[2, 2] == 0.0
    # The image of the clamped light is still its own image.
    np.testing.assert_allclose(btf.data[:, 2], srgb_decode(codes[2].reshape(-1, 3) / 255.0).T, rtol=1e-6)


def test_clean_directions_warn_nothing(tmp_path):
    # Negative control: a light on the horizon (z = 0 exactly) and above it needs no repair.
    lights = LIGHTS.copy()
    lights[2, 2] = 0.0
    folder, _ = _lp_folder(tmp_path, lights=lights)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        btf = import_photographs(folder)
    np.testing.assert_allclose(btf.sampling.light, _unit(lights), atol=1e-15)


def test_far_below_the_horizon_is_an_error_naming_file_and_line(tmp_path):
    below = np.deg2rad(HORIZON_TOLERANCE_DEG * 1.5)  # just outside the tolerance
    lights = LIGHTS.copy()
    lights[2] = [np.cos(below), 0.0, -np.sin(below)]
    folder, _ = _lp_folder(tmp_path, lights=lights)
    with pytest.raises(FormatError, match=r"dirs\.lp: line 4: direction .* is 1\.5 degrees below the horizon"):
        import_photographs(folder)
    # Just inside the tolerance it is read.
    inside = np.deg2rad(HORIZON_TOLERANCE_DEG * 0.99)
    (folder / "dirs.lp").write_text(f"1\nimg0.png {np.cos(inside)} 0 {-np.sin(inside)}\n")
    with pytest.warns(InputRepairWarning, match="1 of 1"):
        d, _ = read_directions(folder / "dirs.lp", named=True)
    np.testing.assert_array_equal(d, [[1.0, 0.0, 0.0]])


def test_a_count_line_one_short_reads_the_lines_whose_images_exist(tmp_path):
    # As the refused capture: the first line says 3, four lines follow, the fourth names no image.
    folder, codes = _lp_folder(tmp_path, lights=OK_LIGHTS, count=3, extra=["img3.png 0.1 0.1 0.9"])
    with pytest.warns(
        InputRepairWarning,
        match=r"dirs\.lp: the first line says 3 light directions but 4 lines "
        r"follow: read the 3 lines whose files exist; skipped 1 naming no file, first line 5 "
        r"'img3.png'",
    ):
        btf = import_photographs(folder)
    assert btf.n == 3
    np.testing.assert_allclose(btf.data[:, 1], srgb_decode(codes[1].reshape(-1, 3) / 255.0).T, rtol=1e-6)


def test_a_wrong_count_with_every_image_present_reads_every_line(tmp_path):
    lights = OK_LIGHTS
    folder, _ = _lp_folder(tmp_path, lights=lights, count=7)
    with pytest.warns(InputRepairWarning, match="says 7 light directions but 3 lines follow: read the 3 lines"):
        btf = import_photographs(folder)
    np.testing.assert_allclose(btf.sampling.light, _unit(lights), atol=1e-15)


def test_a_missing_listed_image_is_an_error_naming_the_line(tmp_path):
    # The count agrees, so the missing image is meant: nothing to skip.
    folder, _ = _lp_folder(tmp_path, lights=OK_LIGHTS)
    (folder / "img1.png").unlink()
    with pytest.raises(FormatError, match=r"dirs\.lp: line 3: 'img1.png' names no file"):
        import_photographs(folder)
    # A count that disagrees with lines none of which exists reads nothing: an error too.
    (folder / "dirs.lp").write_text("2\nx.png 0 0 1\ny.png 0 0 1\nz.png 0 0 1\n")
    with pytest.raises(FormatError, match="none names a file that exists"):
        import_photographs(folder)


def test_the_cli_prints_the_warning_as_one_line_and_the_error_as_one_line(tmp_path, capsys):
    folder, _ = _lp_folder(tmp_path, count=2, extra=["gone.png 0 0 1"])
    assert main(["import", str(folder), "-o", str(tmp_path / "x.npz"), "-q"]) == 0
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln]
    assert len(err) == 2 and all(ln.startswith("linbtf import: warning: ") for ln in err), err
    assert "1 of 3 light directions" in err[1] and "says 2 light directions but 4 lines" in err[0]
    (folder / "dirs.lp").write_text("1\nimg0.png 0.5 0 -0.5\n")
    assert main(["import", str(folder), "-o", str(tmp_path / "y.npz"), "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("linbtf import: error: ") and "line 2" in err[0], err


def test_photometric_stereo_layout_has_the_same_tolerance(tmp_path):
    folder = tmp_path / "ps"
    folder.mkdir()
    codes = _codes(3, seed=1)
    for i, c in enumerate(codes):
        _write(folder / f"{i:03d}.png", c)
    np.savetxt(folder / "light_directions.txt", LIGHTS)
    with pytest.warns(InputRepairWarning, match=r"light_directions\.txt: 1 of 3 .*line 3"):
        btf = import_photographs(folder)
    np.testing.assert_allclose(btf.sampling.light[2], _horizon(LIGHTS[2]), atol=1e-15)
    (folder / "filenames.txt").write_text("000.png\n001.png\nmissing.png\n")
    with (
        pytest.warns(InputRepairWarning),
        pytest.raises(FormatError, match=r"filenames\.txt: line 3: 'missing.png' names no file"),
    ):
        import_photographs(folder)


def _psm(tmp_path, lights, list_lines):
    root = tmp_path / "psm"
    (root / "psmImages" / "obj").mkdir(parents=True)
    codes = _codes(len(lights), seed=2)
    for i, c in enumerate(codes):
        _write(root / "psmImages" / "obj" / f"obj.{i}.png", c)
    _write(root / "psmImages" / "obj" / "obj.mask.png", np.full((H, W, 3), 255, np.uint8))
    (root / "psmImages" / "lights.txt").write_text(f"{len(lights)}\n" + "".join(f"{x} {y} {z}\n" for x, y, z in lights))
    (root / "psmImages" / "obj.txt").write_text("\n".join(list_lines) + "\n")
    return root, codes


def test_psm_layout_has_the_same_tolerance(tmp_path):
    images = [f"psmImages/obj/obj.{i}.png" for i in range(3)]
    root, codes = _psm(tmp_path, LIGHTS, ["3", *images, "psmImages/obj/obj.mask.png"])
    with pytest.warns(InputRepairWarning, match=r"lights\.txt: 1 of 3 lights .* first at line 4"):
        btf = load_psm(root, "obj")
    np.testing.assert_allclose(btf.sampling.light[2], _horizon(LIGHTS[2]), atol=1e-15)
    # A count line that disagrees: the images that exist are read, each with its own light.
    ok = OK_LIGHTS
    root2, codes = _psm(
        tmp_path / "b", ok, ["5", images[0], "psmImages/obj/gone.png", images[2], "psmImages/obj/obj.mask.png"]
    )
    with pytest.warns(
        InputRepairWarning,
        match=r"obj\.txt: count says 5 images but 3 image lines follow .* read "
        r"the 2 whose files exist; skipped line 3 'psmImages/obj/gone.png'",
    ):
        btf = load_psm(root2, "obj")
    np.testing.assert_allclose(btf.sampling.light, _unit(ok[[0, 2]]), atol=1e-15)
    np.testing.assert_allclose(btf.data[:, 1], srgb_decode(codes[2].reshape(-1, 3) / 255.0).T, rtol=1e-6)
    with pytest.warns(InputRepairWarning):
        same = import_photographs(root2, object="obj")
    assert np.array_equal(same.data, btf.data)
    # The count agrees: the missing image is an error naming the list's line.
    (root2 / "psmImages" / "obj.txt").write_text(
        "\n".join(["3", images[0], "psmImages/obj/gone.png", images[2], "psmImages/obj/obj.mask.png"])
    )
    with pytest.raises(FormatError, match=r"obj\.txt: line 3: 'psmImages/obj/gone.png' names no file"):
        load_psm(root2, "obj")
    # A light far below the horizon stays an error naming lights.txt and its line.
    (root2 / "psmImages" / "lights.txt").write_text("3\n0 0 1\n0 0 1\n0.9 0 -0.1\n")
    with pytest.raises(FormatError, match=r"lights\.txt: line 4: .* below the horizon"):
        load_psm(root2, "obj")


@pytest.mark.skipif(not (DATA / "rti-lion" / "dirs.lp").is_file(), reason=f"no rti-lion under {DATA}")
def test_the_real_capture_reads_without_a_repair():
    with warnings.catch_warnings():
        warnings.simplefilter("error", InputRepairWarning)
        d, names = read_directions(DATA / "rti-lion" / "dirs.lp", named=True)
    assert len(d) == 240 and (d[:, 2] > 0).all()
