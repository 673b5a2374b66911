"""One direction parser for the CLI, and directions with a leading minus in every verb that takes them
(issue 26, item 4), through the real entry point ``linbtf.cli.main``."""

import json

import numpy as np
import pytest

import linbtf
from linbtf.cli import build_parser, main
from linbtf.cli._directions import join_direction_values, parse_direction
from linbtf.errors import ArgumentError

C30, S30 = np.cos(np.deg2rad(30)), np.sin(np.deg2rad(30))


def test_the_rule_theta_phi_and_vectors():
    np.testing.assert_allclose(parse_direction("30,0", "--view"), [S30, 0, C30], atol=1e-15)
    # A negative theta mirrors through the normal: (-30, 0) is (30, 180), computed by hand.
    np.testing.assert_allclose(parse_direction("-30,0", "--view"), [-S30, 0, C30], atol=1e-15)
    np.testing.assert_allclose(parse_direction("-30,0", "--view"), parse_direction("30,180", "--view"), atol=1e-15)
    # The horizon is in (closed hemisphere), exactly z = 0.
    assert parse_direction("90,0", "--light")[2] == 0.0 and parse_direction("-90,45", "--light")[2] == 0.0
    np.testing.assert_allclose(
        parse_direction("-0.1,0.2,0.97", "--light", index=False),
        np.array([-0.1, 0.2, 0.97]) / np.linalg.norm([-0.1, 0.2, 0.97]),
        atol=1e-15,
    )
    assert parse_direction("-1", "--view") == -1  # an index stays an index (the verb judges its range)
    # Negative controls: outside the hemisphere, zero, or not numbers.
    for bad in ("91,0", "-90.5,0", "0.1,0.2,-0.97", "0,0,0", "a,b", "1,2,3,4"):
        with pytest.raises(ArgumentError, match="--light"):
            parse_direction(bad, "--light")


def test_join_direction_values_only_joins_what_cannot_be_an_option():
    assert join_direction_values(["export", "m.npz", "--light", "-0.1,0.2,0.97", "--view", "-30,0"]) == [
        "export",
        "m.npz",
        "--light=-0.1,0.2,0.97",
        "--view=-30,0",
    ]
    assert join_direction_values(["x", "--view", "-.5,0"]) == ["x", "--view=-.5,0"]
    # Not a number after the option, another option's value, or after "--": untouched.
    for argv in (
        ["x", "--light", "-q"],
        ["x", "--exposure", "-1"],
        ["x", "--", "--light", "-1,0"],
        ["x", "--light", "30,0"],
    ):
        assert join_direction_values(argv) == argv


def test_argparse_alone_refuses_the_minus(capsys):
    # Negative control: what the join is for.
    with pytest.raises(SystemExit):
        build_parser().parse_args(["export", "m.npz", "-o", "x.png", "--light", "-0.1,0.2,0.97"])
    assert "expected one argument" in capsys.readouterr().err


@pytest.fixture
def btf_file(tmp_path, small_sampling):
    rng = np.random.default_rng(5)
    btf = linbtf.Btf(rng.uniform(0.01, 0.8, (3, small_sampling.n, 4 * 6)), small_sampling, (4, 6), name="r")
    path = tmp_path / "m.npz"
    linbtf.io.write(path, btf)
    return path, btf


