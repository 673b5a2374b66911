"""The Zarr native store: round trips, lazy access, streamed writes, refusals, interrupted writes."""

import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import linbtf
from linbtf.basis import train
from linbtf.errors import FormatError, NonFiniteError, ShapeError
from linbtf.io import store


@pytest.fixture(scope="module")
def btf(small_sampling):
    rng = np.random.default_rng(3)
    data = rng.random((3, small_sampling.n, 20 * 30), dtype=np.float32) + 0.1
    return linbtf.Btf(
        data,
        sampling=small_sampling,
        shape=(20, 30),
        channels=("R", "G", "B"),
        name="noise",
        meta={"kind": "test", "seed": 3},
    )


def test_btf_round_trip_is_exact(btf, tmp_path):
    p = store.write_store(tmp_path / "b.zarr", btf)
    assert store.is_store(p)
    back = store.read_store(p)
    assert np.array_equal(back.data, btf.data) and back.data.dtype == np.float32
    assert back.sampling == btf.sampling and back.shape == btf.shape and back.channels == btf.channels
    assert back.meta == btf.meta and back.name == btf.name


def test_model_and_basis_round_trip(btf, tmp_path):
    model = linbtf.fit(btf, 8)
    back = store.read_store(store.write_store(tmp_path / "m.zarr", model))
    for ch, cm in model.channels.items():
        for a in ("U", "S", "V"):
            assert np.array_equal(getattr(back.channels[ch], a), getattr(cm, a))
        assert back.channels[ch].norm2 == cm.norm2
    basis = train([model], 5)
    bb = store.read_store(store.write_store(tmp_path / "basis.zarr", basis))
    assert np.array_equal(bb.U, basis.U) and bb.materials == basis.materials
    # open_store returns models and bases whole; only BTFs are lazy
    assert isinstance(store.open_store(tmp_path / "basis.zarr"), type(basis))


def test_lazy_handle_reads_blocks_without_the_whole(btf, tmp_path):
    h = store.open_store(store.write_store(tmp_path / "b.zarr", btf))
    assert isinstance(h, store.BtfStore) and (h.n, h.m) == (btf.n, btf.m)
    got = np.concatenate([h.columns("G", a, b) for a, b in h.blocks("G", width=77)], axis=1)
    assert np.array_equal(got, btf.matrix("G"))
    pytest.importorskip("dask", reason="the optional extra 'dask' (pip install 'linbtf[dask]')")
    assert np.array_equal(h.dask(2).compute(), btf.data[2])
    with pytest.raises(ShapeError, match="no channel 'X'"):
        h.columns("X", 0, 1)


def test_chunks_balance_rows_and_columns():
    (cr, cc), (sr, sc) = store.data_chunks(22801, 160000)
    assert cc == sc and sc % store.COLUMN_ALIGN == 0  # inner chunks as wide as the shard
    assert sr >= 22801 and sr % cr == 0 and sr - 22801 < cr  # a shard spans every row, padded < 1 chunk
    assert 0.5 * store.SHARD_BYTES <= sr * sc * 4 <= store.SHARD_BYTES
    assert 0.5 * store.INNER_BYTES <= cr * cc * 4 <= store.INNER_BYTES
    assert store.data_chunks(6561, 576)[1] == (6667, 576)  # a narrow matrix: one shard, no padding
    assert store.data_chunks(10, 7) == ((10, 7), (10, 7))


def test_streamed_write_equals_in_memory(btf, tmp_path):
    with store.create_btf_store(tmp_path / "s.zarr", btf.sampling, btf.shape, channels=btf.channels) as w:
        for a in range(0, btf.m, 128):
            w.write_columns(a, btf.data[:, :, a : a + 128])
    assert np.array_equal(store.read_store(tmp_path / "s.zarr").data, btf.data)


def test_streamed_write_refuses_gaps_and_bad_blocks(btf, tmp_path):
    p = tmp_path / "gap.zarr"
    with pytest.raises(ShapeError, match="never written"):
        with store.create_btf_store(p, btf.sampling, btf.shape, channels=btf.channels) as w:
            w.write_columns(0, btf.data[:, :, :100])
    assert not p.exists() and list(tmp_path.iterdir()) == []  # no partial store, no debris
    with store.create_btf_store(tmp_path / "x.zarr", btf.sampling, btf.shape, channels=btf.channels) as w:
        with pytest.raises(ShapeError, match="does not fit"):
            w.write_columns(btf.m - 3, btf.data[:, :, :10])
        bad = btf.data[:, :, :10].copy()
        bad[0, 0, 0] = np.nan
        with pytest.raises(NonFiniteError, match="NaN"):
            w.write_columns(0, bad)
        w.write_columns(0, btf.data)


