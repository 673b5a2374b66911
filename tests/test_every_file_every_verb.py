"""Every container linbtf writes through every verb that reads: .npz, .zarr, .btf (single and half at
reduced rank) and imported photographs, through info, fit, basis train/project, sparse, multiplex,
export, compare and convert; one colour-model default whatever the container; metadata that survives
.npz -> .btf -> .npz."""

import contextlib
import io as _io
import json

import numpy as np
import pytest
from PIL import Image

import linbtf
from linbtf.cli import main
from linbtf.sampling import dome2

CONTAINERS = ("npz", "zarr", "btf-single", "btf-half", "photos")


def _run(*argv):
    out, err = _io.StringIO(), _io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main([str(a) for a in argv])
        except SystemExit as exc:
            code = exc.code
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("matrix")
    btf = linbtf.synth.material("wood", 6, sampling=dome2(1), rng=0)
    paths = {"npz": d / "a.npz", "zarr": d / "a.zarr", "btf-single": d / "a32.btf", "btf-half": d / "a16.btf"}
    linbtf.io.write(paths["npz"], btf)
    linbtf.io.write(paths["zarr"], btf)
    for key, dtype in (("btf-single", "single"), ("btf-half", "half")):
        # RGB at rank 8: a lossy model that decodes to small negative values (the repro).
        assert _run("convert", paths["npz"], paths[key], "--rank", "8", "--dtype", dtype, "-q")[0] == 0
    photos = d / "photos"
    photos.mkdir()
    rng = np.random.default_rng(1)
    lights = np.array([[0, 0, 1], [0.5, 0, 0.8], [0, 0.5, 0.8], [-0.5, 0, 0.8], [0, -0.5, 0.8], [0.3, 0.3, 0.9]])
    np.savetxt(photos / "light_directions.txt", lights)
    for i in range(len(lights)):
        Image.fromarray(rng.integers(20, 230, (5, 7, 3), dtype=np.uint8)).save(photos / f"{i:02d}.png")
    paths["photos"] = d / "photos.npz"
    assert _run("import", photos, "-o", paths["photos"], "-q")[0] == 0
    return d, btf, paths


@pytest.mark.parametrize("kind", CONTAINERS)
def test_info_states_sampling_channels_and_colour_model(files, kind):
    _, _, paths = files
    code, out, err = _run("info", paths[kind], "--json")
    assert code == 0, err
    info = json.loads(out)
    assert {"sampling", "channels", "color_model", "kind", "name", "container"} <= set(info)
    assert info["color_model"] in linbtf.color.COLOR_MODELS and info["channels"]
    assert info["sampling"]["angle_pairs"] == (6 if kind == "photos" else 2178)


@pytest.mark.parametrize("kind", CONTAINERS)
def test_fit_one_colour_model_default(files, kind):
    _, _, paths = files
    code, out, err = _run("fit", paths[kind], "--rank", "3", "--json", "-q")
    assert code == 0, err
    res = json.loads(out)
    assert res["color_model"] == "ubo2014" and list(res["relative_error"]) == ["logY", "U/Y", "V/Y"]
    if kind.startswith("btf"):
        assert "floored at 0" in err  # the lossy model's negatives: floored, counted, reported


@pytest.mark.parametrize("kind", CONTAINERS)
def test_basis_train_project_export_compare_convert(files, kind):
    d, btf, paths = files
    f = paths[kind]
    basis = d / f"basis-{kind}.npz"
    assert _run("basis", "train", f, "--basis-size", "2", "--rank", "4", "-o", basis, "-q")[0] == 0
    code, out, err = _run("basis", "project", f, "--basis", basis, "--json")
    assert code == 0, err
    assert 0 <= json.loads(out)["relative_error"] < 1
    png = d / f"x-{kind}.png"
    code, out, err = _run("export", f, "-o", png, "--light", "1", "--view", "0")
    assert code == 0, err
    im = np.asarray(Image.open(png))
    assert im.shape == ((5, 7, 3) if kind == "photos" else (6, 6, 3)) and im.max() > 0
    ref = paths["photos"] if kind == "photos" else paths["npz"]
    code, out, err = _run("compare", ref, f, "--json")
    assert code == 0, err
    rel = json.loads(out)["relative_error"]["RGB"]
    if kind in ("npz", "zarr", "photos"):
        assert rel == 0.0  # the same values in another container
    else:
        assert 0 < rel < 0.2  # a rank-8 model of them
    for target in ("back.npz", "back.zarr", "back.btf"):
        extra = ("--rank", "2") if target.endswith(".btf") else ()
        code, out, err = _run("convert", f, d / f"{kind}-{target}", *extra, "-q")
        assert code == 0, (target, err)