def test_export_takes_a_leading_minus(tmp_path, btf_file, capsys):
    from linbtf.io.images import read_image
    from linbtf.workflows import export

    path, btf = btf_file
    light = np.array([-0.1, 0.2, 0.97]) / np.linalg.norm([-0.1, 0.2, 0.97])
    view = np.array([-S30, 0.0, C30])
    assert (
        main(
            [
                "export",
                str(path),
                "-o",
                str(tmp_path / "cli.png"),
                "--light",
                "-0.1,0.2,0.97",
                "--view",
                "-30,0",
                "--exposure",
                "1",
                "--json",
            ]
        )
        == 0
    )
    assert json.loads(capsys.readouterr().out)["images"]
    export(btf, tmp_path / "lib.png", light=light, view=view, exposure=1.0)
    a, _, _ = read_image(tmp_path / "cli.png")
    b, _, _ = read_image(tmp_path / "lib.png")
    assert np.array_equal(a, b)
    # A direction below the horizon is one line and status 2, not a traceback.
    assert main(["export", str(path), "-o", str(tmp_path / "x.png"), "--light", "-0.1,0.2,-0.97"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("linbtf export: error: --light") and "negative" in err[0]


def test_import_takes_a_leading_minus(tmp_path, capsys):
    cv2 = pytest.importorskip("cv2")
    folder = tmp_path / "ps"
    folder.mkdir()
    codes = np.random.default_rng(0).integers(0, 256, size=(2, 3, 4, 3), dtype=np.uint8)
    for i, c in enumerate(codes):
        cv2.imwrite(str(folder / f"{i}.png"), c)
    (folder / "light_directions.txt").write_text("0 0 1\n0.5 0 0.8\n")
    assert main(["import", str(folder), "-o", str(tmp_path / "x.npz"), "--view", "-30,0", "-q"]) == 0
    np.testing.assert_allclose(linbtf.io.read(tmp_path / "x.npz").sampling.view[0], [-S30, 0, C30], atol=1e-15)


def test_render_takes_a_leading_minus_and_refuses_an_edge_on_camera(tmp_path, monkeypatch, capsys):
    pytest.importorskip("mitsuba")
    import linbtf.render.mitsuba as lm
    from linbtf.render import scenes

    seen = {}

    def fake_render(material, **kw):
        seen.update(kw)
        return np.zeros((2, 2, 3), np.float32)

    # Only the parsing is under test: no material is loaded (a stand-in with a plain source) and nothing is rendered.
    from types import SimpleNamespace

    plain = linbtf.Btf(
        np.ones((3, 1, 1), np.float32),
        linbtf.sampling.Sampling(np.array([[0.0, 0, 1]]), np.array([[0.0, 0, 1]]), grid=(1, 1), name="one"),
        (1, 1),
    )
    monkeypatch.setattr(lm, "load_material", lambda *a, **k: SimpleNamespace(source=plain))
    monkeypatch.setattr(scenes, "render", fake_render)
    monkeypatch.setattr(scenes, "write_image", lambda *a, **k: None)
    out = str(tmp_path / "r.png")
    assert main(["render", "m.npz", "-o", out, "--scene", "patch", "--light", "-0.1,0.2,0.97", "--view", "-30,0"]) == 0
    v = np.array([-0.1, 0.2, 0.97]) / np.linalg.norm([-0.1, 0.2, 0.97])
    theta, phi = seen["light"]
    assert theta == pytest.approx(np.rad2deg(np.arccos(v[2])), abs=1e-12)
    assert phi == pytest.approx(np.rad2deg(np.arctan2(v[1], v[0])), abs=1e-12)
    assert seen["view"][0] == pytest.approx(30, abs=1e-12) and abs(seen["view"][1]) == pytest.approx(180, abs=1e-12)
    assert main(["render", "m.npz", "-o", out, "--scene", "patch", "--view", "90,0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("linbtf render: error: --view '90,0': a camera on the horizon")
    # The light on the horizon is a direction (the one rule); it is rendered, grazing.
    assert main(["render", "m.npz", "-o", out, "--light", "90,0"]) == 0
    assert seen["light"][0] == pytest.approx(90, abs=1e-12)


def test_render_warns_that_a_masked_capture_is_a_strip(tmp_path, monkeypatch, capsys):
    """Photographs imported through a mask texture the surface as their columns: said, with the way out."""
    pytest.importorskip("mitsuba")
    from types import SimpleNamespace

    import linbtf.render.mitsuba as lm
    from linbtf.render import scenes

    s = linbtf.sampling.Sampling(np.array([[0.0, 0, 1]]), np.array([[0.0, 0, 1]]), grid=(1, 1), name="one")
    data = np.ones((3, 1, 5), np.float32)
    masked = linbtf.Btf(data, s, (1, 5), meta={"pixels": [1, 2, 3, 6, 7], "image_shape": [2, 4]})
    for source, warned in ((masked, True), (linbtf.Btf(data, s, (1, 5)), False)):
        monkeypatch.setattr(lm, "load_material", lambda *a, _s=source, **k: SimpleNamespace(source=_s))
        monkeypatch.setattr(scenes, "render", lambda material, **kw: np.zeros((2, 2, 3), np.float32))
        monkeypatch.setattr(scenes, "write_image", lambda *a, **k: None)
        assert main(["render", "m.npz", "-o", str(tmp_path / "r.png"), "-q", "--force"]) == 0
        err = capsys.readouterr().err
        assert ("5 pixels inside a mask of a 4 x 2 image" in err and "--mask none" in err) == warned, err
