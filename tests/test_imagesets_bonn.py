"""The Bonn database's own names and encodings (issue 26, item 2): running-number prefixes, per-view folders,
and ``--encoding srgb|gamma2.2|linear`` on every verb that reads an image set (and ``import``)."""

import io as _io
import json
import zipfile

import numpy as np
import pytest
from PIL import Image

import linbtf
from linbtf.cli import build_parser, main
from linbtf.color import srgb_decode
from linbtf.errors import FormatError
from linbtf.io.imagesets import read_image_set
from linbtf.sampling import spherical_to_cartesian

H, W = 3, 4
LIGHTS = [(0, 0), (30, 90)]
VIEWS = [(0, 0), (30, 30)]


def _codes():
    rng = np.random.default_rng(11)
    return {(lt, v): rng.integers(1, 255, size=(H, W, 3), dtype=np.uint8) for v in VIEWS for lt in LIGHTS}


def _png(rgb) -> bytes:
    buf = _io.BytesIO()
    Image.fromarray(rgb).save(buf, format="PNG")
    return buf.getvalue()


def _bonn_name(i, lt, v, per_view_only_light=False):
    folder = f"UBO2003/MANYFILES/tv{v[0]:03d}_pv{v[1]:03d}"
    if per_view_only_light:
        return f"{folder}/tl{lt[0]:03d} pl{lt[1]:03d}.png"
    return f"{folder}/{i:05d} tl{lt[0]:03d} pl{lt[1]:03d} tv{v[0]:03d} pv{v[1]:03d}.png"


def _zip(path, codes, **kw):
    with zipfile.ZipFile(path, "w") as z:
        for i, ((lt, v), c) in enumerate(codes.items()):
            z.writestr(_bonn_name(i + 8, lt, v, **kw), _png(c))
    return path


def _expected(codes, decode):
    """Rows light fastest, lights and views ascending (theta, phi): the module's order, by hand."""
    rows = [codes[(lt, v)] for v in sorted(VIEWS) for lt in sorted(LIGHTS)]
    return np.stack([decode(r.reshape(-1, 3).astype(np.float64) / 255.0).T for r in rows], axis=1)


def test_a_zip_named_as_the_bonn_database_names_its_files(tmp_path):
    codes = _codes()
    btf = linbtf.io.read(_zip(tmp_path / "ubo.zip", codes))
    assert btf.n == 4 and btf.shape == (H, W) and btf.meta["encoding"] == "srgb-8bit"
    np.testing.assert_allclose(btf.data, _expected(codes, srgb_decode), rtol=1e-6)
    rad = np.deg2rad
    np.testing.assert_allclose(btf.sampling.light[1], spherical_to_cartesian(rad(30), rad(90)), atol=1e-12)
    np.testing.assert_allclose(btf.sampling.view[2], spherical_to_cartesian(rad(30), rad(30)), atol=1e-12)


def test_per_view_folders_whose_files_name_the_light(tmp_path):
    codes = _codes()
    root = tmp_path / "set"
    for i, ((lt, v), c) in enumerate(codes.items()):
        p = root / _bonn_name(i, lt, v, per_view_only_light=True)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(_png(c))
    btf = read_image_set(root)
    np.testing.assert_allclose(btf.data, _expected(codes, srgb_decode), rtol=1e-6)
    # Negative controls: a file whose name states another view than its folder; names that are no angles.
    (root / "UBO2003/MANYFILES/tv000_pv000/00001 tl000 pl000 tv030 pv030.png").write_bytes(
        _png(codes[LIGHTS[0], VIEWS[0]])
    )
    with pytest.raises(FormatError, match=r"names view tv030 pv030 inside the folder of view 'tv000_pv000'"):
        read_image_set(root)
    with zipfile.ZipFile(tmp_path / "junk.zip", "w") as z:
        z.writestr("photos/00008 holiday.png", _png(codes[LIGHTS[0], VIEWS[0]]))
    with pytest.raises(FormatError, match="neither a linbtf .npz nor an image set"):
        linbtf.io.read(tmp_path / "junk.zip")


