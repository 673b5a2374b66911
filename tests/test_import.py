"""linbtf.io.import_photographs and `linbtf import`: every layout against the pixels that were written."""

import json
from pathlib import Path

import numpy as np
import pytest

import linbtf
from linbtf.cli import main
from linbtf.errors import FormatError
from linbtf.color import srgb_decode
from linbtf.io.photographs import import_photographs

cv2 = pytest.importorskip("cv2")

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
needs_data = pytest.mark.skipif(
    not (DATA / "rti-lion" / "dirs.lp").is_file() or not (DATA / "psm" / "psmImages" / "lights.txt").is_file(),
    reason=f"real photographs not found under {DATA} (shared/ beside the repository)",
)
LIGHTS = np.array([[0.3, 0.1, 0.9], [-0.2, 0.4, 0.8], [0.0, -0.5, 0.7], [0.5, 0.5, 0.6]])
H, W = 5, 7


def _unit(v):
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _codes16(seed, k=len(LIGHTS)):
    rng = np.random.default_rng(seed)
    return rng.integers(1, 65535, size=(k, H, W, 3), dtype=np.uint16)


def _write16(path, rgb):
    assert cv2.imwrite(str(path), np.ascontiguousarray(rgb[:, :, ::-1]))


def _ps_folder(tmp_path, seed=0, mask=None, intensities=None, name="ps"):
    folder = tmp_path / name
    folder.mkdir()
    codes = _codes16(seed)
    for i, c in enumerate(codes):
        _write16(folder / f"{i + 1:03d}.png", c)
    np.savetxt(folder / "light_directions.txt", LIGHTS)
    if intensities is not None:
        np.savetxt(folder / "light_intensities.txt", intensities)
    if mask is not None:
        cv2.imwrite(str(folder / "mask.png"), mask.astype(np.uint8) * 255)
    return folder, codes


def test_photometric_stereo_16bit_intensities_mask(tmp_path):
    mask = np.zeros((H, W), bool)
    mask[1:4, 2:6] = True
    mask[0, 0] = True
    ints = np.array([[1.0, 2.0, 0.5], [1.5, 1.5, 1.5], [0.8, 1.0, 1.2], [2.0, 1.0, 1.0]])
    folder, codes = _ps_folder(tmp_path, mask=mask, intensities=ints)
    btf = import_photographs(folder)
    pixels = np.flatnonzero(mask.reshape(-1))
    # Reference: the codes written, at 16 bits, linear (the 16-bit default), divided by the intensities.
    expect = codes.reshape(len(LIGHTS), H * W, 3)[:, pixels, :] / 65535.0 / ints[:, None, :]
    assert btf.shape == (1, pixels.size)
    np.testing.assert_allclose(btf.data, np.moveaxis(expect, 2, 0), rtol=1e-6)
    np.testing.assert_allclose(btf.sampling.light, _unit(LIGHTS), atol=1e-12)
    assert np.all(btf.sampling.view == [0, 0, 1]) and btf.sampling.grid == (4, 1)
    assert btf.meta["encoding"] == "linear-16bit" and btf.meta["image_shape"] == [H, W]
    assert np.array_equal(btf.meta["pixels"], pixels)
    # Negative control: 8-bit precision would not match 16-bit codes to 1e-6.
    assert not np.allclose(np.round(expect * 255) / 255, expect, rtol=1e-6)
    # --srgb decodes the same codes with the sRGB curve.
    s = import_photographs(folder, encoding="srgb", intensities=None)
    np.testing.assert_allclose(
        s.data[:, 0], (srgb_decode(codes[0].reshape(-1, 3)[pixels] / 65535.0) / ints[0]).T, rtol=1e-5
    )