@pytest.mark.parametrize("kind", CONTAINERS)
def test_sparse_and_multiplex(files, kind):
    d, _, paths = files
    f = paths[kind]
    basis = d / f"sb-{kind}.npz"
    assert _run("basis", "train", f, "--basis-size", "2", "--rank", "4", "-o", basis, "-q")[0] == 0
    plan = d / f"plan-{kind}.json"
    code, _, err = _run("sparse", "plan", "--basis", basis, "--budget", "3", "-o", plan, "-q")
    assert code == 0, err
    code, _, err = _run(
        "sparse",
        "reconstruct",
        "--plan",
        plan,
        "--basis",
        basis,
        "--measured",
        f,
        "--method",
        "naive",
        "-o",
        d / f"rec-{kind}.npz",
    )
    assert code == 0, err
    code, out, err = _run("multiplex", "simulate", f, "-o", d / f"cap-{kind}.npz", "--scale", "0.2", "-q", "--json")
    assert code == 0, err
    assert json.loads(out)["lights"] == (6 if kind == "photos" else 198)


def test_metadata_survives_npz_btf_npz(files):
    d, btf, paths = files
    back = d / "meta-back.npz"
    assert _run("convert", paths["btf-half"], back, "-q")[0] == 0
    b = linbtf.io.read(back)
    assert b.name == btf.name and b.sampling.name == btf.sampling.name
    for key in ("kind", "seed", "generator"):
        assert b.meta[key] == btf.meta[key]
    # Imported photographs keep their image layout through .btf, so exports go back into the image.
    pb = d / "photos.btf"
    assert _run("convert", paths["photos"], pb, "--rank", "3", "-q")[0] == 0
    model = linbtf.io.read(pb, kind="model")
    src = linbtf.io.read(paths["photos"])
    assert model.meta["layout"] == src.meta["layout"] == "photometric-stereo"
    assert model.sampling.name == src.sampling.name
    # Negative control: a file linbtf did not write has no such fields; the stem names it.
    from linbtf.io.ubo.layout import linbtf_fields

    assert linbtf_fields("<other/>") == {}


# -- the RTI community's files: written by export/view, read by every verb that takes a BTF ----------

RTI_KINDS = ("ptm", "ptm-lrgb", "rti", "relight")


@pytest.fixture(scope="module")
def rti_files(tmp_path_factory):
    from linbtf.sampling import Sampling

    d = tmp_path_factory.mktemp("rti-matrix")
    theta = np.radians([0, 25, 25, 25, 25, 25, 50, 50, 50, 50, 50, 50])
    phi = np.radians([0, 0, 72, 144, 216, 288, 30, 90, 150, 210, 270, 330])
    L = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], axis=1)
    s = Sampling(L, np.tile([0.0, 0.0, 1.0], (len(L), 1)), grid=(len(L), 1), name="rti-12")
    src = d / "m.npz"
    linbtf.io.write(src, linbtf.fit(linbtf.synth.material("wood", (6, 8), sampling=s, rng=2), 4))
    paths = {}
    for kind in RTI_KINDS[:3]:
        paths[kind] = d / (f"{kind}.rti" if kind == "rti" else f"{kind}.ptm")
        code, _, err = _run("export", src, "-o", paths[kind], "--format", kind, "-q")
        assert code == 0, err
    paths["relight"] = d / "relight"
    code, _, err = _run("view", src, "--format", "relight", "--out", paths["relight"], "--method", "smooth", "-q")
    assert code == 0, err
    return d, paths


@pytest.mark.parametrize("kind", RTI_KINDS)
def test_rti_files_through_every_verb(rti_files, kind):
    d, paths = rti_files
    f = paths[kind]
    code, out, err = _run("info", f, "--json")
    assert code == 0, err
    info = json.loads(out)
    # a .ptm/.rti is sampled on the 91-light dome; a Relight folder at its own basis samples (the 12 measured
    # lights and, where they are sparse, the rbf fit's added ones)
    own = len(json.loads((f / "info.json").read_text())["lights"]) // 3 if kind == "relight" else 91
    assert info["color_model"] == "rgb" and info["sampling"]["angle_pairs"] == own and own >= 12
    code, out, err = _run("fit", f, "--rank", "3", "--json", "-q")
    assert code == 0, err
    png = d / f"x-{kind}.png"
    code, out, err = _run("export", f, "-o", png, "--light", "0.2,0.1,0.97", "--view", "0")
    assert code == 0, err
    assert np.asarray(Image.open(png)).shape == (6, 8, 3)
    code, out, err = _run("view", f, "--rank", "3", "--out", d / f"viewer-{kind}", "-q")
    assert code == 0, err
    code, out, err = _run("compare", f, f, "--json")
    assert code == 0, err
    assert json.loads(out)["relative_error"]["RGB"] == 0.0
    basis = d / f"basis-{kind}.npz"
    assert _run("basis", "train", f, "--basis-size", "2", "--rank", "3", "-o", basis, "-q")[0] == 0
    code, _, err = _run("convert", f, d / f"{kind}-back.npz", "-q")
    assert code == 0, err
    # and back out to the RTI formats from what was read
    code, _, err = _run("export", d / f"{kind}-back.npz", "-o", d / f"{kind}-again.rti", "--format", "rti", "-q")
    assert code == 0, err


