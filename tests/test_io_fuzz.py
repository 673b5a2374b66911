"""Fuzzing the binary readers with mutated valid files (hypothesis).

Every reader must answer a mutated file with a linbtf error (a
:class:`linbtf.errors.LinbtfError` subclass) or a valid object, never another
exception, never a hang, and within bounded memory. The quick subset runs in
the normal suite; the long suite (``-m fuzz``, ``make fuzz``) runs at least
10,000 cases on the UBO reader alone.

Targets: the UBO2014 ``.btf`` reader (DFMF and FMF headers, every scalar size,
rotations, colour models; the whole decoding path: header, every factor, a
texture, an ABRDF, the model and the whole BTF), linbtf's ``.npz`` reader, the
capture and demultiplexed files of ``linbtf multiplex`` (:mod:`linbtf.io.captures`,
through their own reader and the generic one), and the image decoders behind
the image sets.
"""

from __future__ import annotations

import io as _io
import os
import struct
import tempfile
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from PIL import Image

import linbtf
from linbtf import io
from linbtf.errors import LinbtfError
from linbtf.io.images import read_image

import ubo_bytes as ub

#: Peak Python-tracked memory allowed for one case (the seeds are a few kB).
MEMORY_LIMIT = 64 * 2**20
#: Expanded-BTF limit given to the readers: a mutated header may claim a big but consistent BTF.
MAX_BYTES = 16 * 2**20


def _ubo_seeds() -> list[bytes]:
    rng = np.random.default_rng(0)
    L, V = [(0.0, 0.0), (0.5, 0.25), (1.0, -2.0)], [(0.0, 0.0), (0.75, 1.5)]
    R, Q = 6, 6

    def f(k):
        return rng.normal(size=(R, k)), rng.normal(size=(Q, k)), np.arange(k, 0, -1.0)

    seeds = [ub.dfmf([f(2), f(3), f(1)], L, V, 3, 2, scalar=s) for s in (2, 4, 8)]
    seeds.append(ub.dfmf([f(2)] * 3, L, V, 3, 2, color_model=11, rotations=[np.eye(3)], version=3))
    seeds.append(ub.dfmf([f(1)] * 3, L, V, 2, 3, color_model=3, version=1))
    U, SxV = rng.normal(size=(3 * R, 2)) * 0.2, rng.normal(size=(Q, 2)) * 0.2
    seeds.append(ub.fmf(U, SxV, np.array([2.0, 1.0]), L, V, 3, 2, height_map=np.ones((2, 2)), drr=1))
    seeds.append(ub.fmf(U, SxV, np.array([2.0, 1.0]), L, V, 3, 2, signature=b"!FMF06FC", scalar=2))
    return seeds


def _npz_seed(wood) -> bytes:
    buf = tempfile.NamedTemporaryFile(suffix=".npz", delete=False)
    buf.close()
    small = wood.subset(np.arange(8)).crop(0, 0, 3, 2)
    b = io.npz.write(buf.name, linbtf.fit(small, 2, method="exact")).read_bytes()
    os.unlink(buf.name)
    return b


def _capture_seeds(wood) -> list[bytes]:
    """A capture file and a demultiplexed file (linbtf.io.captures) of a small part of a real sampling."""
    from linbtf.workflows.multiplex import demultiplex_captures, simulate_captures

    from linbtf.sampling import Sampling, ring_directions

    # 7 lights (an S-matrix order) x 2 views: rows of the wood's own data, on a grid of their own
    lights, views = ring_directions([20, 50], [3, 4]), ring_directions([0, 40], [1, 1])
    data = wood.crop(0, 0, 3, 2).data[:, :14]
    small = linbtf.Btf(data, Sampling.tensor(lights, views, name="seed"), (2, 3), color_model=wood.color_model)
    out = []
    for single in (False, True):
        c = simulate_captures(small, single=single, scale=0.5, rng=0)
        buf = tempfile.NamedTemporaryFile(suffix=".npz", delete=False)
        buf.close()
        out.append(io.write_captures(buf.name, c).read_bytes())
        if not single:
            out.append(io.write_captures(buf.name, demultiplex_captures(c).images).read_bytes())
        os.unlink(buf.name)
    return out


def _image_seeds() -> list[tuple[str, bytes]]:
    out = []
    codes = np.arange(4 * 3 * 3, dtype=np.uint8).reshape(4, 3, 3) * 7
    for fmt, ext in (("PNG", ".png"), ("TGA", ".tga"), ("JPEG", ".jpg")):
        buf = _io.BytesIO()
        Image.fromarray(codes).save(buf, format=fmt)
        out.append((ext, buf.getvalue()))
    return out


_INTERESTING = [0, 1, 2, 3, 4, 7, 8, 255, 256, 2**16 - 1, 2**31 - 1, 2**31, 2**32 - 1]


