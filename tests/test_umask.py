"""Written files honour the umask: 0644 files and 0755 folders under umask 022, like any other tool's."""

import os
import stat

import numpy as np
import pytest

import linbtf
from linbtf import io
from linbtf._atomic import atomic_write, umask_mode


@pytest.fixture
def umask():
    def set_mask(mask):
        return os.umask(mask)

    old = os.umask(0o022)
    yield set_mask
    os.umask(old)


def _mode(p):
    return stat.S_IMODE(os.stat(p).st_mode)


@pytest.mark.parametrize("mask", [0o022, 0o077, 0o002])
def test_atomic_write_mode_follows_umask(tmp_path, umask, mask):
    umask(mask)
    p = tmp_path / "f.txt"
    with atomic_write(p, "w") as fh:
        fh.write("x")
    # Reference: what a plain open() gives under the same umask.
    q = tmp_path / "plain.txt"
    q.write_text("x")
    assert _mode(p) == _mode(q) == 0o666 & ~mask
    assert umask_mode(0o777) == 0o777 & ~mask


def test_every_container_is_0644_under_022(tmp_path, umask, small_sampling):
    umask(0o022)
    rng = np.random.default_rng(0)
    btf = linbtf.Btf(rng.uniform(0.1, 1, (3, small_sampling.n, 16)), small_sampling, (4, 4))
    model = linbtf.fit(btf, 4)
    for name, obj in (("b.npz", btf), ("b.zarr", btf), ("m.btf", model)):
        io.write(tmp_path / name, obj)
    assert _mode(tmp_path / "b.npz") == 0o644 and _mode(tmp_path / "m.btf") == 0o644
    store = tmp_path / "b.zarr"
    assert _mode(store) == 0o755
    for root, dirs, files in os.walk(store):
        for d in dirs:
            assert _mode(os.path.join(root, d)) == 0o755
        for f in files:
            assert _mode(os.path.join(root, f)) == 0o644
    # Negative control: the same write under umask 077 is private.
    umask(0o077)
    io.write(tmp_path / "p.npz", btf)
    assert _mode(tmp_path / "p.npz") == 0o600