def test_refusals_name_the_problem(btf, tmp_path):
    with pytest.raises(FormatError, match="not a Zarr store"):
        store.read_store(tmp_path)
    p = store.write_store(tmp_path / "b.zarr", btf)
    meta = json.loads((p / "zarr.json").read_text())
    for field, value, message in (
        ("complete", False, "incomplete store"),
        ("version", 99, "version"),
        ("format", "other", "format"),
    ):
        broken = json.loads(json.dumps(meta))
        broken["attributes"]["linbtf"][field] = value
        (p / "zarr.json").write_text(json.dumps(broken))
        with pytest.raises(FormatError, match=message):
            store.read_store(p)
    broken = json.loads(json.dumps(meta))
    broken["attributes"]["linbtf"]["shape"] = [10, 30]
    (p / "zarr.json").write_text(json.dumps(broken))
    with pytest.raises(FormatError, match="'data' is"):
        store.open_store(p)
    (p / "zarr.json").write_text(json.dumps(meta))
    assert np.array_equal(store.read_store(p).data, btf.data)  # control: the intact header reads


_WRITER = """
import sys, numpy as np, linbtf
from linbtf.io import store
s = linbtf.sampling.ubo2003()
with store.create_btf_store(sys.argv[1], s, (64, 1024), channels=("Y",)) as w:
    block = np.ones((1, s.n, w.block_columns), np.float32)
    print("started", flush=True)
    for a in range(0, 64 * 1024, w.block_columns):
        w.write_columns(a, block[:, :, :min(w.block_columns, 64 * 1024 - a)])
"""


def test_killed_writer_leaves_the_old_store(btf, tmp_path):
    p = tmp_path / "k.zarr"
    store.write_store(p, btf)
    proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(p)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "started"
    time.sleep(0.5)  # mid-way through 1.7 GB of blocks
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert np.array_equal(store.read_store(p).data, btf.data)  # the old store, intact
    debris = list(tmp_path.glob(".k.zarr.*.part"))
    assert debris  # the killed write was under way...
    for d in debris:  # ...and never reads as valid
        assert not store.is_store(d)
        with pytest.raises(FormatError):
            store.read_store(d)


