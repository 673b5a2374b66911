"""linbtf.view without a browser: the page's data layout, the Relight web format, the CLI, serving.

The packed textures are decoded here with the layout documented in linbtf.view.packing (not with
the packer's code) and compared with linbtf.render.texture; the Relight folder is decoded with
the formula of shared/docs/relight-web-format.md and compared with the model's reconstruction.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from PIL import Image, JpegImagePlugin

import linbtf
from linbtf.color import srgb_encode
from linbtf.errors import LinbtfError
from linbtf.render import texture
from linbtf.sampling import spherical_to_cartesian
from linbtf.view import pack, write_relight, write_viewer
from linbtf.view.packing import BASIS_WIDTH
from linbtf.view.serve import make_server

REPO = Path(__file__).resolve().parents[1]
SHARED = next(
    (
        p
        for p in (REPO.parent / "shared", Path(os.environ.get("LINBTF_SHARED", "/nonexistent")))
        if (p / "data" / "psm" / "psmImages" / "lights.txt").is_file()
    ),
    None,
)
needs_psm = pytest.mark.skipif(
    SHARED is None, reason="psm data not found (shared/ beside the repository, or LINBTF_SHARED)"
)


def direction(theta_deg, phi_deg):
    return spherical_to_cartesian(np.radians(theta_deg), np.radians(phi_deg))


@pytest.fixture(scope="module")
def leather(small_sampling):
    btf = linbtf.synth.material("leather", (6, 10), sampling=small_sampling, rng=5)
    return btf, linbtf.fit(btf, 7)


def decode_packed(p, light, view, interp_rows, interp_w):
    """Linear RGB of the packed page data at one pair, from the documented layout alone."""
    meta = p.meta
    C, offsets = len(meta["channels"]), meta["layerOffsets"]
    G = offsets[C]
    h, w = meta["shape"]
    flat = p.basis.reshape(-1, 4).astype(np.float64)
    scale = np.asarray(meta["coef"]["scale"]).reshape(G, 4)
    bias = np.asarray(meta["coef"]["bias"]).reshape(G, 4)
    x = p.coef.astype(np.float64) * scale[:, None, None, :] + bias[:, None, None, :]  # (G, h, w, 4)
    values = np.zeros((h, w, C))
    for c in range(C):
        for g in range(offsets[c], offsets[c + 1]):  # channel c's own layers
            u = sum(wq * flat[r * G + g] for r, wq in zip(interp_rows, interp_w))
            values[..., c] += x[g] @ u
    return linbtf.color.decode_rgb(values, meta["colorModel"], meta["channels"])


@pytest.mark.parametrize("precision", ["u16", "u8", "f16"])
def test_packed_layout_decodes_to_the_cpu_evaluation(leather, precision):
    btf, model = leather
    p = pack(model, precision=precision)
    assert p.basis.shape[1] == BASIS_WIDTH and p.basis.dtype == np.float16
    assert p.coef.dtype == {"u16": np.uint16, "u8": np.uint8, "f16": np.float16}[precision]
    assert p.coef.shape == (3 * 2, 6, 10, 4)  # 3 channels x ceil(7 / 4) layers
    light, view = direction(40, 70), direction(20, -100)
    rows, w = linbtf.render.pair_interpolator(model.sampling).weights(light, view)
    got = decode_packed(p, light, view, rows, w)
    want = texture(model, light, view)
    # Half-float basis: relative 2^-11 per entry; coefficients: half a step of their encoding.
    step = {"u16": 2.0**-16, "u8": 2.0**-8, "f16": 2.0**-11}[precision]
    rel = np.abs(got - want).max() / np.abs(want).max()
    assert rel < 20 * max(step, 2.0**-11), rel
    # Negative control: another pair's texture is far off.
    other = texture(model, direction(60, 0), view)
    assert np.abs(got - other).max() / np.abs(want).max() > 20 * rel


def test_pack_rejects_what_it_cannot_show(leather, small_sampling):
    btf, model = leather
    with pytest.raises(LinbtfError, match="precision"):
        pack(model, precision="u32")
    other = linbtf.synth.material("wood", (6, 10), sampling=small_sampling, rng=1).crop(0, 0, 5, 6)
    with pytest.raises(LinbtfError, match="does not match the model"):
        pack(model, reference=other)
    chroma = linbtf.LinearModel({"U/Y": model["U/Y"]}, model.sampling, model.shape, color_model="ubo2014")
    with pytest.raises(LinbtfError, match="decode"):
        pack(chroma)
    with pytest.raises(LinbtfError, match="give the rank"):
        write_viewer(btf, "unused")


def test_viewer_folder_is_self_contained(leather, tmp_path):
    btf, model = leather
    index, packed = write_viewer(btf, tmp_path / "v", rank=5, precision="u8")  # a BTF: its own reference
    html = index.read_text()
    assert packed.meta["rank"] == 5
    # Nothing fetched: modules are data: URLs in the import map, data are classic scripts.
    assert 'type="importmap"' in html and "http" not in html.split("<body")[0].replace("https://", "")
    scripts = sorted(p.name for p in (tmp_path / "v" / "data").iterdir())
    assert scripts == ["basis.js", "coef.js", "meta.js", "reference.js"]
    for name in scripts:
        assert f'src="data/{name}"' in html
    mode = (tmp_path / "v" / "data" / "coef.js").stat().st_mode & 0o777
    umask = os.umask(0)
    os.umask(umask)
    assert mode == 0o666 & ~umask
    # Rewriting without a reference removes the stale reference script.
    write_viewer(model, tmp_path / "v")
    assert not (tmp_path / "v" / "data" / "reference.js").exists()
    assert "reference.js" not in (tmp_path / "v" / "index.html").read_text()


def test_sizes_per_texel(leather):
    _, model = leather
    for precision, nbytes in (("u16", 2), ("u8", 1), ("f16", 2)):
        p = pack(model, precision=precision)
        assert p.bytes_per_texel()["coefficients"] == 3 * 8 * nbytes  # 7 components padded to 8


# -- Relight web format ---------------------------------------------------------------------------


def decode_relight(folder: Path) -> np.ndarray:
    """sRGB in [0, 1] per light, (L, h, w, 3), by the format's formula (relight-web-format.md)."""
    info = json.loads((folder / "info.json").read_text())
    P = info["nplanes"]
    nd = len(info["lights"]) // 3
    b = np.asarray(info["basis"], dtype=np.float64).reshape(P + 1, nd, 3)  # (p * ndim + l) * 3 + c
    mat = info["materials"][0]
    planes = [
        np.asarray(Image.open(folder / f"plane_{j}.jpg").convert("RGB"), dtype=np.float64) for j in range(-(-P // 3))
    ]
    q = np.concatenate(planes, axis=2)[..., :P]  # coefficient p in plane p // 3, channel p % 3
    coef = (q / 255.0 - np.asarray(mat["bias"])) * np.asarray(mat["scale"])
    eig = (b[1:] - 127.0) / np.asarray(mat["range"])[:, None, None]
    rgb = b[0][:, None, None, :] / 255.0 + np.einsum("hwp,plc->lhwc", coef, eig)
    return rgb


def psnr01(a, b):
    return float(10 * np.log10(1.0 / np.mean((np.asarray(a) - np.asarray(b)) ** 2)))


@needs_psm
def test_relight_format_on_psm_decodes_to_the_model(tmp_path):
    from linbtf.io import load_psm

    btf = load_psm(SHARED / "data" / "psm", "cat", masked=False).crop(96, 40, 320, 260)
    model = linbtf.fit(btf, 12)
    info_path = write_relight(model, tmp_path / "cat", planes=9)
    info = json.loads(info_path.read_text())
    assert (info["type"], info["colorspace"], info["format"], info["nplanes"]) == ("rbf", "mrgb", "jpg", 9)
    assert (info["width"], info["height"]) == (320, 260)
    assert len(info["basis"]) == (9 + 1) * 12 * 3 and all(0 <= v <= 255 for v in info["basis"])
    assert np.allclose(np.asarray(info["lights"]).reshape(12, 3), model.sampling.light)
    for key in ("range", "scale", "bias"):
        assert len(info["materials"][0][key]) == 9
    plane = Image.open(tmp_path / "cat" / "plane_0.jpg")
    assert plane.info.get("adobe_transform") == 0  # RGB JPEG, no YCbCr transform
    assert JpegImagePlugin.get_sampling(plane) == 0  # 4:4:4, no chroma subsampling
    decoded = decode_relight(tmp_path / "cat")
    exposure = info["linbtf"]["exposure"]
    assert exposure == linbtf.render.capture_exposure(model)  # the capture's one exposure, as export and the viewer
    want = np.stack(
        [srgb_encode(exposure * texture(model, model.sampling.light[i], model.sampling.view[i])) for i in range(12)]
    )
    assert psnr01(decoded, want) >= 35.0
    # Negative controls: the lights in the wrong order, and too few planes, are visibly worse.
    assert psnr01(decoded[::-1], want) < 30.0
    write_relight(model, tmp_path / "cat1", planes=1)
    assert psnr01(decode_relight(tmp_path / "cat1"), want) < psnr01(decoded, want) - 3


def test_relight_of_one_view_of_a_btf(leather, tmp_path):
    btf, model = leather
    with pytest.raises(LinbtfError, match="choose one with view"):
        write_relight(model, tmp_path / "r")
    with pytest.raises(LinbtfError, match="planes"):
        write_relight(model, tmp_path / "r", view=0, planes=3 * 19 + 1)
    write_relight(model, tmp_path / "r", view=4, planes=12, quality=100)
    info = json.loads((tmp_path / "r" / "info.json").read_text())
    view_rows = linbtf.render.pair_interpolator(model.sampling).view_rows[4]
    assert np.allclose(np.asarray(info["lights"]).reshape(-1, 3), model.sampling.light[view_rows])
    e = info["linbtf"]["exposure"]
    want = np.stack(
        [srgb_encode(e * texture(model, model.sampling.light[r], model.sampling.view[r])) for r in view_rows]
    )
    assert psnr01(decode_relight(tmp_path / "r"), want) >= 35.0


# -- command line and serving ---------------------------------------------------------------------


def run_cli(*args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "linbtf.cli", *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=300
    )


def test_cli_view_writes_and_refuses(leather, tmp_path):
    btf, model = leather
    linbtf.io.write(tmp_path / "leather.npz", btf)
    linbtf.io.write(tmp_path / "model.npz", model)
    r = run_cli("view", "leather.npz", cwd=tmp_path)
    assert r.returncode == 2 and "--rank" in r.stderr and "Traceback" not in r.stderr
    r = run_cli("view", "model.npz", "--planes", "3", cwd=tmp_path)
    assert r.returncode == 2 and "--planes does not apply to --format viewer" in r.stderr
    r = run_cli("view", "model.npz", "--format", "relight", "--reference", "leather.npz", cwd=tmp_path)
    assert r.returncode == 2 and "--reference does not apply" in r.stderr
    r = run_cli("view", "model.npz", "--port", "8000", cwd=tmp_path)
    assert r.returncode == 2 and "--port needs --serve" in r.stderr
    r = run_cli("view", "model.npz", "--rank", "3", "--reference", "leather.npz", "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["rank"] == 3 and (tmp_path / "model-viewer" / "data" / "reference.js").is_file()
    r = run_cli("view", "model.npz", "--format", "relight", "--view", "2", "--out", "rl", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "rl" / "info.json").is_file() and (tmp_path / "rl" / "plane_2.jpg").is_file()


def test_serve_over_http(leather, tmp_path):
    _, model = leather
    index, _ = write_viewer(model, tmp_path / "v")
    server = make_server(tmp_path / "v")
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        port = server.server_address[1]
        assert server.server_address[0] == "127.0.0.1"
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/index.html", timeout=10) as resp:
            assert resp.read() == index.read_bytes()
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/data/meta.js", timeout=10) as resp:
            assert resp.read().startswith(b"(window.LINBTF")
    finally:
        server.shutdown()
        server.server_close()
    with pytest.raises(LinbtfError, match="no index.html"):
        make_server(tmp_path)


def test_cli_serve_prints_the_address(leather, tmp_path):
    _, model = leather
    linbtf.io.write(tmp_path / "model.npz", model)
    proc = subprocess.Popen(
        [sys.executable, "-m", "linbtf.cli", "view", "model.npz", "--serve", "--json"],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        json.loads(proc.stdout.readline())
        line = proc.stdout.readline()
        assert line.startswith("serving http://127.0.0.1:"), line
        url = line.split()[1]
        with urllib.request.urlopen(url, timeout=10) as resp:
            assert b"linbtf viewer" in resp.read()
    finally:
        proc.terminate()
        proc.wait(timeout=30)
