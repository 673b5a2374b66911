"""linbtf.workflows.export and `linbtf export`: images read back against the data they came from."""

import json

import numpy as np
import pytest
from PIL import Image

import linbtf
from linbtf.cli import main
from linbtf.color import srgb_encode
from linbtf.errors import LinbtfError
from linbtf.io.images import read_image
from linbtf.workflows import export


@pytest.fixture(scope="module")
def btf(small_sampling):
    rng = np.random.default_rng(5)
    return linbtf.Btf(rng.uniform(0.01, 0.8, (3, small_sampling.n, 4 * 6)), small_sampling, (4, 6), name="r")


def test_png_of_a_measured_pair_is_its_srgb_codes(tmp_path, btf):
    out = export(btf, tmp_path / "t.png", light=2, view=1, exposure=1.5)
    e = out.images[0]
    row = 2 + btf.sampling.grid[0] * 1
    assert e["method"] == "measured" and e["rows"] == [row] and e["exposure"] == 1.5
    codes = np.asarray(Image.open(tmp_path / "t.png"))
    expect = np.rint(srgb_encode(btf.texture(row).astype(np.float64) * 1.5) * 255)
    assert np.array_equal(codes, expect)


def test_exr_is_linear_float(tmp_path, btf):
    pytest.importorskip("OpenEXR", reason="the optional extra 'hdr' (pip install 'linbtf[hdr]')")
    export(btf, tmp_path / "t.exr", light=5, view=0)
    rgb, _, enc = read_image(tmp_path / "t.exr")
    assert enc == "float-exr"
    np.testing.assert_array_equal(rgb, btf.texture(5))


def test_interpolated_direction_is_the_weighted_rows(tmp_path, btf):
    pytest.importorskip("OpenEXR", reason="the optional extra 'hdr' (pip install 'linbtf[hdr]')")
    light = np.array([0.2, 0.1, 0.95])
    light /= np.linalg.norm(light)
    e = export(btf, tmp_path / "i.exr", light=light, view=0).images[0]
    assert e["method"] == "interpolated" and len(e["rows"]) >= 2
    assert sum(e["weights"]) == pytest.approx(1.0)
    expect = sum(w * btf.texture(r).astype(np.float64) for r, w in zip(e["rows"], e["weights"]))
    rgb, _, _ = read_image(tmp_path / "i.exr")
    np.testing.assert_allclose(rgb, expect, rtol=1e-5)
    n = export(btf, tmp_path / "n.exr", light=light, view=0, method="nearest").images[0]
    assert n["method"] == "nearest" and len(n["rows"]) == 1 and n["rows"][0] in e["rows"]


def test_model_at_a_rank(tmp_path, btf):
    pytest.importorskip("OpenEXR", reason="the optional extra 'hdr' (pip install 'linbtf[hdr]')")
    model = linbtf.fit(btf, 6, color_model="rgb", method="exact")
    export(model, tmp_path / "m.exr", light=3, view=2, rank=2)
    rgb, _, _ = read_image(tmp_path / "m.exr")
    row = 3 + btf.sampling.grid[0] * 2
    expect = np.moveaxis(model.truncate(2).reconstruct().data[:, row].reshape(3, 4, 6), 0, -1)
    np.testing.assert_allclose(rgb, np.maximum(expect, 0), rtol=1e-4, atol=1e-6)
    with pytest.raises(LinbtfError, match="rank"):
        export(btf, tmp_path / "x.png", rank=2)


def test_masked_data_back_in_its_image(tmp_path, small_sampling):
    pytest.importorskip("OpenEXR", reason="the optional extra 'hdr' (pip install 'linbtf[hdr]')")
    pixels = np.array([0, 3, 4, 9])
    rng = np.random.default_rng(0)
    b = linbtf.Btf(
        rng.uniform(0.1, 1, (3, small_sampling.n, 4)),
        small_sampling,
        (1, 4),
        meta={"pixels": pixels, "image_shape": [3, 4]},
    )
    export(b, tmp_path / "m.exr", light=0, view=0)
    rgb, _, _ = read_image(tmp_path / "m.exr")
    assert rgb.shape == (3, 4, 3)
    flat = rgb.reshape(-1, 3)
    np.testing.assert_array_equal(flat[pixels], b.data[:, 0].T)
    assert not np.delete(flat, pixels, axis=0).any()


def test_folder_of_one_view_shares_one_exposure(tmp_path, btf, capsys):
    f = tmp_path / "b.npz"
    linbtf.io.write(f, btf)
    assert main(["export", str(f), "-o", str(tmp_path / "dir"), "--view", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    nl = btf.sampling.grid[0]
    assert len(out["images"]) == nl and len({i["exposure"] for i in out["images"]}) == 1
    assert sorted(p.name for p in (tmp_path / "dir").iterdir())[0] == f"row{nl:05d}.png"
    assert main(["export", str(f), "-o", str(tmp_path / "a.png"), "--light", "30,0"]) == 0
    assert "interpolated" in capsys.readouterr().out
    assert main(["export", str(f), "-o", str(tmp_path / "a.png"), "--light", "abc"]) == 2
    assert main(["export", str(f), "-o", str(tmp_path / "a.exr"), "--exposure", "2"]) == 2


def test_refusals_say_what_kind(tmp_path, btf):
    """Options that do not apply are ArgumentError, channels without colour a ColorError, indices out of
    range a ShapeError; nothing is written for a refused call."""
    from linbtf.errors import ArgumentError, ColorError, ShapeError

    cases = [
        (dict(rank=2), ArgumentError, "--rank applies to a model"),
        (dict(method="cubic"), ArgumentError, "method must be one of"),
        (dict(exposure=-1.0), ArgumentError, "exposure must be a positive number"),
        (dict(light=10**6, view=0), ShapeError, "light index"),
    ]
    for kwargs, kind, message in cases:
        with pytest.raises(kind, match=message):
            export(btf, tmp_path / "x.png", **kwargs)
    with pytest.raises(ArgumentError, match="--exposure applies to PNG"):
        export(btf, tmp_path / "x.exr", exposure=2.0)
    with pytest.raises(ColorError, match="custom channels have no colour"):
        export(btf.select_channels(["G"]), tmp_path / "x.png")
    assert list(tmp_path.iterdir()) == []
    export(btf, tmp_path / "ok.png", exposure=2.0)  # negative control: the same call, valid
    assert (tmp_path / "ok.png").is_file()
