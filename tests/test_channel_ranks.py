"""Per-channel ranks (a 21/1/1 model) through every reader: one rule, ``linbtf.model.channel_ranks``.

A model whose channels keep different numbers of components (log Y at 5, each chroma channel at 1)
is what ``linbtf evaluate --rank 5/1/1`` measures best on the lion; ``fit`` and ``convert`` write it
and ``compare``, ``export``, the viewer, ``.btf`` and the Mitsuba tables read it at each channel's
own rank. The references are independent of the readers: Eckart-Young (a channel's truncation
error from its singular values and ``||B||^2``), ``linbtf.render.texture`` of the truncated model,
and the counts in the files. The controls: the same readers at the smallest rank (what compare and
the viewer did before) are measurably off.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

import linbtf
from linbtf.cli import main
from linbtf.errors import RankError
from linbtf.model import channel_ranks, rank_label, rank_value
from linbtf.render import texture
from linbtf.sampling import spherical_to_cartesian
from linbtf.workflows import compare


@pytest.fixture(scope="module")
def leather(small_sampling):
    btf = linbtf.synth.material("leather", (6, 8), sampling=small_sampling, rng=3)
    model = linbtf.fit(btf, 7, method="exact")
    return btf, model, model.truncate([7, 1, 2])


def test_the_rule_of_channel_ranks():
    own = {"logY": 21, "U/Y": 1, "V/Y": 1}
    assert channel_ranks(own) == own
    assert channel_ranks(own, 9) == {"logY": 9, "U/Y": 1, "V/Y": 1}  # each at most its own
    assert channel_ranks(own, [4, 1, 1]) == {"logY": 4, "U/Y": 1, "V/Y": 1}
    assert channel_ranks(own, {"logY": 3}) == {"logY": 3, "U/Y": 1, "V/Y": 1}
    assert rank_label(own) == "21/1/1" and rank_label({"R": 8, "G": 8}) == "8" and rank_label(5) == "5"
    assert rank_value(own) == [21, 1, 1] and rank_value({"R": 8, "G": 8}) == 8
    for bad, match in [
        (0, r"in \[1, 21\]"),
        (22, r"in \[1, 21\].*21/1/1"),
        (True, "integer"),
        ([4, 1], "2 ranks"),
        ([4, 2, 1], "channel U/Y .* in \\[1, 1\\]"),
        ({"Z": 1}, "does not have"),
    ]:
        with pytest.raises(RankError, match=match):
            channel_ranks(own, bad)


def test_compare_reads_each_channel_at_its_own_rank(leather):
    btf, full, cut = leather
    c = compare(btf, cut)
    assert c.rank == [7, 1, 2]
    # Eckart-Young: the fitted channel's relative error from its singular values (an exact fit).
    got = c.fitted_channel_error["relative_error"]
    for ch, k in cut.ranks.items():
        assert got[ch] == pytest.approx(float(full[ch].error_curve()[k]), rel=1e-4), ch
    # Control: the model at its smallest rank, what compare read before, has a larger log Y error.
    low = compare(btf, full.truncate(1))
    assert low.fitted_channel_error["relative_error"]["logY"] > 1.5 * got["logY"]
    # An explicit rank caps every channel: 3 -> 3/1/2.
    assert compare(btf, cut, rank=3).rank == [3, 1, 2]


def test_viewer_packs_each_channel_at_its_own_rank(leather):
    from linbtf.view import pack
    from test_view import decode_packed

    _, full, cut = leather
    p = pack(cut, precision="f16")
    assert p.meta["rank"] == 7 and p.meta["ranks"] == [7, 1, 2]
    light = spherical_to_cartesian(np.radians(40), np.radians(70))
    view = spherical_to_cartesian(np.radians(20), np.radians(-100))
    rows, w = linbtf.render.pair_interpolator(cut.sampling).weights(light, view)
    got = decode_packed(p, light, view, rows, w)
    want = texture(cut, light, view)
    rel = np.abs(got - want).max() / np.abs(want).max()
    assert rel < 20 * 2.0**-11, rel
    # Control: every channel at the smallest rank (the packing before) is far off.
    low = texture(cut, light, view, rank=1)
    assert np.abs(low - want).max() / np.abs(want).max() > 20 * rel


def test_render_tables_take_a_common_rank_beyond_a_channel(leather):
    from linbtf.render.material import Material, RenderError

    _, _, cut = leather
    m = Material(cut, rank=5)  # log Y at 5, the chroma at their own 1 and 2
    light = spherical_to_cartesian(np.radians([30, 50]), np.radians([10, 120]))
    view = spherical_to_cartesian(np.radians([10, 40]), np.radians([200, 5]))
    uv, cos_out = np.array([[0.3, 0.6], [0.8, 0.1]]), np.array([0.9, 0.5])
    want = Material(cut.truncate([5, 1, 2])).eval(light, view, uv, cos_out)
    np.testing.assert_allclose(m.eval(light, view, uv, cos_out), want, rtol=1e-6)
    # Control: the model at its own ranks (log Y at 7) differs.
    assert np.abs(Material(cut).eval(light, view, uv, cos_out) - want).max() > 1e-4 * np.abs(want).max()
    with pytest.raises(RenderError, match=r"in \[1, 7\]"):
        Material(cut, rank=8)
    pytest.importorskip("drjit")
    from linbtf.render.tables import KernelTables

    t = KernelTables(cut, rank=5)
    assert sorted(t.r4.values()) == [4, 4, 8]  # 5 -> 8, 1 -> 4, 2 -> 4 (packets of 4)


def test_fit_convert_export_view_chain_on_the_cli(leather, tmp_path, capsys):
    btf, full, _ = leather
    src = linbtf.io.write(tmp_path / "l.npz", btf)
    m = tmp_path / "m.npz"
    assert main(["fit", str(src), "--rank", "6/1/2", "-o", str(m), "-q"]) == 0
    assert "rank 6/1/2" in capsys.readouterr().out
    model = linbtf.io.read(m)
    assert model.ranks == {"logY": 6, "U/Y": 1, "V/Y": 2}
    np.testing.assert_allclose(model["logY"].S, full["logY"].S[:6], rtol=1e-4)
    # Several: one fit at the largest, each written NAME-rK.
    assert main(["fit", str(src), "--rank", "3,6/1/2", "-o", str(tmp_path / "s.npz"), "-q"]) == 0
    capsys.readouterr()
    assert linbtf.io.read(tmp_path / "s-r6-1-2.npz").ranks == {"logY": 6, "U/Y": 1, "V/Y": 2}
    assert linbtf.io.read(tmp_path / "s-r3.npz").ranks == {"logY": 3, "U/Y": 3, "V/Y": 3}
    # convert cuts per channel, through .btf too.
    b = tmp_path / "c.btf"
    assert main(["convert", str(m), str(b), "--rank", "4/1/1", "-q"]) == 0
    capsys.readouterr()
    assert linbtf.io.open_btf(b).ranks == {"logY": 4, "U/Y": 1, "V/Y": 1}
    assert main(["compare", str(src), str(b), "--json", "-q"]) == 0
    assert json.loads(capsys.readouterr().out)["rank"] == [4, 1, 1]
    # export, with the smooth method (whose line once failed to print) and a per-channel rank.
    png = tmp_path / "e.png"
    assert main(["export", str(m), "--light", "0.3,0.2,0.93", "--method", "smooth", "-o", str(png)]) == 0
    out = capsys.readouterr().out
    assert png.is_file() and "smooth angular model over" in out and "rank 6/1/2" in out
    assert main(["export", str(m), "--light", "1", "--rank", "2/1/1", "-o", str(tmp_path / "e2.png")]) == 0
    assert "rank 2/1/1" in capsys.readouterr().out
    assert main(["view", str(m), "--out", str(tmp_path / "v"), "--json", "-q"]) == 0
    assert json.loads(capsys.readouterr().out)["rank"] == [6, 1, 2]


@pytest.mark.parametrize(
    "argv, message",
    [
        (["fit", "{src}", "--rank", "6/1"], "2 ranks for the 3 channels of ubo2014"),
        (["fit", "{src}", "--rank", "6/1/1", "--channel", "logY"], "--channel fits logY alone"),
        (["fit", "{src}", "--rank", "6/0/1"], "0 must be at least 1"),
        (["convert", "{m}", "{out}", "--rank", "8/1/1"], r"rank 8 .*rank-6 model.*choose 1..6"),
        (["export", "{m}", "--rank", "7", "-o", "{png}"], r"in \[1, 6\]"),
    ],
)
def test_bad_per_channel_ranks_exit_2_with_one_line(leather, tmp_path, capsys, argv, message):
    btf, full, _ = leather
    src = linbtf.io.write(tmp_path / "l.npz", btf)
    m = linbtf.io.write(tmp_path / "m.npz", full.truncate([6, 1, 1]))
    names = {"src": src, "m": m, "out": tmp_path / "o.npz", "png": tmp_path / "o.png"}
    code = None
    try:
        code = main([a.format(**names) for a in argv])
    except SystemExit as exc:  # argparse's own refusals
        code = exc.code
    err = capsys.readouterr().err
    # One line names what is wrong (argparse's refusals print their usage above it).
    last = err.strip().splitlines()[-1]
    assert code == 2 and "Traceback" not in err and "internal error" not in err
    assert last.startswith("linbtf ") and re.search(message, last), err
    assert not (tmp_path / "o.npz").exists() and not (tmp_path / "o.png").exists()
