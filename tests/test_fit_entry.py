"""linbtf.scale.entry: one library entry that chooses in memory or out of core, and says which error it reports."""

import numpy as np
import pytest

import linbtf
from linbtf.errors import ArgumentError
from linbtf.io import store
from linbtf.scale.entry import IN_MEMORY_FACTOR, fit_file, plan_fit


@pytest.fixture(scope="module")
def small_store(small_sampling, tmp_path_factory):
    rng = np.random.default_rng(0)
    n, m = small_sampling.n, 20 * 30
    data = np.exp(0.1 * rng.standard_normal((3, n, m))).astype(np.float32)
    btf = linbtf.Btf(
        data, sampling=small_sampling, shape=(20, 30), channels=("R", "G", "B"), color_model="rgb", name="s"
    )
    folder = tmp_path_factory.mktemp("entry")
    return btf, store.write_store(folder / "s.zarr", btf), linbtf.io.write(folder / "s.npz", btf)


def test_the_plan_follows_the_budget(small_store):
    btf, path, _ = small_store
    nbytes = btf.nbytes
    inside = plan_fit(path, memory=int(IN_MEMORY_FACTOR * nbytes) + 1)
    outside = plan_fit(path, memory=int(IN_MEMORY_FACTOR * nbytes) - 1)
    assert not inside.out_of_core and outside.out_of_core and "exceeds" in outside.why
    assert plan_fit(path, memory="1G", out_of_core=True).out_of_core


def test_a_plain_file_cannot_be_forced_out_of_core(small_store):
    _, _, npz = small_store
    assert not plan_fit(npz, memory="1K").out_of_core  # its size is unknown before the read: read whole
    with pytest.raises(ArgumentError, match="Zarr store or a .btf"):
        plan_fit(npz, out_of_core=True)


def test_measured_in_memory_estimated_out_of_core(small_store):
    btf, path, _ = small_store
    model, plan, errors = fit_file(path, 8, memory="1G", method="randomized")
    assert not plan.out_of_core
    # The measured error against an independent computation on the data in the model's colour model.
    from linbtf.color import convert

    data = convert(btf.data, "rgb", model.color_model, axis=0)
    for i, ch in enumerate(model.channels):
        c = model.channels[ch]
        B = data[i].astype(np.float64)
        ref = np.linalg.norm(B - (c.U * c.S) @ c.V.T) / np.linalg.norm(B)
        assert errors["measured"][ch] == pytest.approx(ref, rel=1e-4)
        assert errors["estimated"][ch] == pytest.approx(ref, rel=0.02)
    model2, plan2, errors2 = fit_file(path, 8, memory="1G", out_of_core=True, method="randomized")
    assert plan2.out_of_core and errors2["measured"] is None
    assert set(errors2["estimated"]) == set(model2.channels)


def test_cli_several_ranks_one_fit_each_truncation_written(small_store, tmp_path, capsys):
    import json

    from linbtf.cli import main

    btf, path, _ = small_store
    out = tmp_path / "m.npz"
    assert (
        main(["fit", str(path), "--rank", "8,3", "--memory", "1G", "--method", "gram", "-o", str(out), "--json", "-q"])
        == 0
    )
    summary = json.loads(capsys.readouterr().out)
    assert summary["rank"] == 8 and set(summary["truncations"]) == {"3", "8"}
    m3 = linbtf.io.read(tmp_path / "m-r3.npz")
    assert all(c.rank == 3 for c in m3.channels.values())
    assert not out.exists()
    # The reported rank-3 error against the rank-3 file's own error on the data (Eckart-Young: equal).
    measured = m3.relative_error(btf)
    for ch, e in summary["truncations"]["3"]["relative_error"].items():
        assert e == pytest.approx(measured[ch], rel=1e-3)
    with pytest.raises(SystemExit) as exc:  # argparse's refusal: a one-line error, exit status 2
        main(["fit", str(path), "--rank", "8,0"])
    assert exc.value.code == 2
