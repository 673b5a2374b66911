"""Rendering a material block by block and straight into a store (issue 16): the same values as `material`."""

from __future__ import annotations

import numpy as np
import pytest

import linbtf
from linbtf import color
from linbtf.errors import ShapeError
from linbtf.io.store import BtfStore
from linbtf.synth import make_surface, render, render_blocks

#: A few float32 units in the last place.
ULPS = 8 * float(np.finfo(np.float32).eps)


@pytest.mark.parametrize("workers", [1, 2])
def test_blocks_equal_the_whole_render(workers):
    s = linbtf.sampling.preset("ubo2003")
    surface = make_surface("relief", (9, 11), np.random.default_rng(3))
    whole = render(surface, s)
    parts = list(render_blocks(surface, s, 20, workers=workers))  # 99 texels: the last block is narrower
    assert [a for a, _ in parts] == [0, 20, 40, 60, 80]
    assert parts[-1][1].shape == (3, s.n, 19)
    # Same operations per texel; only SIMD tails and the 3-term matmuls may round differently (ulps).
    np.testing.assert_allclose(np.concatenate([b for _, b in parts], axis=2), whole, rtol=ULPS, atol=0)


def test_render_blocks_refuses_a_bad_width():
    surface = make_surface("wood", (4, 4), np.random.default_rng(0))
    with pytest.raises(ShapeError, match="width must be >= 1"):
        next(render_blocks(surface, linbtf.sampling.preset("ubo2003"), 0))


@pytest.mark.parametrize("model", ["rgb", "ubo2014"])
def test_store_holds_the_same_material(tmp_path, model):
    s = linbtf.sampling.preset("ubo2003")
    ref = linbtf.synth.material("leather", (6, 7), sampling=s, rng=11)
    path = linbtf.synth.material_to_store(tmp_path / "m.zarr", "leather", (6, 7), sampling=s, rng=11, color_model=model)
    st = BtfStore(path)
    assert st.channels == color.COLOR_MODELS[model] and st.shape == (6, 7)
    expected = ref.data if model == "rgb" else color.convert(ref.data, "rgb", model, axis=0)
    got = np.stack([st.columns(c, 0, 42) for c in range(3)])
    np.testing.assert_allclose(got, expected.astype(np.float32), rtol=ULPS, atol=ULPS)
    assert st.meta["seed"] == 11 and st.name == "leather-s11"


def test_store_refuses_unknown_kind_and_model(tmp_path):
    with pytest.raises(ShapeError, match="unknown material kind"):
        linbtf.synth.material_to_store(tmp_path / "a.zarr", "marble", 8, sampling="ubo2003")
    with pytest.raises(ShapeError, match="unknown colour model"):
        linbtf.synth.material_to_store(tmp_path / "a.zarr", "wood", 8, sampling="ubo2003", color_model="lab")
    assert not (tmp_path / "a.zarr").exists()