def _layout1(n, m, itemsize=4):
    """What linbtf wrote before layout 2: square 256 x 256 inner chunks in shards of ~SHARD_BYTES."""
    cr, cc = min(256, n), min(256, m)
    rows = -(-n // cr) * cr
    cols = min(max(cc, (store.SHARD_BYTES // (rows * itemsize)) // cc * cc), -(-m // cc) * cc)
    return (cr, cc), (rows, cols)


@pytest.fixture
def sharded(small_sampling, tmp_path, monkeypatch):
    """A two-channel store of several shards of 256 columns, the last one partial (713 = 2 x 256 + 201)."""
    monkeypatch.setattr(store, "SHARD_BYTES", 4 * 512 * 256)
    rng = np.random.default_rng(5)
    btf = linbtf.Btf(
        rng.random((2, small_sampling.n, 23 * 31), dtype=np.float32),
        sampling=small_sampling,
        shape=(23, 31),
        channels=("a", "b"),
        color_model="custom",
    )
    return btf, store.write_store(tmp_path / "s.zarr", btf)


def test_a_shard_file_is_its_column_block(sharded):
    """Layout 2 as the format defines it: shard bytes before the index = the block in C order (zarr wrote them)."""
    btf, path = sharded
    h = store.open_store(path)
    assert h.layout == store.STORE_LAYOUT == 2 and h.block_columns == 256 and h.m == 713
    rows = h.data.shards[1]
    for si in range(3):
        raw = np.fromfile(path / "data" / "c" / "1" / "0" / str(si), dtype="<f4", count=rows * 256)
        block = raw.reshape(rows, 256)[: h.n, : min(256, h.m - 256 * si)]
        assert np.array_equal(block, btf.data[1][:, 256 * si : 256 * si + block.shape[1]])


def test_mapped_reads_equal_the_data(sharded):
    btf, path = sharded
    h = store.open_store(path)
    assert h.zero_copy
    for c in (0, 1):
        for a, b in ((0, 256), (256, 512), (512, 713), (0, 713), (100, 600), (300, 400), (700, 713), (5, 5)):
            assert np.array_equal(h.columns(c, a, b), btf.data[c][:, a:b]), (c, a, b)
    one = h.columns(0, 256, 512)  # within a shard: a read-only view of the mapped file
    assert not one.flags.writeable and not one.flags.owndata
    with pytest.raises(ValueError):
        one[0, 0] = 1.0
    assert h.columns(0, 0, 713).flags.owndata  # across shards: one copy into a new array


def test_layout_1_stores_still_read(small_sampling, tmp_path, monkeypatch, caplog):
    """A store written before layout 2 reads the same values, through zarr's decoder."""
    monkeypatch.setattr(store, "SHARD_BYTES", 4 * 512 * 256)
    monkeypatch.setattr(store, "data_chunks", _layout1)
    rng = np.random.default_rng(6)
    btf = linbtf.Btf(
        rng.random((1, small_sampling.n, 23 * 31), dtype=np.float32),
        sampling=small_sampling,
        shape=(23, 31),
        channels=("a",),
        color_model="custom",
    )
    p = store.write_store(tmp_path / "old.zarr", btf)
    meta = json.loads((p / "zarr.json").read_text())
    del meta["attributes"]["linbtf"]["store_layout"]  # as the old writer left it
    (p / "zarr.json").write_text(json.dumps(meta))
    h = store.open_store(p)
    assert h.layout == 1 and h.data.chunks == (1, 256, 256) and not h.zero_copy
    for a, b in ((0, 256), (0, 713), (100, 600), (512, 713)):
        assert np.array_equal(h.columns(0, a, b), btf.data[0][:, a:b])
    from linbtf import scale

    exact = np.linalg.svd(btf.data[0].astype(np.float64), compute_uv=False)[:3]
    got = scale.svd(h, 3, method="gram", memory="64M", progress=False).S  # the passes read it too
    np.testing.assert_allclose(got, exact, rtol=1e-5)
    assert "store layout 1 reads through zarr's decoder" in caplog.text and "linbtf convert" in caplog.text
    # `linbtf convert OLD.zarr NEW.zarr` rewrites it in layout 2, streamed, everything kept.
    from linbtf.cli import main

    monkeypatch.undo()
    monkeypatch.setattr(store, "SHARD_BYTES", 4 * 361 * 256)
    assert main(["convert", str(tmp_path / "old.zarr"), str(tmp_path / "new.zarr")]) == 0
    new = store.open_store(tmp_path / "new.zarr")
    assert new.layout == 2 and new.zero_copy and new.block_columns == 256
    caplog.clear()
    scale.svd(new, 3, method="gram", memory="64M", progress=False)
    assert "store layout" not in caplog.text  # control: no warning for layout 2
    back = new.to_btf()
    assert np.array_equal(back.data, btf.data) and back.sampling == btf.sampling and back.meta == btf.meta
    assert (back.channels, back.color_model, back.name, back.shape) == (btf.channels, "custom", btf.name, (23, 31))


def test_damaged_shards_are_named(sharded):
    btf, path = sharded
    h = store.open_store(path)
    shard = path / "data" / "c" / "1" / "0" / "1"
    raw = shard.read_bytes()
    shard.write_bytes(raw[:10])
    with pytest.raises(FormatError, match="shorter than its chunk index"):
        h.columns(1, 256, 512)
    shard.write_bytes(raw[:-2000])  # the index read from the wrong place
    with pytest.raises(FormatError, match=r"s.zarr/data/c/1/0/1: damaged shard of channel 'b' \(columns 256..511\)"):
        h.columns(1, 256, 512)
    # One flipped bit in the index: the mapped read checks its CRC32C as zarr does, and names the shard.
    bad = bytearray(raw)
    bad[-10] ^= 1
    shard.write_bytes(bytes(bad))
    for a, b in ((256, 512), (300, 400), (0, 713)):
        with pytest.raises(FormatError, match="checksum of its chunk index"):
            h.columns(1, a, b)
    with pytest.raises(FormatError, match=r"data/c/1/0/1 \(chunk \(1, 0, 1\)\)"):
        store.read_store(path)  # whole reads find the damaged chunk too
    shard.write_bytes(raw)
    assert np.array_equal(h.columns(1, 256, 512), btf.data[1][:, 256:512])  # negative control
