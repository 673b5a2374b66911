"""Shared fixtures: small samplings and BTFs that keep the suite fast."""

from __future__ import annotations

import numpy as np
import pytest

import linbtf
from linbtf.sampling import Sampling, ring_directions


@pytest.fixture(scope="session")
def small_sampling() -> Sampling:
    """A 19 x 19 tensor-product sampling (361 pairs) on three rings."""
    d = ring_directions([0, 30, 60], [1, 6, 12], [0, 15, 0])
    return Sampling.tensor(d, d, name="small")


@pytest.fixture(scope="session")
def wood_small(small_sampling):
    return linbtf.synth.material("wood", 12, sampling=small_sampling, rng=7)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture
def channel_basis_files(tmp_path):
    """A function writing each channel of a model as a basis file (``b0.npz``, ``b1.npz``, ... in ``tmp_path``),
    the one basis per channel that ``linbtf sparse reconstruct --basis`` takes; it returns their paths."""
    from linbtf.basis import Basis

    def write(model) -> list:
        paths = [tmp_path / f"b{i}.npz" for i in range(len(model.channels))]
        for path, (ch, cm) in zip(paths, model.channels.items()):
            linbtf.io.write(path, Basis(cm.U, cm.S, model.sampling, channel=ch, meta={"name": ch}))
        return paths

    return write


def pytest_configure(config):
    """The real data sets for the tests that use them: ``$LINBTF_DATA``, else ``shared/data`` beside the checkout
    (the library itself searches nowhere: linbtf.io.psm.data_root)."""
    import os
    from pathlib import Path

    beside = Path(__file__).resolve().parents[2] / "shared" / "data"
    if "LINBTF_DATA" not in os.environ and beside.is_dir():
        os.environ["LINBTF_DATA"] = str(beside)
