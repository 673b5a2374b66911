import json
import zipfile

import numpy as np
import pytest

import linbtf
from linbtf import io
from linbtf.errors import ArgumentError, FormatError, NonFiniteError


def test_btf_round_trip_exact(tmp_path, wood_small):
    p = io.write(tmp_path / "w.npz", wood_small)
    b = io.read(p)
    np.testing.assert_array_equal(b.data, wood_small.data)
    assert b.sampling == wood_small.sampling and b.shape == wood_small.shape
    assert b.channels == wood_small.channels and b.color_model == "rgb"
    assert b.meta["params"] == wood_small.meta["params"]


def test_model_round_trip_exact(tmp_path, wood_small):
    m = linbtf.fit(wood_small, 5)
    m2 = io.read(io.write(tmp_path / "m.npz", m))
    for ch in m.channels:
        np.testing.assert_array_equal(m2[ch].U, m[ch].U)
        np.testing.assert_array_equal(m2[ch].V, m[ch].V)
        np.testing.assert_array_equal(m2[ch].spectrum, m[ch].spectrum)
        assert m2[ch].norm2 == m[ch].norm2
    assert m2.relative_error() == m.relative_error()


def test_truncated_file(tmp_path, wood_small):
    p = io.write(tmp_path / "w.npz", wood_small)
    raw = p.read_bytes()
    cut = tmp_path / "cut.npz"
    cut.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(FormatError, match="cut.npz"):
        io.read(cut)


def test_wrong_signature(tmp_path):
    p = tmp_path / "x.npz"
    p.write_bytes(b"!DFMF08FCR" + bytes(100))
    with pytest.raises(FormatError, match="no zip signature"):
        io.npz.read(p)
    # io.read goes by content: a (broken) UBO file, whatever its extension.
    with pytest.raises(FormatError, match="x.npz: meta block"):
        io.read(p)


def test_foreign_npz(tmp_path):
    p = tmp_path / "plain.npz"
    np.savez(p, a=np.zeros(3))
    with pytest.raises(FormatError, match="__linbtf__"):
        io.read(p)


def test_inconsistent_content_is_named(tmp_path, wood_small):
    p = io.write(tmp_path / "w.npz", wood_small)
    with zipfile.ZipFile(p) as z:
        entries = {n: z.read(n) for n in z.namelist()}
    bad = tmp_path / "bad.npz"
    with zipfile.ZipFile(bad, "w") as z:
        for n, data in entries.items():
            if n != "data.npy":
                z.writestr(n, data)
        import io as _io

        buf = _io.BytesIO()
        np.save(buf, wood_small.data[:, :10])
        z.writestr("data.npy", buf.getvalue())
    with pytest.raises(FormatError, match="bad.npz.*rows"):
        io.read(bad)


def test_missing_file(tmp_path):
    with pytest.raises(FormatError, match="no such file"):
        io.read(tmp_path / "nope.npz")


def test_interrupted_write_leaves_old_file(tmp_path, wood_small, monkeypatch):
    p = io.write(tmp_path / "w.npz", wood_small)
    before = p.read_bytes()

    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(np, "savez", boom)
    with pytest.raises(KeyboardInterrupt):
        io.write(p, linbtf.fit(wood_small, 2))
    assert p.read_bytes() == before
    assert [f.name for f in tmp_path.iterdir()] == ["w.npz"]  # no temporary left behind


def test_write_refuses_other_objects(tmp_path):
    with pytest.raises(ArgumentError, match="expected a Btf"):  # the type basis.train and write_dfmf raise
        io.write(tmp_path / "x.npz", np.zeros(3))
    assert not (tmp_path / "x.npz").exists()


def test_non_finite_values_are_a_non_finite_error(tmp_path, wood_small):
    """A .npz whose values were edited to NaN/Inf reads as NonFiniteError naming file and entry, not as a
    FormatError (the archive itself is sound)."""
    from linbtf.io.npz import encode

    header, arrays = encode(wood_small)
    arrays["data"] = arrays["data"].copy()
    arrays["data"][2, 3, 4] = np.inf
    arrays["__linbtf__"] = np.frombuffer(json.dumps(header).encode("utf-8"), dtype=np.uint8)
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(NonFiniteError, match=r"bad\.npz.*channel 'B', row 3, column 4") as info:
        io.read(tmp_path / "bad.npz")
    assert not isinstance(info.value, FormatError)
    arrays["data"][2, 3, 4] = wood_small.data[2, 3, 4]  # negative control: the same archive, finite
    np.savez(tmp_path / "good.npz", **arrays)
    np.testing.assert_array_equal(io.read(tmp_path / "good.npz").data, wood_small.data)


def test_fuzz_found_zip_flags_are_format_errors(tmp_path, wood_small):
    """zipfile raises RuntimeError for a member flagged as encrypted (found by tests/test_io_fuzz.py)."""
    p = io.write(tmp_path / "w.npz", wood_small)
    raw = bytearray(p.read_bytes())
    i = raw.index(b"PK\x01\x02")  # first central-directory entry
    raw[i + 8] |= 1  # general purpose flag bit 0: encrypted
    bad = tmp_path / "enc.npz"
    bad.write_bytes(bytes(raw))
    with pytest.raises(FormatError, match="enc.npz: corrupt or truncated archive .*encrypted"):
        io.read(bad)
