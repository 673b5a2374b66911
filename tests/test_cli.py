import json
import subprocess
import sys

import numpy as np
import pytest

import linbtf
from linbtf.cli import main


def test_help_lists_verbs():
    out = subprocess.run(
        [sys.executable, "-m", "linbtf.cli", "--help"], capture_output=True, text=True, check=True
    ).stdout
    for verb in ("demo", "synth", "fit", "sampling"):
        assert verb in out


def test_synth_then_fit_json(tmp_path, capsys):
    f = tmp_path / "wood.npz"
    assert main(["synth", "wood", "--size", "6", "--sampling", "ubo2003", "--seed", "4", "-o", str(f), "-q"]) == 0
    capsys.readouterr()
    assert main(["fit", str(f), "--rank", "5", "--json", "-q"]) == 0
    result = json.loads(capsys.readouterr().out)
    btf = linbtf.synth.material("wood", 6, sampling="ubo2003", rng=4)
    expect = linbtf.fit(btf, 5).relative_error(btf)
    assert result["rank"] == 5 and set(result["relative_error"]) == set(expect)
    for ch, e in expect.items():
        assert result["relative_error"][ch] == pytest.approx(e, rel=1e-6)


def test_fit_writes_model(tmp_path, capsys):
    f = tmp_path / "f.npz"
    main(["synth", "fabric", "--size", "5", "--sampling", "ubo2003", "-o", str(f), "-q"])
    m = tmp_path / "m.npz"
    assert main(["fit", str(f), "--rank", "3", "--channel", "logY", "-o", str(m), "-q"]) == 0
    model = linbtf.io.read(m)
    assert model.channel_names == ("logY",) and model.U.shape == (6561, 3)
    assert "logY" in capsys.readouterr().out


def test_fit_method_krylov_in_memory_and_refused_out_of_core(tmp_path, capsys):
    f = tmp_path / "w.npz"
    main(["synth", "wood", "--size", "12", "--sampling", "ubo2003", "--seed", "2", "-o", str(f), "-q"])
    capsys.readouterr()
    assert main(["fit", str(f), "--rank", "40", "--channel", "logY", "--method", "krylov", "--json", "-q"]) == 0
    got = json.loads(capsys.readouterr().out)
    btf = linbtf.io.read(f)
    exact = linbtf.fit(btf, 40, channel="logY", method="exact").relative_error(btf)["logY"]
    assert exact <= got["relative_error"]["logY"] <= 1.01 * exact
    z = tmp_path / "w.zarr"
    assert main(["convert", str(f), str(z), "-q"]) == 0
    capsys.readouterr()
    # Out of core (a budget far below the data) the Krylov method is refused in one line.
    assert main(["fit", str(z), "--rank", "8", "--method", "krylov", "--memory", "20M", "-q"]) == 2
    err = capsys.readouterr().err
    assert "krylov" in err and "out of core" in err and "Traceback" not in err


def test_errors_exit_2(tmp_path, capsys):
    assert main(["fit", str(tmp_path / "missing.npz"), "--rank", "3"]) == 2
    assert "no such file" in capsys.readouterr().err
    f = tmp_path / "f.npz"
    main(["synth", "wood", "--size", "4", "--sampling", "ubo2003", "-o", str(f), "-q"])
    assert main(["fit", str(f), "--rank", "100"]) == 2
    assert "rank must be" in capsys.readouterr().err


def test_sampling_verb(tmp_path, capsys):
    out = tmp_path / "d.json"
    assert main(["sampling", "dome2", "-o", str(out), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["pairs"] == 26136 and info["grid"] == [198, 132] and info["unique_views"] == 121
    assert linbtf.sampling.load(out) == linbtf.sampling.dome2()


def test_synth_output_round_trips(tmp_path):
    f = tmp_path / "r.npz"
    main(["synth", "relief", "--size", "5", "--sampling", "ubo2003", "--seed", "9", "-o", str(f), "-q"])
    np.testing.assert_array_equal(
        linbtf.io.read(f).data, linbtf.synth.material("relief", 5, sampling="ubo2003", rng=9).data
    )