@pytest.fixture(scope="module")
def capture_files(files):
    """What ``multiplex simulate`` and ``multiplex demux`` write, from the .npz BTF."""
    d, _, paths = files
    cap, dem = d / "cap.npz", d / "dem.npz"
    assert _run("multiplex", "simulate", paths["npz"], "-o", cap, "--scale", "0.2", "-q")[0] == 0
    assert _run("multiplex", "demux", cap, "-o", dem, "-q")[0] == 0
    return d, cap, dem


def test_capture_files_through_info(capture_files):
    _, cap, dem = capture_files
    code, out, err = _run("info", cap, "--json")
    assert code == 0, err
    info = json.loads(out)
    assert info["kind"] == "captures" and (info["lights"], info["views"], info["texels"]) == (198, 1 * 11, 36)
    assert info["channel"] == "Y" and info["noise_free_images"] and info["sampling"]["angle_pairs"] == 2178
    code, out, err = _run("info", dem, "--json")
    assert code == 0, err
    info = json.loads(out)
    assert info["kind"] == "BTF" and info["measured_channel"] == "Y" and info["color_model"] == "yuv"


def test_capture_files_through_export_view_compare(capture_files):
    d, cap, dem = capture_files
    # export: the demultiplexed images are grey (Y with zero chroma); the captures are refused with the fix
    png = d / "dem.png"
    code, _, err = _run("export", dem, "-o", png, "--light", "1", "--view", "0", "--exposure", "1")
    assert code == 0, err
    im = np.asarray(Image.open(png)).astype(int)
    assert im.shape == (6, 6, 3) and np.abs(im[..., 0] - im[..., 2]).max() <= 1 and im.max() > 0
    code, _, err = _run("export", cap, "-o", d / "cap.png", "--light", "1", "--view", "0")
    assert code == 2 and "multiplex demux" in err and len(err.strip().splitlines()) == 1
    # view: the demultiplexed images as any BTF; the captures refused, one line
    code, out, err = _run("view", dem, "--out", d / "dem-viewer", "--rank", "2", "-q", "--json")
    assert code == 0, err
    assert (d / "dem-viewer" / "index.html").is_file()
    code, _, err = _run("view", cap, "--out", d / "cap-viewer", "--rank", "2", "-q")
    assert code == 2 and "multiplex demux" in err and not (d / "cap-viewer").exists()
    # compare: the captures' noise-free images as the reference, the demultiplexed images as the candidate;
    # the error recomputed from the arrays (grey RGB: each channel is Y; negative noise floored at 0)
    code, out, err = _run("compare", cap, dem, "--json")
    assert code == 0, err
    got = json.loads(out)["relative_error"]["RGB"]
    c = linbtf.io.read_captures(cap)
    T = c.truth.transpose(1, 0, 2).reshape(-1, c.m).astype(np.float64)
    D = np.maximum(linbtf.io.read_captures(dem).images.astype(np.float64), 0)
    assert got == pytest.approx(np.linalg.norm(D - T) / np.linalg.norm(T), rel=1e-4)
    assert got > 0.01  # noise was there to measure (the control: the same file against itself is 0)
    code, out, err = _run("compare", dem, dem, "--json")
    assert code == 0 and json.loads(out)["relative_error"]["RGB"] == 0.0
    # the captures as the candidate: refused with the fix, one line
    code, _, err = _run("compare", dem, cap)
    assert code == 2 and "multiplex demux" in err


def test_capture_files_through_fit_and_convert(capture_files):
    d, cap, dem = capture_files
    code, out, err = _run("fit", dem, "--rank", "2", "--color-model", "yuv", "--json", "-q")
    assert code == 0, err
    assert "floored at 0" in err  # the demultiplexing noise's negatives: floored, counted, reported
    code, _, err = _run("convert", dem, d / "dem.zarr", "-q")
    assert code == 0, err
    code, _, err = _run("convert", cap, d / "cap.zarr", "-q")
    assert code == 2 and "multiplex demux" in err