def test_rti_lp_with_names_and_a_dome_path(tmp_path):
    folder = tmp_path / "rti"
    (folder / "jpg").mkdir(parents=True)
    rng = np.random.default_rng(2)
    codes = rng.integers(0, 256, size=(3, H, W, 3), dtype=np.uint8)
    lines = ["3"]
    for i, c in enumerate(codes):
        cv2.imwrite(str(folder / "jpg" / f"img {i}.png"), c[:, :, ::-1])
        path = f"jpg/img {i}.png" if i < 2 else f"C:\\dome\\capture\\img {i}.png"
        if i == 2:
            cv2.imwrite(str(folder / f"img {i}.png"), c[:, :, ::-1])  # beside the .lp
        lines.append(f"{path} {LIGHTS[i][0]} {LIGHTS[i][1]} {LIGHTS[i][2]}")
    (folder / "capture.lp").write_text("\n".join(lines) + "\n")
    btf = import_photographs(folder)
    assert btf.meta["layout"] == "rti" and btf.shape == (H, W) and btf.meta["encoding"] == "srgb-8bit"
    np.testing.assert_allclose(btf.data[:, 1], srgb_decode(codes[1].reshape(-1, 3) / 255.0).T, rtol=1e-6)
    np.testing.assert_allclose(btf.sampling.light, _unit(LIGHTS[:3]))


def test_multi_view(tmp_path):
    base = tmp_path / "mv"
    base.mkdir()
    a, ca = _ps_folder(base, seed=1, name="front")
    b, cb = _ps_folder(base, seed=2, name="side")
    (base / "view_directions.txt").write_text("front 0 0 1\nside 0.5 0 0.866\n")
    btf = import_photographs(base)
    assert btf.sampling.grid == (4, 2) and btf.n == 8
    np.testing.assert_allclose(btf.sampling.view[4], [0.5, 0, 0.866] / np.linalg.norm([0.5, 0, 0.866]))
    np.testing.assert_allclose(btf.data[:, 5], cb[1].reshape(-1, 3).T / 65535.0, rtol=1e-6)
    with pytest.raises(FormatError, match="do not apply"):
        import_photographs(base, view=[0, 0, 1])


@needs_data
def test_real_rti_lion_and_psm():
    lion = import_photographs(DATA / "rti-lion")
    assert lion.n == 240 and lion.shape == (43, 64) and lion.meta["layout"] == "rti"
    lines = open(DATA / "rti-lion" / "dirs.lp").read().split("\n")[1:]
    first = np.array([float(v) for v in lines[0].split()[1:]])
    np.testing.assert_allclose(lion.sampling.light[0], first / np.linalg.norm(first), atol=1e-12)
    cat = import_photographs(DATA / "psm", object="cat")
    ref = linbtf.io.load_psm(DATA / "psm", "cat")
    assert np.array_equal(cat.data, ref.data) and np.array_equal(cat.meta["pixels"], ref.meta["pixels"])


def test_bad_inputs_name_the_file_and_line(tmp_path):
    folder, _ = _ps_folder(tmp_path)
    (folder / "light_directions.txt").write_text("0 0 1\n0 0 1\n0.1 0 -1\n0 0 1\n")
    with pytest.raises(FormatError, match=r"light_directions.txt: line 3: .*below the horizon"):
        import_photographs(folder)
    (folder / "light_directions.txt").write_text("0 0 1\n0 0 1\n")
    with pytest.raises(FormatError, match="2 light directions for 4 images"):
        import_photographs(folder)
    (folder / "light_directions.txt").write_text("0 0 1\nx y z\n0 0 1\n0 0 1\n")
    with pytest.raises(FormatError, match="line 2: not three numbers"):
        import_photographs(folder)
    with pytest.raises(FormatError, match="no light directions"):
        import_photographs(tmp_path)
    with pytest.raises(FormatError, match="psm layout"):
        import_photographs(folder, object="cat")


