"""Models and colour from the command line (issue 28, item 6).

``convert --rank`` truncates any model (or fits a BTF, or keeps a basis' leading vectors) into any
container, and ``--color-model`` changes the colour model of any BTF or model: between rgb and yuv
exactly on the factors (checked against the linear map applied to the input's reconstruction), to or
from ubo2014 by a refit that the output and --json name as such. ``export`` writes several lights in
one call, each image equal to the one a single-light export writes, every output checked first.
"""

import json

import numpy as np
import pytest

import linbtf
from linbtf.cli import main
from linbtf.color import RGB_TO_YUV, YUV_TO_RGB


def _run(capsys, argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def files(tmp_path_factory, small_sampling):
    d = tmp_path_factory.mktemp("models")
    btf = linbtf.synth.material("wood", 6, sampling=small_sampling, rng=5)
    linbtf.io.write(d / "w.npz", btf)
    model = linbtf.fit(btf, 32)
    linbtf.io.write(d / "m-r32.npz", model)
    linbtf.io.write(d / "m-r32.btf", model)
    linbtf.io.write(d / "rgb.npz", linbtf.fit(btf, 10, color_model="rgb"))
    linbtf.io.write(d / "b.npz", linbtf.basis.train([model], 20))
    return d


#: float32 factors: a reconstruction differs from its float64 value by a few units of eps times its size.
TOL = 50 * np.finfo(np.float32).eps


def _rel(a, b):
    return float(np.abs(np.asarray(a, np.float64) - b).max() / np.abs(b).max())


@pytest.mark.parametrize("ext", [".npz", ".zarr", ".btf"])
def test_convert_truncates_a_model_into_any_container(capsys, files, tmp_path, ext):
    out = tmp_path / f"m-r8{ext}"
    code, stdout, err = _run(capsys, ["convert", files / "m-r32.npz", out, "--rank", 8])
    assert code == 0, err
    assert "rank 8" in stdout
    got = linbtf.io.read(out, kind="model")
    want = linbtf.io.read(files / "m-r32.npz").truncate(8)
    assert got.ranks == {ch: 8 for ch in want.channel_names}
    tol = 2e-3 if ext == ".btf" else TOL  # .btf stores half floats
    assert _rel(got.reconstruct().data, want.reconstruct().data.astype(np.float64)) < tol


def test_convert_truncates_a_btf_file_and_a_basis(capsys, files, tmp_path):
    code, _, err = _run(capsys, ["convert", files / "m-r32.btf", tmp_path / "t.npz", "--rank", 3])
    assert code == 0, err
    assert linbtf.io.read(tmp_path / "t.npz").ranks == {"logY": 3, "U/Y": 3, "V/Y": 3}
    code, _, err = _run(capsys, ["convert", files / "b.npz", tmp_path / "b5.npz", "--rank", 5])
    assert code == 0, err
    got, ref = linbtf.io.read(tmp_path / "b5.npz"), linbtf.io.read(files / "b.npz")
    np.testing.assert_array_equal(got.U, ref.U[:, :5])


def test_convert_rank_out_of_range_is_refused(capsys, files, tmp_path):
    code, _, err = _run(capsys, ["convert", files / "m-r32.npz", tmp_path / "x.npz", "--rank", 33])
    assert code == 2
    assert err.startswith("linbtf convert: error:") and "1..32" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "x.npz").exists()


def test_convert_fits_a_btf_at_rank(capsys, files, tmp_path):
    code, stdout, err = _run(capsys, ["convert", files / "w.npz", tmp_path / "f.npz", "--rank", 4, "--json"])
    assert code == 0, err
    assert json.loads(stdout)["kind"] == "model"
    got = linbtf.io.read(tmp_path / "f.npz")
    btf = linbtf.io.read(files / "w.npz")
    ref = linbtf.fit(btf, 4, color_model=btf.color_model)
    assert _rel(got.reconstruct().data, ref.reconstruct().data.astype(np.float64)) < 1e-4