@st.composite
def mutated(draw, seeds):
    """A seed with 1-4 mutations: byte flips, u32 overwrites (interesting values), cuts, inserts, deletes."""
    raw = bytearray(draw(st.sampled_from(seeds)))
    for _ in range(draw(st.integers(1, 4))):
        if not raw:
            break
        op = draw(st.sampled_from(["flip", "u32", "cut", "insert", "delete", "byte"]))
        pos = draw(st.integers(0, len(raw) - 1))
        if op == "flip":
            raw[pos] ^= 1 << draw(st.integers(0, 7))
        elif op == "byte":
            raw[pos] = draw(st.integers(0, 255))
        elif op == "u32":
            v = draw(st.one_of(st.sampled_from(_INTERESTING), st.integers(0, 2**32 - 1)))
            raw[pos : pos + 4] = struct.pack("<I", v)
        elif op == "cut":
            del raw[pos:]
        elif op == "insert":
            raw[pos:pos] = draw(st.binary(min_size=1, max_size=16))
        else:
            del raw[pos : pos + draw(st.integers(1, 64))]
    return bytes(raw)


def _exercise_ubo(path: str) -> None:
    f = io.open_btf(path)
    f.header()
    f.check()
    f.texture(0)
    f.abrdf(0, 0)
    f.to_btf(max_bytes=MAX_BYTES)
    if not f.fmf.get("dynamic_range_reduced"):
        f.to_model()


def _exercise_npz(path: str) -> None:
    obj = io.npz.read(path)
    if isinstance(obj, linbtf.LinearModel):
        obj.reconstruct()


def _exercise_captures(path: str) -> None:
    """Every reader a capture or demultiplexed file meets: its own, the generic one (a BTF, or the hint), info's."""
    obj = io.read_captures(path)
    if isinstance(obj, io.Captures) and obj.truth is not None and obj.sampling is not None:
        obj.truth_btf()
    obj.summary() if isinstance(obj, io.Captures) else None
    io.read(path)


def _run_case(fn, path: str, raw: bytes) -> None:
    with open(path, "wb") as fh:
        fh.write(raw)
    tracemalloc.start()
    try:
        fn(path)
    except LinbtfError:
        pass  # a refused input: the expected outcome for most mutations
    finally:
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    assert peak < MEMORY_LIMIT, f"one case took {peak:,} bytes"


@pytest.fixture(scope="module")
def workdir():
    with tempfile.TemporaryDirectory() as d:
        yield d


@pytest.fixture(scope="module")
def npz_seeds(wood_small):
    return [_npz_seed(wood_small)]


@pytest.fixture(scope="module")
def capture_seeds(wood_small):
    return _capture_seeds(wood_small)


def test_seeds_are_valid(workdir, npz_seeds):
    """The unmutated seeds read cleanly (otherwise the fuzz would only test the first error)."""
    for i, raw in enumerate(_ubo_seeds()):
        p = os.path.join(workdir, f"seed{i}.btf")
        with open(p, "wb") as fh:
            fh.write(raw)
        _exercise_ubo(p)
    p = os.path.join(workdir, "seed.npz")
    with open(p, "wb") as fh:
        fh.write(npz_seeds[0])
    _exercise_npz(p)
    for ext, raw in _image_seeds():
        read_image("seed" + ext, data=raw)


def test_capture_seeds_are_valid(workdir, capture_seeds):
    """The unmutated capture seeds read cleanly: the captures refused by the generic reader with the hint
    (the expected refusal, a FormatError naming the demux), the demultiplexed file as a BTF."""
    kinds = []
    for i, raw in enumerate(capture_seeds):
        p = os.path.join(workdir, f"seed{i}-cap.npz")
        with open(p, "wb") as fh:
            fh.write(raw)
        obj = io.read_captures(p)
        kinds.append(type(obj).__name__)
        if isinstance(obj, io.Captures):
            with pytest.raises(LinbtfError, match="multiplex demux"):
                io.read(p)
        else:
            assert isinstance(io.read(p), linbtf.Btf)
    assert kinds == ["Captures", "Demultiplexed", "Captures"]


def _fuzz(n: int, deadline):
    return settings(
        max_examples=n,
        deadline=deadline,
        database=None,
        derandomize=False,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture, HealthCheck.data_too_large],
    )


def _ubo_test(n, deadline):
    @_fuzz(n, deadline)
    @given(raw=mutated(_ubo_seeds()))
    def run(workdir, raw):
        _run_case(_exercise_ubo, os.path.join(workdir, "case.btf"), raw)

    return run


def _npz_test(n, deadline):
    @_fuzz(n, deadline)
    @given(data=st.data())
    def run(workdir, npz_seeds, data):
        raw = data.draw(mutated(npz_seeds))
        _run_case(_exercise_npz, os.path.join(workdir, "case.npz"), raw)

    return run