def test_cli_import_then_fit_and_info(tmp_path, capsys):
    folder, codes = _ps_folder(tmp_path)
    out = tmp_path / "ps.zarr"
    assert main(["import", str(folder), "-o", str(out), "--json", "-q"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["layout"] == "photometric-stereo" and info["angle_pairs"] == 4 and info["texels"] == H * W
    assert main(["info", str(out), "--json"]) == 0
    i = json.loads(capsys.readouterr().out)
    assert i["channels"] == ["R", "G", "B"] and i["color_model"] == "rgb" and i["sampling"]["angle_pairs"] == 4
    assert main(["import", str(folder), "-o", str(tmp_path / "x.btf")]) == 2
    assert "npz or .zarr" in capsys.readouterr().err
    assert main(["import", str(folder), "-o", str(tmp_path / "x.npz"), "--view", "10,0", "-q"]) == 0
    btf = linbtf.io.read(tmp_path / "x.npz")
    np.testing.assert_allclose(btf.sampling.view[0], [np.sin(np.deg2rad(10)), 0, np.cos(np.deg2rad(10))])


def _btf_cosine_flag(path) -> int:
    """The DFMF meta block's cosine flag, decoded from the bytes by the format note's layout
    (docs/ubo2014-format.md section 2): signature (10), block size, version (u32 each), three 80-byte
    strings, ppmm (f32), RGB scale (3 f32), then the flag (u32); independent of linbtf's parser."""
    raw = Path(path).read_bytes()
    assert raw[:10] == b"!DFMF08FCR" and int.from_bytes(raw[14:18], "little") >= 2  # meta version has the flag
    return int.from_bytes(raw[10 + 4 + 4 + 240 + 4 + 12 :][:4], "little")


def test_cosine_flag_round_trip_import_btf_fit_info(tmp_path, capsys):
    """Photographs contain the light's cosine: `linbtf import` records it, and the .btf written from the import
    (by convert or by fit) says so in its header, which `linbtf info` and the reader give back. An image stack
    that states the opposite is written with the flag off (the negative control: the flag follows the data)."""
    folder, _ = _ps_folder(tmp_path)
    assert main(["import", str(folder), "-o", str(tmp_path / "ps.npz"), "-q"]) == 0
    capsys.readouterr()
    assert main(["info", str(tmp_path / "ps.npz"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["cosine_in_data"] is True
    assert main(["convert", str(tmp_path / "ps.npz"), str(tmp_path / "ps.btf"), "--dtype", "single", "-q"]) == 0
    assert main(["fit", str(tmp_path / "ps.btf"), "--rank", "2", "-o", str(tmp_path / "fit.btf"), "-q"]) == 0
    capsys.readouterr()
    for name in ("ps.btf", "fit.btf"):
        assert _btf_cosine_flag(tmp_path / name) == 1, name
        assert main(["info", str(tmp_path / name), "--json"]) == 0
        info = json.loads(capsys.readouterr().out)
        assert info["btf"]["meta"]["cosine_in_data"] is True and info["cosine_in_data"] is True
        assert linbtf.io.read(tmp_path / name).meta["cosine_in_data"] is True
    # An image stack of ABRDF renderings (cosine excluded) keeps that through the same chain.
    stack = tmp_path / "stack"
    stack.mkdir()
    for i, c in enumerate(_codes16(3)):
        _write16(stack / f"i{i}.png", c)
    (stack / "sampling.json").write_text(
        json.dumps(
            {
                "images": [f"i{i}.png" for i in range(len(LIGHTS))],
                "light": _unit(LIGHTS).tolist(),
                "view": [[0.0, 0.0, 1.0]] * len(LIGHTS),
                "grid": [len(LIGHTS), 1],
                "encoding": "linear",
                "cosine_in_data": False,
            }
        )
    )
    assert main(["convert", str(stack), str(tmp_path / "abrdf.btf"), "--dtype", "single", "-q"]) == 0
    assert _btf_cosine_flag(tmp_path / "abrdf.btf") == 0
    assert linbtf.io.read(tmp_path / "abrdf.btf").meta["cosine_in_data"] is False
    spec = json.loads((stack / "sampling.json").read_text())
    (stack / "sampling.json").write_text(json.dumps({**spec, "cosine_in_data": "no"}))
    with pytest.raises(FormatError, match="'cosine_in_data' must be true or false"):
        linbtf.io.read(stack)


@needs_data
def test_real_psm_import_to_btf_keeps_the_cosine(tmp_path, capsys):
    assert main(["import", str(DATA / "psm"), "--object", "cat", "-o", str(tmp_path / "cat.npz"), "-q"]) == 0
    assert main(["convert", str(tmp_path / "cat.npz"), str(tmp_path / "cat.btf"), "--rank", "4", "-q"]) == 0
    capsys.readouterr()
    assert _btf_cosine_flag(tmp_path / "cat.btf") == 1
    assert linbtf.io.load_psm(DATA / "psm", "cat").meta["cosine_in_data"] is True