def test_rgb_to_yuv_is_exact_on_the_factors(capsys, files, tmp_path):
    code, stdout, err = _run(
        capsys, ["convert", files / "rgb.npz", tmp_path / "yuv.npz", "--color-model", "yuv", "--json"]
    )
    assert code == 0, err
    report = json.loads(stdout)
    assert report["color_model_change"]["how"] == "exact"
    rgb = linbtf.io.read(files / "rgb.npz").reconstruct().data.astype(np.float64)
    yuv = linbtf.io.read(tmp_path / "yuv.npz")
    assert yuv.color_model == "yuv" and yuv.meta["color_model_change"]["to"] == "yuv"
    want = np.einsum("ij,jnm->inm", RGB_TO_YUV, rgb)
    assert _rel(yuv.reconstruct().data, want) < TOL
    # negative control: the inverse matrix (a wrong transform) is far from it
    assert _rel(np.einsum("ij,jnm->inm", YUV_TO_RGB, rgb), want) > 1e-2
    # and back: the rgb reconstruction again
    code, _, err = _run(capsys, ["convert", tmp_path / "yuv.npz", tmp_path / "back.npz", "--color-model", "rgb"])
    assert code == 0, err
    assert _rel(linbtf.io.read(tmp_path / "back.npz").reconstruct().data, rgb) < TOL


def test_rgb_to_yuv_truncated_is_the_best_of_its_rank(capsys, files, tmp_path):
    code, _, err = _run(
        capsys, ["convert", files / "rgb.npz", tmp_path / "y4.npz", "--color-model", "yuv", "--rank", 4]
    )
    assert code == 0, err
    rgb = linbtf.io.read(files / "rgb.npz").reconstruct().data.astype(np.float64)
    want = np.einsum("ij,jnm->inm", RGB_TO_YUV, rgb)
    got = linbtf.io.read(tmp_path / "y4.npz")
    for i, ch in enumerate(("Y", "U", "V")):
        s = np.linalg.svd(want[i], compute_uv=False)
        best = np.sqrt((s[4:] ** 2).sum())  # Eckart-Young: the least error of any rank-4 model
        err4 = np.linalg.norm(got[ch].reconstruct().astype(np.float64) - want[i])
        assert err4 <= best * (1 + 1e-3) + TOL * np.linalg.norm(want[i])


def test_to_and_from_ubo2014_is_a_refit_and_says_so(capsys, files, tmp_path):
    code, stdout, err = _run(capsys, ["convert", files / "rgb.npz", tmp_path / "u.npz", "--color-model", "ubo2014"])
    assert code == 0, err
    assert "refitted from the reconstruction" in stdout
    model = linbtf.io.read(tmp_path / "u.npz")
    change = model.meta["color_model_change"]
    assert change["from"] == "rgb" and change["to"] == "ubo2014" and "refitted" in change["how"]
    assert model.ranks == {"logY": 10, "U/Y": 10, "V/Y": 10}  # default: the input's rank
    code, stdout, err = _run(
        capsys, ["convert", files / "rgb.npz", tmp_path / "u.btf", "--color-model", "ubo2014", "--rank", 36, "--json"]
    )
    assert code == 0, err
    assert json.loads(stdout)["color_model_change"]["how"] == "refit"
    # at full rank (36 texels) the refit reproduces the floored reconstruction in log Y to half precision
    rec, _ = linbtf.io.read(files / "rgb.npz").reconstruct().floor_negative_radiance()
    want = rec.to_color_model("ubo2014").data.astype(np.float64)
    got = linbtf.io.read(tmp_path / "u.btf", kind="model").reconstruct().data
    assert _rel(got[0], want[0]) < 5e-3


