"""One automatic exposure per capture: export, the viewer and the Relight export agree.

The reference is the rule written out directly: 1 / the 99.5th percentile of the capture's linear RGB
over every measured image (the captures here are small enough that the rule's even spread takes
every row and texel).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

import linbtf
from linbtf.cli import main
from linbtf.color import srgb_encode
from linbtf.render import capture_exposure, texture
from linbtf.render.exposure import MAX_ROWS, MAX_TEXELS
from linbtf.sampling import Sampling
from linbtf.view import pack, write_relight
from linbtf.workflows import export


@pytest.fixture(scope="module")
def capture():
    """A photograph-like capture: one view, 24 lights on two rings, 9 x 11 pixels (all of it under the caps)."""
    theta = np.radians(np.r_[np.full(12, 30.0), np.full(12, 60.0)])
    phi = np.radians(np.r_[np.arange(12) * 30.0, np.arange(12) * 30.0 + 15])
    s = Sampling.from_angles(theta, phi, np.zeros(24), np.zeros(24), name="dome24")
    rng = np.random.default_rng(4)
    albedo = rng.uniform(0.05, 0.9, (3, 1, 9 * 11))
    data = albedo * np.maximum(s.light[:, 2], 0)[None, :, None] * rng.uniform(0.8, 1.2, (1, 24, 1))
    btf = linbtf.Btf(data.astype(np.float32), s, (9, 11), name="cap")
    assert s.n <= MAX_ROWS and 9 * 11 <= MAX_TEXELS
    return btf, linbtf.fit(btf, 6, color_model="rgb")


def reference_exposure(rgb) -> float:
    return 1.0 / float(np.percentile(np.asarray(rgb, np.float64), 99.5))


def test_the_rule_on_a_btf_and_a_model(capture):
    btf, model = capture
    assert capture_exposure(btf) == pytest.approx(reference_exposure(btf.data), rel=1e-12)
    every = np.stack([texture(model, model.sampling.light[r], model.sampling.view[r]) for r in range(model.sampling.n)])
    assert capture_exposure(model) == pytest.approx(reference_exposure(every), rel=1e-9)
    # Negative control: the rule follows the data (twice as bright: half the exposure), not a constant.
    brighter = linbtf.Btf(btf.data * 2, btf.sampling, btf.shape)
    assert capture_exposure(brighter) == pytest.approx(capture_exposure(btf) / 2, rel=1e-6)
    black = linbtf.Btf(np.zeros_like(btf.data), btf.sampling, btf.shape)
    assert capture_exposure(black) == 1.0


def test_six_exports_at_different_lights_share_the_capture_exposure(capture, tmp_path):
    _, model = capture
    want = capture_exposure(model)
    lights = [0, 5, 17, (0.3, 0.1, 0.95), (-0.5, 0.5, 0.7), (0.0, 0.0, 1.0)]  # measured, between, outside the hull
    seen = []
    for k, light in enumerate(lights):
        path = tmp_path / f"e{k}.png"
        light = light if isinstance(light, int) else np.asarray(light) / np.linalg.norm(light)
        e = export(model, path, light=light, view=0 if isinstance(light, int) else (0.0, 0.0, 1.0)).images[0]
        assert e["exposure_auto"]
        seen.append(e["exposure"])
        codes = np.asarray(Image.open(path)).astype(np.float64)
        tex = texture(model, e["light"], e["view"], method="nearest" if isinstance(lights[k], int) else "interpolate")
        assert np.abs(codes - np.rint(255 * srgb_encode(np.maximum(tex, 0) * want))).max() <= 1
    assert len(set(seen)) == 1 and seen[0] == pytest.approx(want, rel=1e-12)
    # Negative control: each image's own percentile (the old rule) would differ from light to light.
    own = {
        round(reference_exposure(texture(model, model.sampling.light[r], model.sampling.view[r])), 6)
        for r in (0, 5, 17)
    }
    assert len(own) > 1


def test_viewer_relight_and_export_report_the_same(capture, tmp_path, capsys):
    _, model = capture
    viewer = pack(model).meta["defaults"]["exposure"]
    info = json.loads(write_relight(model, tmp_path / "r", planes=6).read_text())
    f = tmp_path / "m.npz"
    linbtf.io.write(f, model)
    assert main(["export", str(f), "-o", str(tmp_path / "dir"), "--json"]) == 0
    exported = {i["exposure"] for i in json.loads(capsys.readouterr().out)["images"]}
    assert len(exported) == 1
    assert viewer == pytest.approx(info["linbtf"]["exposure"], rel=1e-6)
    exported = exported.pop()
    assert viewer == pytest.approx(exported, rel=1e-6)  # the file round trip is float32
    # The command line reports it: `linbtf view` (both formats, at a lower rank too) says the exposure export used.
    for fmt in ("viewer", "relight"):
        for rank in ([], ["--rank", "2"]):
            out = tmp_path / f"{fmt}{len(rank)}"
            assert main(["view", str(f), "--format", fmt, "--out", str(out), "--json", *rank]) == 0
            assert json.loads(capsys.readouterr().out)["exposure"] == pytest.approx(exported, rel=1e-12)
    # A BTF file: its measurements set the exposure, for export and for the viewer of the model fitted from it.
    b = tmp_path / "b.npz"
    linbtf.io.write(b, capture[0])
    assert main(["export", str(b), "-o", str(tmp_path / "b.png"), "--json"]) == 0
    from_btf = json.loads(capsys.readouterr().out)["images"][0]["exposure"]
    assert main(["view", str(b), "--rank", "3", "--out", str(tmp_path / "bv"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["exposure"] == pytest.approx(from_btf, rel=1e-12)
    assert from_btf != pytest.approx(exported, rel=1e-9)  # control: a model's reconstruction is not its BTF


def test_compare_maps_take_a_shared_vmax(capture, tmp_path, capsys):
    btf, model = capture
    a, b = tmp_path / "b.npz", tmp_path / "m.npz"
    linbtf.io.write(a, btf)
    linbtf.io.write(b, model)
    assert main(["compare", str(a), str(b), "-o", str(tmp_path / "maps"), "--vmax", "0.05", "-q"]) == 0
    assert main(["compare", str(a), str(b), "--vmax", "0.05"]) == 2  # no maps to scale
    assert "needs -o" in capsys.readouterr().err
    assert main(["compare", str(a), str(b), "-o", str(tmp_path / "m2"), "--vmax", "-1"]) == 2
    assert "--vmax" in capsys.readouterr().err
    # The scale is the one given: the figure's colour bar ends at vmax.
    res = linbtf.workflows.compare(a, b)
    from linbtf.workflows.comparison import error_map_figure
    from linbtf.workflows.layout import to_image

    fig = error_map_figure(to_image(res.texel_errors.astype(float), res.layout, fill=np.nan), "e", vmax=0.05)
    assert fig.axes[0].images[0].get_clim() == (0.0, 0.05)
    fig = error_map_figure(to_image(res.texel_errors.astype(float), res.layout, fill=np.nan), "e")
    assert fig.axes[0].images[0].get_clim()[1] != 0.05  # control: its own percentile otherwise