def _capture_test(n, deadline):
    @_fuzz(n, deadline)
    @given(data=st.data())
    def run(workdir, capture_seeds, data):
        raw = data.draw(mutated(capture_seeds))
        _run_case(_exercise_captures, os.path.join(workdir, "case-cap.npz"), raw)

    return run


def _image_test(n, deadline):
    seeds = _image_seeds()

    @_fuzz(n, deadline)
    @given(which=st.integers(0, len(seeds) - 1), data=st.data())
    def run(which, data):
        ext, _ = seeds[which]
        raw = data.draw(mutated([seeds[which][1]]))
        tracemalloc.start()
        try:
            read_image("case" + ext, data=raw)
        except LinbtfError:
            pass
        finally:
            _, peak = tracemalloc.get_traced_memory()
            tracemalloc.stop()
        assert peak < MEMORY_LIMIT

    return run


# Quick subset: part of every test run (a few seconds). No deadline: the machine may be loaded.
test_fuzz_ubo_quick = _ubo_test(300, None)
test_fuzz_npz_quick = _npz_test(100, None)
test_fuzz_images_quick = _image_test(100, None)
test_fuzz_captures_quick = _capture_test(100, None)

# The long suite: >= 10,000 cases on the UBO reader; a case slower than 5 s counts as a hang.
test_fuzz_ubo_long = pytest.mark.fuzz(_ubo_test(10_000, 5000))
test_fuzz_npz_long = pytest.mark.fuzz(_npz_test(2_000, 5000))
test_fuzz_images_long = pytest.mark.fuzz(_image_test(2_000, 5000))


# -- the RTI community's files: .ptm (PTM 1.2 RGB / LRGB), .rti (HSH), Relight's info.json ---------


def _rti_seeds() -> list[bytes]:
    from linbtf.io.rti import encode_hsh, encode_ptm

    rng = np.random.default_rng(2)
    return [
        encode_ptm(rng.normal(size=(3, 4, 3, 6)) * 40),
        encode_ptm(rng.normal(size=(2, 3, 1, 6)) * 40, color=rng.uniform(0, 255, (2, 3, 3))),
        encode_hsh(rng.normal(size=(3, 2, 3, 9))),
        encode_hsh(rng.normal(size=(2, 2, 3, 4))),
    ]


def _exercise_rti(path: str) -> None:
    io.read(path, max_bytes=MAX_BYTES)


def _rti_test(n, deadline):
    @_fuzz(n, deadline)
    @given(raw=mutated(_rti_seeds()))
    def run(workdir, raw):
        # the extension does not matter: the readers recognise the content
        _run_case(_exercise_rti, os.path.join(workdir, "case.ptm"), raw)

    return run


@pytest.fixture(scope="module")
def relight_seed(tmp_path_factory):
    from linbtf.sampling import Sampling
    from linbtf.view import write_relight

    d = tmp_path_factory.mktemp("relight-seed")
    theta = np.radians([0, 30, 30, 30, 30, 50, 50, 50, 50])
    phi = np.radians([0, 0, 90, 180, 270, 45, 135, 225, 315])
    L = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], axis=1)
    s = Sampling(L, np.tile([0.0, 0.0, 1.0], (9, 1)), grid=(9, 1), name="seed-9")
    model = linbtf.fit(linbtf.synth.material("wood", (4, 5), sampling=s, rng=0), 3)
    write_relight(model, d / "r", planes=4)
    return d / "r"


def _relight_test(n, deadline):
    @_fuzz(n, deadline)
    @given(data=st.data())
    def run(relight_seed, data):
        info = (relight_seed / "info.json").read_bytes()
        raw = data.draw(mutated([info]))
        with tempfile.TemporaryDirectory() as d:
            for f in relight_seed.iterdir():
                if f.name != "info.json":
                    (Path(d) / f.name).write_bytes(f.read_bytes())
            _run_case(lambda p: io.read(os.path.dirname(p), max_bytes=MAX_BYTES), os.path.join(d, "info.json"), raw)

    return run


def test_rti_seeds_are_valid(workdir, relight_seed):
    for i, raw in enumerate(_rti_seeds()):
        p = os.path.join(workdir, f"seed{i}.ptm")
        with open(p, "wb") as fh:
            fh.write(raw)
        assert isinstance(io.read(p), linbtf.Btf)
    assert isinstance(io.read(relight_seed), linbtf.Btf)


test_fuzz_rti_quick = _rti_test(200, None)
test_fuzz_relight_quick = _relight_test(60, None)
test_fuzz_rti_long = pytest.mark.fuzz(_rti_test(3_000, 5000))
test_fuzz_relight_long = pytest.mark.fuzz(_relight_test(1_000, 5000))


test_fuzz_captures_long = pytest.mark.fuzz(_capture_test(2_000, 5000))
