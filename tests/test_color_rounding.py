"""Round trips that do not trip their own checks (issue 26, item 5): a value that linbtf's own colour
conversion leaves within float rounding of the data's scale below zero counts as zero; measured data that is
really negative stays an error naming where."""

import json

import numpy as np
import pytest

import linbtf
from linbtf import io
from linbtf.color import ROUNDING_EPS, convert, rounding_floor
from linbtf.errors import ColorError
from linbtf.workflows import compare

EPS32 = float(np.finfo(np.float32).eps)


def _black_rgb(btf):
    """``btf`` in linear RGB, float32, with texels exactly 0 (black) and texels whose red is exactly 0, as in
    the captures whose minimum is exactly 0."""
    rgb = btf.to_color_model("rgb")
    data = np.ascontiguousarray(np.clip(rgb.data, 0, None), dtype=np.float32)
    data[:, :, :5] = 0.0
    data[0, :, 5:10] = 0.0  # no red where green and blue are not 0: the chroma's rounding goes below 0
    return linbtf.Btf(data, rgb.sampling, rgb.shape, color_model="rgb", name="black")


def test_rounding_floor_boundary():
    peak = 2.0
    tol = ROUNDING_EPS * EPS32 * peak
    x = np.array([peak, 0.0, -tol, -tol * 1.25, -1e-3, 0.5])
    got = rounding_floor(x)
    np.testing.assert_array_equal(got, [peak, 0.0, 0.0, -tol * 1.25, -1e-3, 0.5])
    assert not np.shares_memory(got, x) and x[2] == -tol  # the input is left alone


def test_rgb_ubo2014_rgb_round_trip_gives_no_negative(wood_small):
    rgb = _black_rgb(wood_small)
    ubo = convert(rgb.data, "rgb", "ubo2014", axis=0)
    back = convert(ubo, "ubo2014", "rgb", axis=0)
    assert back.min() >= 0
    # Against the input (the independent reference): black stays black, the rest within float32 rounding of
    # the log/exp round trip (|log(Y + eps)| <= 12 eps32 relative, and the chroma matrix).
    assert np.abs(back[:, :, :5]).max() <= ROUNDING_EPS * EPS32 * float(rgb.data.max())
    np.testing.assert_allclose(back, rgb.data, rtol=64 * EPS32, atol=ROUNDING_EPS * EPS32 * float(rgb.data.max()))
    # Without the floor the same arithmetic does go below zero: the case this is about.
    raw = linbtf.color.logyuv_to_rgb(ubo, axis=0)
    assert raw.min() < 0 and -raw.min() <= ROUNDING_EPS * EPS32 * float(np.abs(raw).max())


def test_sparse_reconstruct_measured_whole_rgb_with_black(tmp_path, wood_small, capsys, channel_basis_files):
    from linbtf.cli import main

    paths = channel_basis_files(linbtf.fit(wood_small, 12, method="exact"))
    whole = _black_rgb(wood_small)
    io.write(tmp_path / "whole.npz", whole)
    plan = tmp_path / "p.json"
    assert main(["sparse", "plan", "--basis", str(paths[0]), "--budget", "30", "-o", str(plan), "-q"]) == 0
    capsys.readouterr()
    assert (
        main(
            [
                "sparse",
                "reconstruct",
                "--plan",
                str(plan),
                "--basis",
                *map(str, paths),
                "--measured",
                str(tmp_path / "whole.npz"),
                "--method",
                "pinv",
                "-o",
                str(tmp_path / "r.npz"),
                "--json",
            ]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert out["comparison"]["rmse_log_y"] >= 0 and set(out["relative_error"]) == {"logY", "U/Y", "V/Y"}


def test_really_negative_measured_data_stays_an_error(tmp_path, wood_small):
    # Negative controls: a measured negative far above rounding is refused where it is, in the reference
    # of compare and in the encoder.
    bad = _black_rgb(wood_small)
    bad.data[1, 3, 7] = -1e-3
    io.write(tmp_path / "bad.npz", bad)
    with pytest.raises(
        ColorError,
        match=r"bad\.npz: negative radiance -0\.001 in the reference at channel G, "
        r"row 3, column 7",
    ):
        compare(tmp_path / "bad.npz", tmp_path / "bad.npz")
    with pytest.raises(ColorError, match="1 negative value"):
        convert(bad.data, "rgb", "ubo2014", axis=0)
    # A decoded value just beyond the rounding tolerance stays negative (the floor is no clamp).
    ubo = convert(_black_rgb(wood_small).data, "rgb", "ubo2014", axis=0)
    ubo[0, 0, 0] = np.log(linbtf.color.EPS - 1e-6)  # Y = -1e-6, far beyond 4 eps32 * peak of the chroma-free Y
    ubo[1:, 0, 0] = 0.0
    assert convert(ubo, "ubo2014", "rgb", axis=0)[:, 0, 0].max() < 0
