"""Held-out evaluation (linbtf.workflows.evaluate, ``linbtf evaluate``), ``fit --color-model`` and the
fitted-channel error of ``compare``."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

import linbtf
from linbtf import render
from linbtf.acquisition.sparse.baselines import hsh_basis, ptm_basis
from linbtf.cli import main
from linbtf.color import srgb_decode
from linbtf.errors import ArgumentError
from linbtf.model import SMOOTH_CHOICE
from linbtf.sampling import Sampling, ring_directions
from linbtf.workflows.evaluate import choose_color_model, evaluate, knn_weights, parse_holdout, psnr8, ssim, to_codes


def one_view(lights) -> Sampling:
    lights = np.asarray(lights, dtype=np.float64)
    return Sampling(lights, np.tile([0.0, 0.0, 1.0], (len(lights), 1)), name="one-view")


@pytest.fixture(scope="module")
def rti_sampling() -> Sampling:
    """25 lights of one view on four rings (three rings of the 24 training lights cannot fix HSH3's
    three zonal terms)."""
    return one_view(ring_directions([0, 25, 50, 75], [1, 6, 8, 10], [0, 10, 0, 5]))


@pytest.fixture(scope="module")
def rti_btf(rti_sampling):
    return linbtf.synth.material("wood", 12, sampling=rti_sampling, rng=3)


# -- metrics -----------------------------------------------------------------------------------------


def test_psnr_identical_is_inf_and_ssim_is_one(rng):
    img = rng.uniform(0, 1, (16, 14, 3))
    assert psnr8(img, img) == math.inf
    codes = to_codes(img)
    assert ssim(codes, codes) == pytest.approx(1.0, abs=1e-12)


def test_psnr_of_a_constant_code_offset_is_the_formula():
    # linear values whose 8-bit sRGB codes are exactly 100 and 103: MSE 9
    ref = np.full((5, 7, 3), srgb_decode(100 / 255))
    pred = np.full((5, 7, 3), srgb_decode(103 / 255))
    assert to_codes(ref).max() == 100 and to_codes(pred).min() == 103
    assert psnr8(ref, pred) == pytest.approx(10 * np.log10(255**2 / 9), abs=1e-9)
    # negative linear values are clipped to 0 (code 0), values above 1 to code 255
    assert to_codes(np.array([-0.5, 2.0])).tolist() == [0.0, 255.0]


def test_ssim_of_a_constant_image_against_it_scaled():
    # sigma = 0 in every window: SSIM = (2 a c^2 + C1) / ((1 + a^2) c^2 + C1)
    c, a = 100.0, 0.5
    c1 = (0.01 * 255) ** 2
    expected = (2 * a * c * c + c1) / ((1 + a * a) * c * c + c1)
    x = np.full((20, 17), c)
    assert ssim(x, a * x) == pytest.approx(expected, rel=1e-12)


def _ssim_brute(x, y):
    """The paper's formula on every 11 x 11 window inside the image, Gaussian-weighted statistics."""
    g = np.exp(-((np.arange(11) - 5.0) ** 2) / (2 * 1.5**2))
    w = np.outer(g, g) / np.outer(g, g).sum()
    c1, c2 = (0.01 * 255) ** 2, (0.03 * 255) ** 2
    vals = []
    for i in range(x.shape[0] - 10):
        for j in range(x.shape[1] - 10):
            px, py = x[i : i + 11, j : j + 11], y[i : i + 11, j : j + 11]
            mx, my = (w * px).sum(), (w * py).sum()
            vx, vy = (w * (px - mx) ** 2).sum(), (w * (py - my) ** 2).sum()
            cxy = (w * (px - mx) * (py - my)).sum()
            vals.append((2 * mx * my + c1) * (2 * cxy + c2) / ((mx**2 + my**2 + c1) * (vx + vy + c2)))
    return float(np.mean(vals))


