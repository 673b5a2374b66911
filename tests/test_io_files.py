"""linbtf.io.read / write / detect / convert: formats by content, formats by extension or format=."""

import numpy as np
import pytest

import linbtf
from linbtf import io
from linbtf.errors import ArgumentError, FormatError, LinbtfError, RankError

F32 = np.finfo(np.float32).eps


def test_read_goes_by_content_not_extension(tmp_path, wood_small):
    model = linbtf.fit(wood_small, 3)
    npz_named_btf = io.npz.write(tmp_path / "really-npz.btf", wood_small)
    assert io.detect(npz_named_btf) == "npz"
    np.testing.assert_array_equal(io.read(npz_named_btf).data, wood_small.data)
    btf_named_npz = io.write(tmp_path / "really-btf.npz", model, format="dfmf")
    assert io.detect(btf_named_npz) == "btf"
    assert io.read(btf_named_npz, kind="model").ranks == model.ranks
    store_dir = io.write(tmp_path / "plain-folder", model, format="zarr")  # a store without .zarr
    assert io.detect(store_dir) == "zarr"
    assert io.read(store_dir).ranks == model.ranks


def test_kind_checks(tmp_path, wood_small):
    p = io.write(tmp_path / "b.npz", wood_small)
    assert isinstance(io.read(p, kind="btf"), linbtf.Btf)
    with pytest.raises(FormatError, match="b.npz holds a Btf, not a LinearModel"):
        io.read(p, kind="model")
    with pytest.raises(LinbtfError, match="kind must be"):
        io.read(p, kind="texture")
    q = io.write(tmp_path / "m.btf", linbtf.fit(wood_small, 2))
    with pytest.raises(FormatError, match="m.btf: a UBO .btf file holds a BTF, not a basis"):
        io.read(q, kind="basis")


def test_write_formats_and_refusals(tmp_path, wood_small):
    from linbtf.basis import train

    model = linbtf.fit(wood_small, 4, channel="logY")
    basis = train([model], 2, channel="logY")
    for ext in (".npz", ".zarr"):
        back = io.read(io.write(tmp_path / f"basis{ext}", basis))
        np.testing.assert_array_equal(back.U, basis.U)
    with pytest.raises(FormatError, match="a basis has no per-texel weights"):
        io.write(tmp_path / "basis.btf", basis)
    with pytest.raises(FormatError, match=r"x\.txt: unknown output extension '\.txt'"):
        io.write(tmp_path / "x.txt", wood_small)
    with pytest.raises(FormatError, match="cannot write format 'exr'"):
        io.write(tmp_path / "x.npz", wood_small, format="exr")
    # A model truncated on the way; a raw BTF needs a rank when full rank would be too large.
    p = io.write(tmp_path / "t.btf", linbtf.fit(wood_small, 6), rank=2)
    assert set(io.open_btf(p).ranks.values()) == {2}
    with pytest.raises(RankError, match="rank 999 outside"):
        io.write(tmp_path / "r.btf", wood_small, rank=999)
    with pytest.raises(RankError, match="rank True outside"):  # a bool is not a rank
        io.write(tmp_path / "r.btf", wood_small, rank=True)
    with pytest.raises(RankError, match=r"to rank 7 \(choose 1\.\.6\)"):
        io.write(tmp_path / "r.btf", linbtf.fit(wood_small, 6), rank=7)
    with pytest.raises(ArgumentError, match="applies to a .btf output"):
        io.write(tmp_path / "r.npz", wood_small, rank=2)
    with pytest.raises(ArgumentError, match="kind must be"):
        io.read(p, kind="texture")
    assert not any((tmp_path / n).exists() for n in ("r.btf", "r.npz"))


def test_full_rank_limit(tmp_path, wood_small, monkeypatch):
    from linbtf.io import files

    monkeypatch.setattr(files, "FULL_RANK_LIMIT", 10)
    with pytest.raises(LinbtfError, match="full-rank DFMF would hold 144 components .* pass rank=K"):
        io.write(tmp_path / "big.btf", wood_small)
    assert not (tmp_path / "big.btf").exists()


def test_detect_refuses_unknown_content(tmp_path):
    p = tmp_path / "x.bin"
    p.write_bytes(b"hello world")
    with pytest.raises(FormatError, match=r"x\.bin: unrecognised content"):
        io.read(p)
    with pytest.raises(FormatError, match="no such file"):
        io.read(tmp_path / "missing.btf")
    z = tmp_path / "other.zip"
    import zipfile

    with zipfile.ZipFile(z, "w") as zf:
        zf.writestr("readme.txt", "nothing")
    with pytest.raises(FormatError, match="other.zip: a zip archive that is neither"):
        io.read(z)


def test_convert_btf_to_zarr_streams_blocks(tmp_path, wood_small, monkeypatch):
    """.btf -> .zarr decodes column blocks into the store, never the whole BTF at once."""
    from linbtf.io import ubo

    src = io.write(tmp_path / "w.btf", wood_small, dtype="single")
    monkeypatch.setattr(ubo.UboFile, "to_btf", lambda *a, **k: pytest.fail("to_btf must not be called"))
    out = io.convert(src, tmp_path / "w.zarr")
    back = io.read(out)
    np.testing.assert_allclose(back.data, wood_small.data, atol=256 * F32 * float(np.abs(wood_small.data).max()))
    assert back.meta["ubo_color_model"] == 0 and back.meta["signature"] == "!DFMF08FCR"