@pytest.mark.parametrize(
    "encoding, decode",
    [(None, srgb_decode), ("srgb", srgb_decode), ("gamma2.2", lambda x: x**2.2), ("linear", lambda x: x)],
)
def test_convert_encoding(tmp_path, encoding, decode, capsys):
    codes = _codes()
    z = _zip(tmp_path / "ubo.zip", codes)
    extra = [] if encoding is None else ["--encoding", encoding]
    assert main(["convert", str(z), str(tmp_path / "o.npz"), "-q", *extra]) == 0
    got = linbtf.io.read(tmp_path / "o.npz")
    np.testing.assert_allclose(got.data, _expected(codes, decode), rtol=1e-6)
    assert got.meta["encoding"] == f"{encoding or 'srgb'}-8bit"


def test_gamma_and_srgb_differ_as_stated():
    # The reason the choice is offered, as --help states it: a pure power is darker in the shadows (28 % at
    # code 32, 7 % at code 64) and within 2.5 % above mid grey.
    from linbtf.io.images import _decode_codes

    codes = np.arange(256, dtype=np.uint8).reshape(1, -1)
    g, _, _ = _decode_codes(codes, 8, "gamma2.2")
    s, _, _ = _decode_codes(codes, 8, "srgb")
    ratio = g[0, 1:, 0].astype(np.float64) / s[0, 1:, 0]
    assert ratio[31] == pytest.approx(0.72, abs=0.005) and ratio[63] == pytest.approx(0.932, abs=0.005)
    assert np.all(np.abs(ratio[127:] - 1) < 0.025)


def test_encoding_is_refused_where_no_image_set_is_read(tmp_path, capsys, small_sampling):
    btf = linbtf.Btf(np.full((3, small_sampling.n, 4), 0.5), small_sampling, (2, 2), name="x")
    linbtf.io.write(tmp_path / "x.npz", btf)
    assert main(["info", str(tmp_path / "x.npz"), "--encoding", "gamma2.2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--encoding applies to image sets" in err[0] and "x.npz" in err[0]
    # Applied, it reaches info's reading of the set: the decoding info reports is the one asked for
    # (control: the default decodes as sRGB).
    z = _zip(tmp_path / "ubo.zip", _codes())
    capsys.readouterr()
    assert main(["info", str(z), "--encoding", "linear", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["encoding"] == "linear-8bit"
    assert main(["info", str(z), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["encoding"] == "srgb-8bit"


VERBS_READING_IMAGE_SETS = [
    ("info",),
    ("convert",),
    ("fit",),
    ("export",),
    ("compare",),
    ("view",),
    ("render",),
    ("sparse", "reconstruct"),
    ("basis", "train"),
    ("basis", "project"),
    ("classify",),
    ("search",),
    ("multiplex", "simulate"),
]


def _subparser(parser, path):
    import argparse

    for name in path:
        action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        parser = action.choices[name]
    return parser


@pytest.mark.parametrize("verb", VERBS_READING_IMAGE_SETS, ids=" ".join)
def test_every_verb_reading_an_image_set_has_encoding(verb):
    p = _subparser(build_parser(), verb)
    opt = next(a for a in p._actions if "--encoding" in a.option_strings)
    assert tuple(opt.choices) == ("srgb", "gamma2.2", "linear") and "default" in opt.help and "srgb" in opt.help


def test_import_encoding(tmp_path):
    cv2 = pytest.importorskip("cv2")
    folder = tmp_path / "ps"
    folder.mkdir()
    codes = np.random.default_rng(3).integers(1, 255, size=(2, H, W, 3), dtype=np.uint8)
    for i, c in enumerate(codes):
        cv2.imwrite(str(folder / f"{i}.png"), c[:, :, ::-1])
    (folder / "light_directions.txt").write_text("0 0 1\n0.5 0 0.8\n")
    assert main(["import", str(folder), "-o", str(tmp_path / "g.npz"), "--encoding", "gamma2.2", "-q"]) == 0
    got = linbtf.io.read(tmp_path / "g.npz")
    np.testing.assert_allclose(got.data[:, 1], ((codes[1].reshape(-1, 3) / 255.0) ** 2.2).T, rtol=1e-6)
    assert main(["import", str(folder), "-o", str(tmp_path / "a.npz"), "-q"]) == 0
    np.testing.assert_allclose(
        linbtf.io.read(tmp_path / "a.npz").data[:, 1], srgb_decode(codes[1].reshape(-1, 3) / 255.0).T, rtol=1e-6
    )