def test_ssim_matches_the_formula_window_by_window(rng):
    x = rng.integers(0, 256, (15, 18)).astype(float)
    y = np.clip(0.8 * x + rng.normal(0, 20, x.shape), 0, 255).round()
    assert ssim(x, y) == pytest.approx(_ssim_brute(x, y), abs=1e-10)
    assert ssim(x, 0.7 * x) < 1.0
    # per channel, then averaged
    xy = np.stack([x, y], -1)
    assert ssim(xy, np.stack([y, y], -1)) == pytest.approx((_ssim_brute(x, y) + 1.0) / 2, abs=1e-10)


def _chord_direction(d, azimuth):
    """A unit vector at chord distance d from the normal."""
    theta = 2 * np.arcsin(d / 2)
    return np.array([np.sin(theta) * np.cos(azimuth), np.sin(theta) * np.sin(azimuth), np.cos(theta)])


def test_knn_weights_by_hand():
    z = np.array([0.0, 0.0, 1.0])
    dists = [0.3, 0.1, 0.5, 0.2, 0.4]
    tl = np.array([_chord_direction(d, k) for k, d in enumerate(dists)])
    tv = np.tile(z, (5, 1))
    rows, w = knn_weights(z, z, tl, tv)
    assert rows.tolist() == [1, 3, 0, 4]  # 0.1, 0.2, 0.3, 0.4; the farthest (0.5) left out
    inv = np.array([0.1, 0.2, 0.3, 0.4]) ** -4.0  # 10000, 625, 123.45..., 39.0625
    assert w == pytest.approx(inv / inv.sum(), rel=1e-9)
    assert w[0] == pytest.approx(10000 / (10000 + 625 + 10000 / 81 + 39.0625), rel=1e-9)
    # the view's chord adds to the light's
    tv2 = tv.copy()
    tv2[1] = _chord_direction(0.3, 0.0)  # pair 1 now at 0.1 + 0.3 = 0.4
    rows2, _ = knn_weights(z, z, tl, tv2)
    assert rows2.tolist()[:3] == [3, 0, 1] or rows2.tolist()[:3] == [3, 0, 4]
    # an exact match takes weight 1
    rows3, w3 = knn_weights(tl[2], z, tl, tv)
    assert rows3[0] == 2 and w3.tolist() == [1.0, 0.0, 0.0, 0.0]


# -- splits ------------------------------------------------------------------------------------------


def test_holdout_specs():
    assert parse_holdout("every:5", 12)[0].tolist() == [0, 5, 10]
    assert parse_holdout("rows:9,1,5", 12)[0].tolist() == [1, 5, 9]
    a = parse_holdout("random:0.25", 40, seed=3)[0]
    assert a.size == 10 and np.array_equal(a, parse_holdout("random:0.25", 40, seed=3)[0])
    assert not np.array_equal(a, parse_holdout("random:0.25", 40, seed=4)[0])
    assert [f.tolist() for f in parse_holdout("loo", 3)] == [[0], [1], [2]]
    for bad in ("every:1", "every:x", "random:0", "random:1.5", "rows:12", "rows:", "rows:a", "thirds", "rows:0,1"):
        n = 2 if bad == "rows:0,1" else 12
        with pytest.raises(ArgumentError):
            parse_holdout(bad, n)


