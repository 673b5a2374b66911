"""The smooth angular model's choice made on a fit's data (``meta["smooth_choice"]``) and kept with the model.

References: the choice of :class:`SmoothHemisphere` on the data's own rows (computed here from the
BTF's matrices, independently of :func:`linbtf.render.record_smooth_choice`'s column sample); at full
rank the model's ``U S`` and the data give the same leave-one-out criterion (``U S V^T = D`` with
orthonormal ``V``), so the same choice. Controls: a bare model (record removed) chooses on its
``U S``; a record of another sampling is not used.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import linbtf
from linbtf import render
from linbtf.model import SMOOTH_CHOICE
from linbtf.render.angular import SmoothHemisphere, SmoothPairInterpolator, choice_record, record_matches
from linbtf.sampling import Sampling, ring_directions


def one_view(lights) -> Sampling:
    lights = np.asarray(lights, dtype=np.float64)
    return Sampling(lights, np.tile([0.0, 0.0, 1.0], (len(lights), 1)), grid=(len(lights), 1), name="one-view")


@pytest.fixture(scope="module")
def capture():
    """A one-view capture of 25 lights on four rings (a synthetic relief: shadows and highlights)."""
    s = one_view(ring_directions([0, 25, 50, 75], [1, 6, 8, 10], [0, 10, 0, 5]))
    return linbtf.synth.material("relief", 12, sampling=s, rng=3)


def fitted(btf, rank, **kw):
    """``linbtf.fit`` and the record of the smoother its data choose, as the workflows fit."""
    return render.record_smooth_choice(linbtf.fit(btf, rank, **kw), btf)


def bare(model):
    """The model without its record: the smoother is then chosen on its own ``U S``."""
    return dataclasses.replace(model, meta={k: v for k, v in model.meta.items() if k != SMOOTH_CHOICE})


def test_fit_records_the_choice_made_on_the_data(capture):
    model = fitted(capture, 6, color_model="rgb", method="exact")
    rec = model.meta[SMOOTH_CHOICE]
    assert rec["rows"] == capture.n and [r["lights"] for r in rec["light_sets"]] == [capture.n]
    # Reference: the leave-one-out choice on the data's rows, all 144 texels of every channel.
    data = capture.to_color_model("rgb").data.astype(np.float64)
    ref = SmoothHemisphere(capture.sampling.light, [data[c] for c in range(3)])
    assert {k: v for k, v in rec["light_sets"][0].items() if k != "lights"} == ref.choice
    # ... which the model's smoother then is, at every rank
    for k in (6, 2):
        assert [h.choice for h in render.smooth_interpolator(model.truncate(k)).lights] == [ref.choice]
    # Control: the model's own U S at rank 2 chooses another smoother on these data.
    assert render.smooth_interpolator(bare(model.truncate(2))).lights[0].choice != ref.choice


def test_at_full_rank_the_data_and_the_model_choose_alike(capture):
    # U S V^T = D: the leave-one-out residuals of U S and of D have the same norms.
    model = fitted(capture, capture.n, color_model="rgb", method="exact")
    want = {k: v for k, v in model.meta[SMOOTH_CHOICE]["light_sets"][0].items() if k != "lights"}
    assert render.smooth_interpolator(bare(model)).lights[0].choice == want


@pytest.mark.parametrize("suffix", [".npz", ".zarr", ".btf"])
def test_the_record_travels_with_the_model(capture, tmp_path, suffix):
    model = fitted(capture, 4, color_model="ubo2014")
    path = linbtf.io.write(tmp_path / f"m{suffix}", model)
    back = linbtf.io.open_btf(path).to_model() if suffix == ".btf" else linbtf.io.read(path)
    assert back.meta[SMOOTH_CHOICE] == model.meta[SMOOTH_CHOICE]
    light, view = [0.3, -0.2, 0.93], [0.0, 0.0, 1.0]
    a = render.texture(model, light, view, method="smooth")
    b = render.texture(back, light, view, method="smooth")
    assert [h.choice for h in render.smooth_interpolator(back).lights] == [
        h.choice for h in render.smooth_interpolator(model).lights
    ]
    # the factors are stored as float32 (.npz, .zarr) or as half floats (.btf: eps 2^-11, a few roundings)
    rtol = 8 * float(np.finfo(np.float16).eps) if suffix == ".btf" else 1e-5
    np.testing.assert_allclose(b, a, rtol=rtol, atol=rtol * float(np.abs(a).max()))


def test_a_record_of_other_rows_is_not_used(capture):
    model = fitted(capture, 4, color_model="rgb")
    rec = model.meta[SMOOTH_CHOICE]
    sub = capture.subset(np.arange(capture.n - 1))
    assert record_matches(capture.sampling, rec) and not record_matches(sub.sampling, rec)
    assert not record_matches(capture.sampling, None) and not record_matches(capture.sampling, {"rows": "x"})
    with pytest.raises(linbtf.SamplingError, match="does not fit the sampling"):
        SmoothPairInterpolator(sub.sampling, record=rec)
    # A fit of a reconstruction (whose meta carries the record of the earlier fit) makes its own.
    rebuilt = model.reconstruct()
    assert rebuilt.meta[SMOOTH_CHOICE] == rec
    part = rebuilt.subset(np.arange(capture.n - 1))
    assert SMOOTH_CHOICE not in linbtf.fit(part, 3, color_model="rgb").meta
    assert record_matches(sub.sampling, fitted(part, 3, color_model="rgb").meta[SMOOTH_CHOICE])


def test_only_one_view_data_are_read_for_it(capture):
    btf = linbtf.synth.material("wood", 6, sampling=linbtf.sampling.ubo2003(), rng=1)
    model = linbtf.fit(btf, 4, color_model="rgb")
    model.meta[SMOOTH_CHOICE] = fitted(capture, 4).meta[SMOOTH_CHOICE]  # planted: another capture's
    assert SMOOTH_CHOICE not in render.record_smooth_choice(model, btf).meta  # many views: chosen on U S
    # Reference: the smoother chosen on the model's U S of every channel, built here.
    chans = [model.channels[c] for c in model.channel_names]
    on_us = SmoothPairInterpolator(btf.sampling, lambda rows: [c.U[rows].astype(float) * c.S for c in chans])
    assert choice_record(render.smooth_interpolator(model)) == choice_record(on_us)
    with pytest.raises(linbtf.ShapeError, match="not its data"):
        render.record_smooth_choice(model, capture)


def test_the_fits_of_the_verbs_record_it(capture, tmp_path, capsys):
    from linbtf.cli import main
    from linbtf.view.page import as_model
    from linbtf.workflows.fitting import fit_file

    path = linbtf.io.write(tmp_path / "c.npz", capture)
    want = fitted(capture, 4, color_model="rgb").meta[SMOOTH_CHOICE]
    assert fit_file(path, 4, color_model="rgb").model.meta[SMOOTH_CHOICE] == want
    assert main(["fit", str(path), "--rank", "4", "--color-model", "rgb", "-o", str(tmp_path / "m.npz"), "-q"]) == 0
    assert linbtf.io.read(tmp_path / "m.npz").meta[SMOOTH_CHOICE] == want
    assert main(["info", str(tmp_path / "m.npz")]) == 0
    assert "smooth_choice: 25 lights: " in capsys.readouterr().out
    assert as_model(capture, 4).meta[SMOOTH_CHOICE] == fitted(capture, 4).meta[SMOOTH_CHOICE]
    assert SMOOTH_CHOICE not in linbtf.fit(capture, 4).meta  # the library's fit alone: the models layer


def test_a_colour_change_drops_the_record(capture):
    model = fitted(capture, 4, color_model="rgb")
    assert SMOOTH_CHOICE not in linbtf.model.change_color_model(model, "ubo2014").meta
    assert SMOOTH_CHOICE not in linbtf.model.change_color_model(model, "yuv").meta


def test_psm_cat_held_out_lights(tmp_path):
    # The measurement the record is for (docs/guide/interpolation.md): psm cat, each of the 12 lights
    # left out in turn, the rank-9 RGB model rendered smooth. With the choice made on the photographs it
    # is above PTM on the same folds; chosen on the model's U S it was below.
    from linbtf.io.psm import find_shared_data, load_psm
    from linbtf.workflows.evaluate import evaluate

    folder = find_shared_data("psm", "psmImages/lights.txt")
    if folder is None:
        pytest.skip("psm not found (shared/data/psm beside the repository)")
    btf = load_psm(folder, "cat")
    ev = evaluate(btf, holdout="loo", ranks=(9,), color_models=("rgb",), method="smooth", baselines=("ptm",))
    model, ptm = ev.result("model r=9 rgb"), ev.result("ptm")
    assert model.mean_psnr > ptm.mean_psnr  # measured 30.16 against 29.94 dB


@pytest.mark.parametrize(
    "choice",
    [
        {"kind": "rbf", "tail": "cubic", "sigma": 0.3, "lambda": 0.1},  # no such tail
        {"kind": "spline"},  # no such kind
        {"kind": "rbf", "tail": "affine", "sigma": -1.0, "lambda": 0.1},  # not a width
    ],
)
def test_a_bad_choice_is_refused_by_name(capture, choice):
    with pytest.raises(linbtf.SamplingError):
        SmoothHemisphere(capture.sampling.light, choice=choice)
    # a sound one of the same set is made as recorded (control)
    good = SmoothHemisphere(
        capture.sampling.light, choice={"kind": "rbf", "tail": "affine", "sigma": 0.3, "lambda": 0.1}
    )
    assert good.choice == {"kind": "rbf", "tail": "affine", "sigma": 0.3, "lambda": 0.1}