def test_convert_colour_of_a_btf_into_npz(capsys, files, tmp_path):
    code, stdout, err = _run(capsys, ["convert", files / "w.npz", tmp_path / "y.npz", "--color-model", "yuv"])
    assert code == 0, err
    assert "the values converted" in stdout
    btf = linbtf.io.read(files / "w.npz")
    got = linbtf.io.read(tmp_path / "y.npz")
    np.testing.assert_allclose(got.data, btf.to_color_model("yuv").data, rtol=0, atol=0)


def test_colour_of_a_basis_is_refused_before_work(capsys, files, tmp_path):
    code, _, err = _run(capsys, ["convert", files / "b.npz", tmp_path / "x.npz", "--color-model", "rgb"])
    assert code == 2 and "basis holds one channel" in err
    assert not (tmp_path / "x.npz").exists()


# -- export of several lights -------------------------------------------------------------------------


def test_export_several_lights(capsys, files, tmp_path):
    lights = ["0", "30,90", "3"]
    argv = ["export", files / "m-r32.npz", "-o", tmp_path / "lit.png", "--exposure", 2.0]
    for light in lights:
        argv += ["--light", light]
    code, _, err = _run(capsys, argv)
    assert code == 0, err
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["lit-0.png", "lit-1.png", "lit-2.png"]
    for i, light in enumerate(lights):  # each image is the one a single-light export writes
        one = tmp_path / "single" / f"{i}.png"
        one.parent.mkdir(exist_ok=True)
        code, _, err = _run(capsys, ["export", files / "m-r32.npz", "-o", one, "--exposure", 2.0, "--light", light])
        assert code == 0, err
        assert one.read_bytes() == (tmp_path / f"lit-{i}.png").read_bytes()
    assert (tmp_path / "lit-0.png").read_bytes() != (tmp_path / "lit-1.png").read_bytes()  # the check can fail


def test_export_several_lights_pattern_and_one_exposure(capsys, files, tmp_path):
    code, stdout, err = _run(
        capsys, ["export", files / "m-r32.npz", "-o", tmp_path / "a{i}b.png", "--light", "0", "--light", "2", "--json"]
    )
    assert code == 0, err
    images = json.loads(stdout)["images"]
    assert [i["path"] for i in images] == [str(tmp_path / "a0b.png"), str(tmp_path / "a1b.png")]
    assert len({i["exposure"] for i in images}) == 1


def test_export_several_lights_checks_every_output_first(capsys, files, tmp_path):
    (tmp_path / "lit-1.png").write_bytes(b"mine")
    code, _, err = _run(
        capsys, ["export", files / "m-r32.npz", "-o", tmp_path / "lit.png", "--light", "0", "--light", "1"]
    )
    assert code == 2 and "lit-1.png" in err and "exists" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lit-1.png"]  # lit-0.png not written either
    code, _, err = _run(capsys, ["export", files / "m-r32.npz", "-o", tmp_path / "dir", "--light", "0", "--light", "1"])
    assert code == 2 and "image files" in err


def test_synth_into_btf_beyond_full_rank_is_refused_before_the_render(capsys, tmp_path, monkeypatch):
    """A .btf of synth is a full-rank fit (at most 1024 components): 64 x 64 texels are refused at once,
    not after the render (synth.material must not be called); 4 x 4 texels are written (control)."""
    real = linbtf.synth.material

    def no_render(*a, **k):
        raise AssertionError("rendered before the refusal")

    monkeypatch.setattr(linbtf.synth, "material", no_render)
    code, _, err = _run(capsys, ["synth", "wood", "--size", 64, "-o", tmp_path / "x.btf"])
    assert code == 2 and "full-rank" in err and "4096" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "x.btf").exists()
    monkeypatch.setattr(linbtf.synth, "material", real)
    code, _, err = _run(capsys, ["synth", "wood", "--size", 4, "--sampling", "ubo2003", "-o", tmp_path / "x.btf", "-q"])
    assert code == 0, err
    assert linbtf.io.read(tmp_path / "x.btf", kind="model").ranks == {"R": 16, "G": 16, "B": 16}