@pytest.mark.parametrize("spec", ["every:1", "random:2", "rows:99", "nonsense"])
def test_bad_holdout_exits_2_with_one_line(tmp_path, rti_btf, capsys, spec):
    f = tmp_path / "b.npz"
    linbtf.io.write(f, rti_btf)
    capsys.readouterr()
    assert main(["evaluate", str(f), "--holdout", spec, "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("linbtf evaluate: error: --holdout")


def test_bad_method_and_colour_model_are_refused(rti_btf):
    with pytest.raises(ArgumentError, match="--method"):
        evaluate(rti_btf, holdout="every:4", method="cubic")
    with pytest.raises(ArgumentError, match="colour model"):
        evaluate(rti_btf, holdout="every:4", color_models=("lab",))
    with pytest.raises(ArgumentError, match="baseline"):
        evaluate(rti_btf, holdout="every:4", baselines=("rbf",))


# -- the model and the baselines ---------------------------------------------------------------------


def test_full_rank_model_reproduces_training_lights_not_held_out(rti_btf):
    test = parse_holdout("every:4", rti_btf.n)[0]
    train = np.setdiff1d(np.arange(rti_btf.n), test)
    model = linbtf.fit(rti_btf.subset(train), train.size, color_model="rgb", method="exact")
    s = rti_btf.sampling
    for row in train[:3]:
        got = render.texture(model, s.light[row], s.view[row])
        want = rti_btf.texture(int(row))
        assert np.allclose(got, want, rtol=1e-4, atol=1e-5 * float(np.abs(want).max()))
    # negative control: a held-out light is predicted, not reproduced
    row = int(test[1])
    got = render.texture(model, s.light[row], s.view[row])
    want = rti_btf.texture(row).astype(np.float64)
    assert np.linalg.norm(got - want) / np.linalg.norm(want) > 1e-3
    ev = evaluate(
        rti_btf, holdout="every:4", ranks=(train.size,), color_models=("rgb",), baselines=(), fit_method="exact"
    )
    assert min(ev.results[0].rel_error) > 1e-3


def _in_span_btf(sampling, basis, seed=0):
    rng = np.random.default_rng(seed)
    F = basis(sampling.light)
    coef = rng.normal(0, 0.02, (3, F.shape[1], 36))
    data = np.einsum("nt,ctm->cnm", F, coef)
    data -= min(0.0, data.min()) - 0.01  # positive; a constant is in the span of both
    return linbtf.Btf(data, sampling, (6, 6), name="in-span")


def test_hsh3_and_ptm_recover_a_function_in_their_span(rti_sampling):
    btf = _in_span_btf(rti_sampling, lambda L: hsh_basis(L, 3))
    ev = evaluate(btf, holdout="every:4", color_models=(), baselines=("hsh3", "hsh2", "nearest"))
    assert max(ev.result("hsh3").rel_error) < 1e-5
    assert ev.result("hsh3").mean_psnr > 60
    assert ev.result("hsh2").mean_rel_error > 1e-3  # negative control: order 2 does not span it
    btf = _in_span_btf(rti_sampling, ptm_basis, seed=1)
    ev = evaluate(btf, holdout="every:4", color_models=(), baselines=("ptm",))
    assert max(ev.result("ptm").rel_error) < 1e-5


def test_bytes_per_pixel_and_skips(rti_btf, small_sampling):
    ev = evaluate(rti_btf, holdout="every:4", ranks=(3, 40), color_models=("rgb",))
    n_train, m = rti_btf.n - 7, rti_btf.m
    r3 = ev.result("model r=3 rgb")
    assert r3.bytes_per_pixel == pytest.approx(3 * 3 * 4 + n_train * 3 * 3 * 4 / m)
    assert "exceeds" in ev.result("model r=40 rgb").skipped
    assert ev.result("ptm").bytes_per_pixel == 72 and ev.result("hsh2").bytes_per_pixel == 48
    assert ev.result("hsh3").bytes_per_pixel == 108
    assert ev.result("nearest").bytes_per_pixel == ev.result("knn").bytes_per_pixel == n_train * 12
    # several views: the light-only fits are skipped with the reason
    btf = linbtf.synth.material("wood", 4, sampling=small_sampling, rng=1)
    ev = evaluate(btf, holdout="every:20", ranks=(2,), color_models=("ubo2014",))
    for b in ("ptm", "hsh2", "hsh3"):
        assert "several views" in ev.result(b).skipped
    assert not ev.result("knn").skipped and len(ev.result("knn").psnr) == len(range(0, btf.n, 20))


def test_per_channel_ranks_parse_label_and_order():
    from linbtf.cli.evaluate import _ranks
    from linbtf.workflows.evaluate import normalize_ranks, rank_label

    assert _ranks("9,21/1/1") == [9, (21, 1, 1)]
    assert _ranks(" 4 / 2 / 2 ,3") == [(4, 2, 2), 3]
    for bad in ("9,a/1/1", "0/1/1", ",", "3/-1/1", "21//1"):
        with pytest.raises(ArgumentError):
            _ranks(bad)
    # deduplicated, ordered by the largest channel rank, a common rank before per-channel ones
    assert normalize_ranks([(21, 1, 1), 9, 21, [9], (21, 1, 1), np.array([3, 1, 1])]) == [(3, 1, 1), 9, 21, (21, 1, 1)]
    assert rank_label((21, 1, 1)) == "21/1/1" and rank_label(9) == "9"
    for bad in ([], [0], [(2, 0, 1)], ["x"]):
        with pytest.raises(ArgumentError):
            normalize_ranks(bad)


def test_per_channel_ranks_truncate_and_count_bytes(rti_btf, monkeypatch):
    from linbtf.model import LinearModel

    cut = []
    real = LinearModel.truncate

    def spy(self, k):
        cut.append(k)
        return real(self, k)

    monkeypatch.setattr(LinearModel, "truncate", spy)
    ev = evaluate(
        rti_btf,
        holdout="every:4",
        ranks=(5, (5, 1, 1), (2, 1)),
        color_models=("ubo2014",),
        baselines=(),
        fit_method="exact",
    )
    assert cut == [5, [5, 1, 1]]  # every rank is its own model, cut from the one fit
    assert [r.name for r in ev.results] == ["model r=2/1 ubo2014", "model r=5 ubo2014", "model r=5/1/1 ubo2014"]
    assert "2 per-channel ranks for the 3 channels" in ev.result("model r=2/1 ubo2014").skipped
    n_train, m = rti_btf.n - 7, rti_btf.m
    full, per = ev.result("model r=5 ubo2014"), ev.result("model r=5/1/1 ubo2014")
    assert full.bytes_per_pixel == pytest.approx(4 * 15 + 4 * n_train * 15 / m)
    assert per.bytes_per_pixel == pytest.approx(4 * 7 + 4 * n_train * 7 / m)
    assert per.rank == (5, 1, 1) and per.channel_ranks == [5, 1, 1]
    # the truncation is applied: chroma at rank 1 predicts differently from rank 5 everywhere
    assert len(per.psnr) == len(full.psnr) == 7
    assert not np.allclose(per.rel_error, full.rel_error)
    js = per.to_json()
    assert js["rank"] == [5, 1, 1] and js["channel_ranks"] == [5, 1, 1]
    json.dumps(ev.to_json())
    # the predictions are those of the truncated model, rendered with each channel at its own rank
    monkeypatch.setattr(LinearModel, "truncate", real)
    train = np.setdiff1d(np.arange(rti_btf.n), parse_holdout("every:4", rti_btf.n)[0])
    model = linbtf.fit(rti_btf.subset(train), 5, color_model="ubo2014", method="exact").truncate([5, 1, 1])
    s = rti_btf.sampling
    ref = np.moveaxis(rti_btf.to_color_model("rgb").data[:, 0], 0, -1)
    pred = render.texture(model, s.light[0], s.view[0]).reshape(-1, 3)
    assert per.psnr[0] == pytest.approx(psnr8(ref, pred))


def test_a_rank_is_scored_as_its_own_model_whatever_other_ranks_are_asked(rti_btf):
    # Rank 3 asked alone or beside rank 8 is the rank-3 model (what `fit --rank 3` gives), not the rank-8
    # fit read at rank 3. For one-view data the smoother is the one the fit's data chose (meta
    # smooth_choice), the same for every rank; without that record it is chosen on the model's U S.
    kw = dict(holdout="every:4", color_models=("rgb",), method="smooth", baselines=(), fit_method="exact")
    alone = evaluate(rti_btf, ranks=(3,), **kw).result("model r=3 rgb")
    beside = evaluate(rti_btf, ranks=(3, 8), **kw).result("model r=3 rgb")
    assert alone.psnr == beside.psnr and alone.rel_error == beside.rel_error
    train = np.setdiff1d(np.arange(rti_btf.n), parse_holdout("every:4", rti_btf.n)[0])
    sub = rti_btf.subset(train)
    m8 = render.record_smooth_choice(linbtf.fit(sub, 8, color_model="rgb", method="exact"), sub)
    s = rti_btf.sampling
    ref = np.moveaxis(rti_btf.to_color_model("rgb").data[:, 0], 0, -1)
    own = render.texture(m8.truncate(3), s.light[0], s.view[0], method="smooth").reshape(-1, 3)
    assert alone.psnr[0] == pytest.approx(psnr8(ref, own))
    read = render.texture(m8, s.light[0], s.view[0], rank=3, method="smooth").reshape(-1, 3)
    assert psnr8(ref, read) == pytest.approx(alone.psnr[0])  # the recorded smoother: rank-independent
    # Negative control: without the record, the rank-8 model's U S chooses another smoother than the
    # rank-3 model's, and predicts another image here.
    bare8 = dataclasses.replace(m8, meta={k: v for k, v in m8.meta.items() if k != SMOOTH_CHOICE})
    bare3 = bare8.truncate(3)
    got8 = render.texture(bare8, s.light[0], s.view[0], rank=3, method="smooth").reshape(-1, 3)
    got3 = render.texture(bare3, s.light[0], s.view[0], method="smooth").reshape(-1, 3)
    assert abs(psnr8(ref, got8) - psnr8(ref, got3)) > 0.1


def test_per_channel_ranks_capped_at_the_training_rows(rti_btf):
    ev = evaluate(rti_btf, holdout="every:4", ranks=((40, 1, 1),), color_models=("ubo2014",), baselines=())
    r = ev.result("model r=40/1/1 ubo2014")
    n_train = rti_btf.n - 7
    assert not r.skipped and r.channel_ranks == [n_train, 1, 1]
    assert r.bytes_per_pixel == pytest.approx(4 * (n_train + 2) * (1 + n_train / rti_btf.m))


def test_knn_at_a_training_direction_is_that_image(rti_btf):
    # loo removes the row itself, so kNN must interpolate; with rows held out elsewhere,
    # a held-out direction that is measured twice is reproduced exactly
    s = rti_btf.sampling
    light = np.vstack([s.light, s.light[:1]])
    data = np.concatenate([rti_btf.data, rti_btf.data[:, :1]], axis=1)
    btf = linbtf.Btf(data, one_view(light), rti_btf.shape)
    ev = evaluate(btf, holdout=f"rows:{btf.n - 1}", color_models=(), baselines=("knn", "nearest"))
    assert ev.result("knn").psnr == [math.inf] and ev.result("nearest").psnr == [math.inf]


# -- fit --color-model -------------------------------------------------------------------------------


def rank1_rgb_btf():
    """Each RGB channel exactly rank 1 (its own light factor, affine in the projected light), so that
    Y (a sum of three rank-1 terms) is rank 3 and log Y is not low rank; held-out rows inside the hull."""
    inner = ring_directions([0, 20, 40], [1, 8, 8], [0, 0, 22.5])
    outer = ring_directions([60], [8], [11.25])
    # rows 0, 5, 10, 15, 20 (held out by every:5) take inner lights
    order = []
    inner_left, outer_left = list(range(len(inner))), list(range(len(outer)))
    for i in range(len(inner) + len(outer)):
        order.append(("i", inner_left.pop(0)) if i % 5 == 0 or not outer_left else ("o", outer_left.pop(0)))
    lights = np.array([inner[k] if w == "i" else outer[k] for w, k in order])
    s = one_view(lights)
    p = render.project(lights)
    rng = np.random.default_rng(5)
    u = np.stack([1.0 + 0.6 * p[:, 0], 1.0 - 0.5 * p[:, 1], 1.2 + 0.4 * p[:, 0] + 0.4 * p[:, 1]])  # (3, n) > 0
    v = rng.uniform(0.02, 0.4, (3, 64))
    return linbtf.Btf(u[:, :, None] * v[:, None, :], s, (8, 8), name="rank1-rgb")


def test_auto_colour_model_picks_rgb_on_rank1_linear_data(tmp_path, capsys):
    btf = rank1_rgb_btf()
    choice = choose_color_model(btf, 1)
    assert choice["chosen"] == "rgb" and choice["holdout"] == "every:5"
    c = choice["candidates"]
    assert c["rgb"] < 1e-4 and c["yuv"] > 10 * c["rgb"] and c["ubo2014"] > 10 * c["rgb"]
    f, m = tmp_path / "r1.npz", tmp_path / "m.npz"
    linbtf.io.write(f, btf)
    capsys.readouterr()
    assert main(["fit", str(f), "--rank", "1", "--color-model", "auto", "--json", "-q", "-o", str(m)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["color_model"] == "rgb" and out["color_model_choice"]["chosen"] == "rgb"
    assert set(out["color_model_choice"]["candidates"]) == {"rgb", "yuv", "ubo2014"}
    model = linbtf.io.read(m)
    assert model.color_model == "rgb" and model.meta["color_model_choice"]["chosen"] == "rgb"
    # below 20 rows: leave one out
    assert choose_color_model(btf.subset(np.arange(12)), 1)["holdout"] == "loo"


def test_fit_named_colour_model(tmp_path, capsys):
    btf = rank1_rgb_btf()
    f = tmp_path / "r1.npz"
    linbtf.io.write(f, btf)
    capsys.readouterr()
    assert main(["fit", str(f), "--rank", "1", "--color-model", "yuv", "--json", "-q"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["color_model"] == "yuv" and set(out["relative_error"]) == {"Y", "U", "V"}
    assert "color_model_choice" not in out
    assert main(["fit", str(f), "--rank", "1", "--json", "-q"]) == 0  # the default is unchanged
    assert json.loads(capsys.readouterr().out)["color_model"] == "ubo2014"


def test_compare_shows_the_fitted_channel_error(tmp_path, rti_btf):
    from linbtf.workflows import compare

    model = linbtf.fit(rti_btf, 3)  # ubo2014
    c = compare(rti_btf, model)
    fc = c.fitted_channel_error
    assert fc["color_model"] == "ubo2014"
    want = model.relative_error(rti_btf)  # what linbtf fit reports
    for ch, v in want.items():
        assert fc["relative_error"][ch] == pytest.approx(v, rel=1e-4)
    d = c.to_dict()
    assert "relative_error" in d and "rmse_log_y" in d and d["fitted_channel_error"] == fc
    assert any("fitted channels (ubo2014)" in ln for ln in c.lines())
    rgb = linbtf.fit(rti_btf, 3, color_model="rgb")
    assert compare(rti_btf, rgb).fitted_channel_error["color_model"] == "ubo2014"  # the log error of an RGB fit


# -- the verb ----------------------------------------------------------------------------------------


def test_cli_table_json_and_figure(tmp_path, rti_btf, capsys):
    f, png = tmp_path / "b.npz", tmp_path / "fig.png"
    linbtf.io.write(f, rti_btf)
    capsys.readouterr()
    assert (
        main(["evaluate", str(f), "--holdout", "every:4", "--rank", "3,5", "--color-model", "rgb,ubo2014", "-q"]) == 0
    )
    lines = capsys.readouterr().out.strip().splitlines()
    names = [ln.split("  ")[0].strip() for ln in lines[2:]]
    assert names == [
        "model r=3 rgb",
        "model r=5 rgb",
        "model r=3 ubo2014",
        "model r=5 ubo2014",
        "ptm",
        "hsh2",
        "hsh3",
        "nearest",
        "knn",
    ]
    assert f"7 of {rti_btf.n} directions held out" in lines[0]
    assert (
        main(
            [
                "evaluate",
                str(f),
                "--holdout",
                "random:0.3",
                "--seed",
                "2",
                "--rank",
                "4",
                "--color-model",
                "rgb",
                "--baselines",
                "hsh3,knn",
                "--method",
                "nearest",
                "--json",
                "-o",
                str(png),
                "-q",
            ]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert out["render_method"] == "nearest" and out["figure"] == str(png) and png.stat().st_size > 1000
    assert [m["name"] for m in out["methods"]] == ["model r=4 rgb", "hsh3", "knn"]
    held = parse_holdout("random:0.3", rti_btf.n, seed=2)[0].tolist()
    assert out["held_out_rows"] == held
    for m in out["methods"]:
        assert [d["row"] for d in m["per_direction"]] == held
        assert m["mean_psnr"] == pytest.approx(np.mean([d["psnr"] for d in m["per_direction"]]))
        assert 0 < m["mean_ssim"] <= 1
    assert main(["evaluate", str(f), "--holdout", "every:4", "--rank", "3,3/1/1", "--baselines", "none", "-q"]) == 0
    names = [ln.split("  ")[0].strip() for ln in capsys.readouterr().out.strip().splitlines()[2:]]
    assert names == ["model r=3 ubo2014", "model r=3/1/1 ubo2014"]
    assert main(["evaluate", str(f), "--holdout", "loo", "--rank", "2", "--baselines", "none", "--json", "-q"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["folds"] == rti_btf.n and len(out["methods"][0]["per_direction"]) == rti_btf.n


def test_method_passes_through_to_render(rti_btf, monkeypatch):
    """The render method reaches linbtf.render.texture unchanged; a method render adds later is accepted."""
    seen = []
    real = render.texture

    def spy(source, light, view, **kw):
        seen.append(kw.get("method", "<default>"))
        return real(
            source,
            light,
            view,
            rank=kw.get("rank"),
            **({} if kw.get("method") in (None, "later") else {"method": kw["method"]}),
        )

    monkeypatch.setattr(render, "texture", spy)
    evaluate(rti_btf, holdout="rows:3", ranks=(2,), color_models=("rgb",), baselines=())
    assert seen == ["<default>"]
    evaluate(rti_btf, holdout="rows:3", ranks=(2,), color_models=("rgb",), baselines=(), method="smooth")
    assert seen[1:] == ["smooth"]
    # a name render.METHODS lists only from now on ("smooth" is in it already, so proves nothing)
    monkeypatch.setattr(render, "METHODS", tuple(render.METHODS) + ("later",))
    seen.clear()
    evaluate(rti_btf, holdout="rows:3", ranks=(2,), color_models=("rgb",), baselines=(), method="later")
    assert seen == ["later"]


# -- real photographs --------------------------------------------------------------------------------


def test_rti_lion_every_fifth_light():
    from linbtf.io.photographs import import_photographs
    from linbtf.io.psm import find_shared_data

    folder = find_shared_data("rti-lion", "dirs.lp")
    if folder is None:
        pytest.skip("rti-lion not found (shared/data/rti-lion beside the repository)")
    btf = import_photographs(folder)
    ev = evaluate(btf, holdout="every:5", ranks=(9,), color_models=("rgb",))
    assert len(ev.held_out) == 48
    for r in ev.results:
        assert not r.skipped and len(r.psnr) == 48
        assert 18 < r.mean_psnr < 45 and 0.5 < r.mean_ssim <= 1 and r.worst_psnr <= r.mean_psnr
    assert ev.result("hsh3").bytes_per_pixel == 108
    # measured 2026: model 27.3, PTM 25.7, HSH3 26.1, nearest 28.4, kNN 32.5 dB
    assert ev.result("knn").mean_psnr > ev.result("nearest").mean_psnr
    assert ev.result("hsh3").mean_psnr > ev.result("hsh2").mean_psnr


def test_fit_colour_model_out_of_core(tmp_path, capsys):
    btf = rank1_rgb_btf()
    f, z = tmp_path / "r1.npz", tmp_path / "r1.zarr"
    linbtf.io.write(f, btf)
    assert main(["convert", str(f), str(z)]) == 0
    capsys.readouterr()
    assert (
        main(
            ["fit", str(z), "--rank", "1", "--color-model", "rgb", "--checkpoint", str(tmp_path / "ck"), "--json", "-q"]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert out["out_of_core"] and out["color_model"] == "rgb" and set(out["relative_error"]) == {"R", "G", "B"}
    assert (
        main(["fit", str(z), "--rank", "1", "--color-model", "auto", "--checkpoint", str(tmp_path / "ck2"), "-q"]) == 2
    )
    assert "in memory" in capsys.readouterr().err
    assert main(["fit", str(f), "--rank", "1", "--color-model", "auto", "--channel", "R", "-q"]) == 2
