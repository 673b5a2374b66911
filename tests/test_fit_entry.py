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


def test_the_library_entry_is_what_the_cli_reports(small_store, capsys):
    """``linbtf fit --json`` prints what :func:`linbtf.workflows.fitting.fit_file` returns: the same errors,
    the same plan, the same colour model choice."""
    import json

    from linbtf.cli import main
    from linbtf.workflows.fitting import fit_file as fit_workflow

    _, _, npz = small_store
    report = fit_workflow(npz, 4, memory="1G", color_model="auto", method="gram")
    assert report.model.meta["color_model_choice"] is report.color_model_choice
    assert report.model.color_model == report.color_model_choice["chosen"]
    assert (
        main(["fit", str(npz), "--rank", "4", "--memory", "1G", "--method", "gram", "--color-model", "auto", "--json"])
        == 0
    )
    printed = json.loads(capsys.readouterr().out)
    assert printed["color_model"] == report.model.color_model
    assert printed["color_model_choice"]["candidates"] == pytest.approx(report.color_model_choice["candidates"])
    assert printed["relative_error_measured"] == pytest.approx(report.errors["measured"], rel=1e-6)
    assert printed["why"] == report.plan.why and printed["out_of_core"] is False


def test_a_chosen_colour_model_needs_the_data_in_memory_and_all_channels(small_store):
    from linbtf.workflows.fitting import fit_file as fit_workflow

    _, path, npz = small_store
    with pytest.raises(ArgumentError, match="out of core, name one"):
        fit_workflow(path, 4, memory="1G", out_of_core=True, color_model="auto")
    with pytest.raises(ArgumentError, match="channel 'logY'"):
        fit_workflow(npz, 4, channel="logY", color_model="auto")
    # the control: a named colour model fits the same store out of core
    model, plan, _ = fit_workflow(path, 4, memory="1G", out_of_core=True, color_model="rgb", method="randomized")
    assert plan.out_of_core and model.color_model == "rgb"


def test_a_model_file_is_not_fitted(small_store, tmp_path):
    from linbtf.errors import LinbtfError

    btf, _, npz = small_store
    model_path = linbtf.io.write(tmp_path / "m.npz", linbtf.fit(btf, 3, method="exact"))
    with pytest.raises(LinbtfError, match="model"):
        fit_file(model_path, 3)
    assert all(c.rank == 3 for c in fit_file(npz, 3, method="exact").model.channels.values())  # the control


def test_truncations_report_the_eckart_young_error_of_each_rank(small_store):
    """One exact fit at the largest rank; each truncation's error equals the exact SVD's rank-k error."""
    from linbtf.color import convert
    from linbtf.workflows.fitting import truncations

    btf, _, _ = small_store
    model = linbtf.fit(btf, 8, method="exact")
    data = convert(btf.data, "rgb", model.color_model, axis=0).astype(np.float64)
    cuts = truncations(model, [2, 5, 8])
    for k, (cut, errors) in cuts.items():
        assert all(c.rank == k for c in cut.channels.values())
        for i, ch in enumerate(model.channels):
            s = np.linalg.svd(data[i], compute_uv=False)
            assert errors[ch] == pytest.approx(np.sqrt((s[k:] ** 2).sum() / (s**2).sum()), rel=1e-4)
    assert cuts[2][1]["logY"] > cuts[8][1]["logY"]  # the negative control: fewer components, more error
