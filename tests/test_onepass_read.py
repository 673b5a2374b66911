"""One read of the data: every channel of a store from one read, and ``auto`` out of core from measured rates."""

import json
import time

import numpy as np
import pytest

import linbtf
from linbtf.cli import main
from linbtf.io import store
from linbtf.linalg import truncated_svd
from linbtf.scale import outofcore, rates
from linbtf.scale.channels import svd_channels
from linbtf.scale.database import fit_store
from linbtf.scale.source import ColumnSource, as_channels, as_source

EPS32 = float(np.finfo(np.float32).eps)
K = 12
FIT = "ubo2014"  # log Y, U/Y, V/Y: each channel computed from every stored RGB channel of a block
#: The throttled reader's rate: 1.5 MB/s, a tenth of what the one-pass update of this 361-row matrix computes
#: (about 15 to 25 MB/s of columns on the shared machine), so that the read binds even under load.
RATE = 1.5e6


@pytest.fixture(scope="module")
def rgb_store(small_sampling, tmp_path_factory):
    """An RGB store whose ubo2014 channels have slowly decaying spectra (positive: exp of a power law)."""
    rng = np.random.default_rng(7)
    n, shape = small_sampling.n, (40, 160)
    m = shape[0] * shape[1]
    r = min(n, m)
    U = np.linalg.qr(rng.standard_normal((n, r)))[0]
    data = []
    for c in range(3):
        V = np.linalg.qr(rng.standard_normal((m, r)))[0]
        s = 30 * np.arange(1, r + 1) ** -0.9
        data.append(np.exp(0.05 * (U * s) @ V.T + 0.1 * c))
    btf = linbtf.Btf(np.asarray(data, np.float32), sampling=small_sampling, shape=shape, color_model="rgb", name="rgb")
    st = store.write_store(tmp_path_factory.mktemp("read") / "rgb.zarr", btf)
    return store.BtfStore(st)


