"""linbtf info / convert, and the other verbs on the new file types (they read through linbtf.io.read)."""

import json

import numpy as np

import linbtf
from linbtf import io
from linbtf.cli import main

F32 = np.finfo(np.float32).eps


def _run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_convert_info_fit_chain(tmp_path, capsys, wood_small):
    npz = io.write(tmp_path / "w.npz", wood_small)
    btf = tmp_path / "w.btf"
    code, out, _ = _run(capsys, "convert", str(npz), str(btf), "--dtype", "single", "-q", "--json")
    assert code == 0 and json.loads(out)["format"] == "btf"
    code, out, _ = _run(capsys, "info", str(btf), "--json")
    info = json.loads(out)
    full = min(wood_small.n, wood_small.m)
    assert info["container"] == ".btf" and info["btf"]["format"] == "DFMF"
    assert info["btf"]["signature"] == "!DFMF08FCR"
    assert info["components"] == {"R": full, "G": full, "B": full} and info["btf"]["color_model"]["id"] == 0
    assert info["color_model"] == "rgb" and info["channels"] == ["R", "G", "B"]
    assert info["sampling"]["grid"] == [19, 19] and info["width"] == 12 and info["height"] == 12
    code, out, _ = _run(capsys, "info", str(btf))
    assert code == 0 and "signature" in out and "!DFMF08FCR" in out
    # fit reads the .btf through io.read: the full-rank file reproduces the data, so the fit's error
    # equals the exact rank-4 error of the original (Eckart-Young) up to float32 rounding.
    code, out, _ = _run(capsys, "fit", str(btf), "--rank", "4", "--json", "-q")
    assert code == 0
    res = json.loads(out)
    ref = linbtf.fit(wood_small, 4, method="exact").relative_error(wood_small)
    for ch, e in res["relative_error"].items():
        assert abs(e - ref[ch]) < 1e-3 * max(ref[ch], 1e-3) + 1e-4, (ch, e, ref[ch])
    # .btf -> .zarr (block-wise) -> .npz, values preserved.
    z = tmp_path / "w.zarr"
    assert _run(capsys, "convert", str(btf), str(z), "-q")[0] == 0
    assert io.detect(z) == "zarr"
    back = tmp_path / "back.npz"
    assert _run(capsys, "convert", str(z), str(back), "-q")[0] == 0
    b = io.read(back)
    np.testing.assert_allclose(b.data, wood_small.data, atol=256 * F32 * float(np.abs(wood_small.data).max()))
    code, out, _ = _run(capsys, "info", str(z), "--json")
    assert code == 0 and json.loads(out)["container"] == ".zarr"
    code, out, _ = _run(capsys, "info", str(back), "--json")
    assert json.loads(out)["kind"] == "BTF"


def test_convert_with_rank_and_model_truncation(tmp_path, capsys, wood_small):
    npz = io.write(tmp_path / "w.npz", wood_small)
    out5 = tmp_path / "r5.btf"
    assert _run(capsys, "convert", str(npz), str(out5), "--rank", "5", "-q")[0] == 0
    assert io.open_btf(out5).ranks == {"R": 5, "G": 5, "B": 5}
    out2 = tmp_path / "r2.btf"
    assert _run(capsys, "convert", str(out5), str(out2), "--rank", "2", "-q")[0] == 0  # model to model
    assert io.open_btf(out2).ranks == {"R": 2, "G": 2, "B": 2}
    model = tmp_path / "m.npz"
    assert _run(capsys, "convert", str(out5), str(model), "-q")[0] == 0
    assert isinstance(io.read(model), linbtf.Btf)  # .btf reads as a BTF by default


def test_cli_errors_name_the_file(tmp_path, capsys):
    bad = tmp_path / "bad.btf"
    bad.write_bytes(b"!DFMF08FCR\x10\x00")
    code, _, err = _run(capsys, "info", str(bad))
    assert code == 2 and "bad.btf" in err and "meta block" in err
    code, _, err = _run(capsys, "fit", str(bad), "--rank", "2")
    assert code == 2 and "bad.btf" in err
    code, _, err = _run(capsys, "convert", str(bad), str(tmp_path / "x.foo"))
    assert code == 2 and "x.foo: a converted file is written as .npz, .zarr or .btf" in err  # before the read