def _budget(n, m, k, width, channels=1):
    """A budget allowing blocks of about ``width`` columns per channel (several blocks), the planner's sizes."""
    l = min(n, m, k + max(20, k // 2))
    per = (
        outofcore.fixed_bytes(n, m, k, l, "one-pass")
        + outofcore.READER_BYTES
        + 12 * l * l * -(-m // width)
        + (outofcore.bytes_per_column(n, l, "one-pass") + 3 * 4 * n + 16 * n) * width
    )
    return channels * per


def _error(B, res):
    B64 = B.astype(np.float64)
    return float(np.linalg.norm(B64 - (res.U * res.S) @ res.V.T) / np.linalg.norm(B64))


def test_every_channel_from_one_read_equals_the_per_channel_fits(rgb_store):
    st = rgb_store
    mem = _budget(st.n, st.m, K, 512, channels=3)
    joint = svd_channels(st, K, color_model=FIT, memory=mem, progress=False)
    assert list(joint) == ["logY", "U/Y", "V/Y"]
    infos = [r.info for r in joint.values()]
    assert all(i.passes == 1 and i.read_shared_by == 3 and i.method == "one-pass" for i in infos)
    assert st.m // infos[0].block_columns >= 3  # several blocks: the shared read is a stream, not one block
    assert sum(i.bytes_read for i in infos) == st.nbytes  # each stored byte once
    per_channel_bytes = 0
    for ch, got in joint.items():
        src = as_source(st, ch, color_model=FIT)
        ref = outofcore.svd(src, K, method="one-pass", memory=mem // 3, progress=False)
        per_channel_bytes += ref.info.bytes_read
        n, m = st.n, st.m
        assert np.abs(got.U - ref.U).max() < 200 * EPS32
        assert np.abs(got.V - ref.V).max() < 200 * EPS32 * np.sqrt(m / n)
        assert np.allclose(got.S, ref.S, rtol=1e-5)
        # The estimate sqrt(||B||^2 - ||X_k||^2) / ||B|| cancels: float32 rounding of the long arrays moves it
        # by about eps32 / (2 err).
        err = ref.info.error_estimate
        assert got.info.error_estimate == pytest.approx(err, abs=10 * EPS32 / err)
        # The error against the exact SVD of the channel's matrix: within 1.05x of the six-pass method's.
        B = np.concatenate([src.read(a, b) for a, b in src.blocks(1024)], axis=1)
        six = truncated_svd(B, K, method="randomized", power_iters=2)
        s = np.linalg.svd(B.astype(np.float64), compute_uv=False)
        opt = float(np.sqrt(np.sum(s[K:] ** 2) / np.sum(s**2)))
        e1, e6 = _error(B, got), _error(B, six)
        assert e6 >= opt * (1 - 1e-4) and e1 <= 1.05 * e6, (ch, e1, e6, opt)
    # Negative control: the same channels fitted one after another read every stored channel for each.
    assert per_channel_bytes == 3 * st.nbytes


def test_fit_store_and_cli_one_pass_read_the_store_once(rgb_store, capsys):
    st = rgb_store
    mem = _budget(st.n, st.m, K, 512, channels=3)
    model = fit_store(st, K, method="one-pass", color_model=FIT, memory=mem, progress=False)
    assert sum(i.bytes_read for i in model.infos.values()) <= 1.1 * st.nbytes
    args = ["fit", str(st.path), "--rank", str(K), "--method", "one-pass", "--memory", str(mem), "--json", "-q"]
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["out_of_core"] and out["passes"] == {"logY": 1, "U/Y": 1, "V/Y": 1}
    assert out["bytes_read"] <= 1.1 * st.nbytes


def _throttled(B: np.ndarray, rate: float) -> ColumnSource:
    """A ColumnSource reading B's columns at ``rate`` bytes per second (a sleep per block, as a slow disk)."""

    def reader(a, b):
        time.sleep(4.0 * B.shape[0] * (b - a) / rate)
        return B[:, a:b]

    return ColumnSource(reader, B.shape[0], B.shape[1], "throttled", align=256)


def test_auto_picks_one_pass_where_the_read_binds_and_the_multi_pass_method_in_the_cache(rgb_store):
    st = rgb_store
    B = as_source(st, "logY", color_model=FIT).read(0, st.m)
    slow = outofcore.svd(_throttled(B, RATE), K, method="auto", memory="64M", progress=False)
    auto = slow.info.auto
    assert slow.info.method == "one-pass" and auto["chose"] == "one-pass" and auto["binds"] == "the read"
    assert auto["predicted"]["one-pass"] < auto["predicted"]["randomized"]
    assert "MB/s" in slow.info.reason and "predicted" in slow.info.reason
    assert RATE / 2 < auto["read_rate"] <= RATE * 1.01  # the throttle, measured (less where compute adds)
    assert slow.info.bytes_read <= 1.1 * B.nbytes  # the sample is counted, and stays small
    # The prediction against the run it predicted (the sample's read, at most 1/32 of the data, included in
    # the run): within 1.5x either way, generous for the shared machine.
    assert auto["predicted"]["one-pass"] / 1.5 <= slow.info.seconds <= 1.5 * auto["predicted"]["one-pass"]
    # The same data in memory (an unthrottled, cached source): compute binds, the multi-pass method wins.
    fast = outofcore.svd(B, K, method="auto", memory="64M", progress=False)
    assert fast.info.method in ("randomized", "gram") and fast.info.auto["chose"] == fast.info.method
    assert fast.info.auto["predicted"]["one-pass"] > fast.info.auto["predicted"][fast.info.method]


def test_auto_on_a_store_in_the_cache_picks_the_predicted_faster_method_and_says_why(rgb_store, capsys):
    """Three channels of a cached store: the one read of every channel (one-pass) against three
    channel-by-channel multi-pass fits, each pass reading and converting every stored channel. Since the
    Gram update the two are within about 1.3x of each other at this size (one-pass measured the faster,
    0.65 to 0.8 s against 0.86 to 0.94 s), so the pick is the prediction's, and each is checked as such."""
    st = rgb_store
    mem = _budget(st.n, st.m, K, 512, channels=3)
    assert main(["fit", str(st.path), "--rank", str(K), "--memory", str(mem), "--json", "-q"]) == 0
    out = json.loads(capsys.readouterr().out)
    if not out["out_of_core"]:
        pytest.fail(f"the budget {mem} was meant to put the fit out of core: {out['why']}")
    chosen = out["auto"]["logY"]
    predicted = chosen["predicted"]
    multi = "gram" if "gram" in predicted else "randomized"  # the multi-pass candidate (gram where it was timed)
    assert chosen["chose"] == min(("one-pass", multi), key=predicted.get) == out["method"]["logY"]
    if chosen["chose"] == "one-pass":
        assert set(out["method"].values()) == {"one-pass"}  # every channel from the one read
    else:
        assert set(out["method"].values()) <= {"randomized", "gram"}
    assert chosen["read_rate"] > 0 and chosen["gemm_rate"] > 0
    assert "predicted" in out["reason"]["logY"]


def test_as_channels_reads_a_block_once_in_every_channel(rgb_store):
    src = as_channels(rgb_store, color_model=FIT)
    blk = src.read(0, 300)
    assert blk.shape == (3, rgb_store.n, 300) and src.bytes_per_column == 3 * 4 * rgb_store.n
    for c, ch in enumerate(src.channels):
        np.testing.assert_array_equal(blk[c], as_source(rgb_store, ch, color_model=FIT).read(0, 300))


def test_predict_adds_the_pipeline_ends_and_the_finishing_work_to_the_bound_of_a_pass():
    r = rates.Rates(
        read_rate=1e6,
        sample_bytes=0,
        sample_columns=256,
        bytes_per_column=1000,
        one_pass_seconds_per_column=1e-4,
        pass_seconds_per_column=1e-5,
        gram_seconds_per_column=float("nan"),
        gemm_rate=1e9,
    )
    m, w, l = 10_000, 500, 40
    t = rates.predict(r, m, block_columns=w, pass_block_columns=2 * w, one_pass_width=l)
    read, block_read = m * 1000 / 1e6, w * 1000 / 1e6  # 10 s, 0.5 s: the read binds
    assert t["one_pass_finish"] == pytest.approx(3 * 2.0 * m * l**2 / 1e9)
    assert t["one-pass"] == pytest.approx(read + min(block_read, w * 1e-4) + t["one_pass_finish"])
    assert t["randomized"] == pytest.approx(rates.RANDOMIZED_PASSES * (read + 2 * w * 1e-5))
    # Compute binding the one-pass method (a tenth of the read rate's cost per column): the read of the
    # first block is what is not hidden.
    fast = rates.predict(rates.Rates(**{**r.__dict__, "read_rate": 1e8}), m, block_columns=w, one_pass_width=l)
    assert fast["one-pass"] == pytest.approx(m * 1e-4 + w * 1000 / 1e8 + fast["one_pass_finish"])
